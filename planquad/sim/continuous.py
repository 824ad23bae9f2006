"""The continuous engine: the law at every integrator stage, installed as MuJoCo's control callback.

The law runs in MuJoCo's control callback at every integrator stage, at the
stage's own time (RK4: t, t+h/2, t+h/2, t+h), so the simulation integrates the
continuous closed loop of eq. (43) to 4th order. The run is cut into blocks of
steps; for each block the law's time-dependent parts are tabulated on the
half-step grid before stepping, so memory does not grow with the duration.
"""

from __future__ import annotations

import contextlib
import dataclasses
from concurrent.futures import ThreadPoolExecutor
from typing import Callable

import mujoco
import numpy as np

from planquad.controllers.tracking import LawTable
from planquad.errors import ControllerError, NativeUnavailable
from planquad.sim.disturbances import Disturbances
from planquad.sim.hooks import captured_warnings, control_callback
from planquad.sim.plant import Plant
from planquad.sim.records import StepBlock, logged_states
from planquad.sim.verdict import first_bad, format_state, reason, singular_point
from planquad.vehicle.motor import MotorParams, motor_step


class StageCallback:
    """The law at grid index j of the stage time, evaluated in Python by `law.step` (S = 1).

    Serves every law: the built-in TrackingLaw (law_step, the twin of the native
    callback in planquad.sim.native: same tables in, same records out, bit for bit)
    and a user's controller (planquad.controllers.python_law.PythonLaw). It records
    what it saw and sent at every even grid point (a step start): the last stage of
    step i−1 lands on the same point as the first stage of step i and comes first, so
    row i ends up holding step i's own start.
    """

    kind = "python"

    def __init__(self, plant: Plant, law, capacity: int):
        self.state_index = plant.index.state
        self.actuators = plant.index.actuators
        self.act_index = plant.rotor_act_index() if plant.lagged else None
        self.law = law
        self.capacity = capacity
        self.x = np.zeros((capacity, 6))
        self.u = np.zeros((capacity, 2))
        self.cmd = np.zeros((capacity, 2))
        self.act = np.zeros((capacity, 2))
        self.signals = np.zeros((capacity, len(law.signal_names)))
        self.states = np.zeros((capacity, len(logged_states(law))))
        self.out_of_range = 0
        self.function = self
        self.state_act, self.state_actuators = plant.controller_act_index(), plant.index.controller
        self.low, self.high = plant.command_range()
        self.body = plant.model.body("vehicle").id
        self.force = self.force_end = None
        self.previous = -2
        self.model, self.lagged = plant.model, plant.lagged
        self.aero = np.zeros((capacity, 10))
        self.air_model = None
        self.motor = None if plant.motor is None else MotorParams.of(plant.motor)
        self.motor_rec = np.zeros((capacity, 0 if plant.motor is None else len(plant.motor.log_names())))
        if self.motor is not None:
            self.motor_act, self.motor_actuators = plant.motor_act_index(), plant.motor_actuators()
            self.battery = plant.battery_index() if self.motor.battery else None

    def set_air(self, air) -> None:
        """The aerodynamics and mean wind (a planquad.sim.air.Air), or None: none."""
        self.air_model = air

    def load(self, table: LawTable, *, noise=None, force=None, force_end=None, air=None) -> None:
        """The block's tables; noise (n, 6): what the sensors add to the state the law sees,
        or None; force (n, 2): the external force on the vehicle, or None; force_end (n, 2):
        the force a step's last stage applies at the point the next step starts on (a held
        white force's draw of the step ending there), or None where it is `force`; air (n, 3):
        the wind's time-dependent part [w_X, w_Z, q_g] (with set_air's aerodynamics)."""
        self.table, self.noise, self.force, self.force_end, self.air = table, noise, force, force_end, air
        self.previous = -2
        self.t0, self.inv_dt, self.n = table.t0, 1.0 / table.dt, len(table.t)
        self.first_step = round(table.t0 / (2 * table.dt))

    def __call__(self, model, data) -> None:
        j = round((data.time - self.t0) * self.inv_dt)
        if not 0 <= j < self.n:
            self.out_of_range += 1
            j = min(max(j, 0), self.n - 1)
        self.stage_force = None
        if self.force is not None:
            # Stages come t, t+h/2, t+h/2, t+h: an even point right after an odd one is a
            # step's last stage, which shares its point with the next step's first.
            last = self.force_end is not None and not j & 1 and self.previous == j - 1
            self.stage_force = (self.force_end if last else self.force)[j]
            if self.air_model is None:
                data.xfrc_applied[self.body, [0, 2]] = self.stage_force
        self.previous = j
        x = np.concatenate((data.qpos, data.qvel))[self.state_index, None]          # (6, 1)
        u, cmd, zdot, signals = self.law.step(
            self.table, j, x, data.act[self.state_act, None], low=self.low, high=self.high,
            noise=None if self.noise is None else self.noise[j], step=self.first_step + (j >> 1))
        ctrl = data.ctrl
        drive = cmd
        if self.motor is not None:      # the thrust of this stage's own speeds (exact at every stage)
            charge = data.act[self.battery[0], None] if self.battery else None
            _, omega_dot, drive, _, motor_row = motor_step(self.motor, cmd, data.act[self.motor_act, None], charge)
            ctrl[self.motor_actuators] = omega_dot[:, 0]
            if self.battery:
                ctrl[self.battery[1]] = motor_row[-1, 0]
        ctrl[self.actuators] = drive[:, 0]
        if len(zdot):
            ctrl[self.state_actuators] = zdot[:, 0]
        if self.air_model is not None:
            record = self._aero(model, data, x, cmd, drive, j)
        row = j >> 1
        if not j & 1 and row < self.capacity:
            self.x[row], self.u[row], self.cmd[row] = x[:, 0], u[:, 0], cmd[:, 0]
            self.signals[row] = signals[:, 0]
            if self.states.shape[1]:
                self.states[row] = data.act[self.state_act]
            if self.act_index is not None:
                self.act[row] = data.act[self.act_index]
            if self.air_model is not None:
                self.aero[row] = record[:, 0]
            if self.motor is not None:
                self.act[row], self.motor_rec[row] = drive[:, 0], motor_row[:, 0]

    def _aero(self, model, data, x, cmd, drive, j) -> np.ndarray:
        """The aerodynamic wrench at this stage into xfrc_applied (planquad.sim.aero.wrench, the
        twin of the native callback's): from the stage's state and the thrust the rotors give
        now (the motors' k_T ω² with motors, the filter's act with lag, else the command
        clamped); with motors the rotor speeds are their state. Returns its record (10, 1)."""
        from planquad.sim.aero import wrench

        gain = model.actuator_gainprm[self.actuators, 0]
        if self.motor is not None:
            applied, speeds = drive[:, 0], data.act[self.motor_act, None]
        else:
            applied = data.act[self.act_index] if self.lagged else np.clip(cmd[:, 0], self.low, self.high)
            speeds = None
        thrust = (gain * applied)[:, None]
        w, record = wrench(self.air_model.params, x, thrust, self.air[j][:, None], self.air_model.mean,
                           motor=speeds)
        xfrc = data.xfrc_applied[self.body]
        if self.stage_force is not None:
            xfrc[0], xfrc[2] = self.stage_force[0] + w[0, 0], self.stage_force[1] + w[1, 0]
        else:
            xfrc[0], xfrc[2] = w[0, 0], w[1, 0]
        xfrc[4] = w[2, 0]
        return record


def make_callback(plant: Plant, law, capacity: int, *, native: bool | None = None, air: bool = False):
    """The native callback where the law has one and it can be built (native=None or True),
    else the Python one. native=True raises NativeUnavailable instead of falling back.
    air: the run has aerodynamics (a user's compiled controller's callback has none: Python)."""
    if native and not law.native:
        raise NativeUnavailable(f"{law!r} has no native twin here: "
                                    f"{getattr(law, 'not_native_because', 'it runs in Python')}")
    if native and air and hasattr(law, "address"):
        raise NativeUnavailable("a compiled controller's native callback has no aerodynamics yet: "
                                "fly it with native=False")
    if native is not False and law.native and not (air and hasattr(law, "address")):
        try:
            if hasattr(law, "address"):     # a user's compiled controller (planquad.controllers.compiled)
                from planquad.sim.native.user import UserCallback
                return UserCallback(plant, law, capacity)
            from planquad.sim.native import NativeCallback
            return NativeCallback(plant, law, capacity)
        except NativeUnavailable:
            if native:
                raise
    return StageCallback(plant, law, capacity)


@dataclasses.dataclass(frozen=True)
class Outcome:
    """How a run ended: "completed", "diverged" (the state left the bounds), "failed" (the
    controller raised or returned a non-finite command) or "interrupted", with the reason, and
    the steps simulated."""

    status: str
    steps: int
    reason: str = ""
    law: str = ""           # "native" or "python": which callback evaluated the law
    exit_code: int = 1      # what the CLI exits with when the run did not complete


def _block(plant: Plant, table: LawTable, callback, n: int) -> StepBlock:
    """The first n recorded steps as a StepBlock (step i sits at grid index 2i)."""
    even = slice(0, 2 * n, 2)
    return StepBlock(
        t=table.t[even],
        x=callback.x[:n].copy(), x_ref=table.x_ref[even], flat_X=table.flat[even, 0],
        flat_Z=table.flat[even, 1], u_ff=table.u_ff[even], u=callback.u[:n].copy(),
        thrust_cmd=callback.cmd[:n].copy(),
        thrust=plant.applied_thrust(callback.cmd[:n], callback.act[:n]),
        saturated=plant.saturated(callback.cmd[:n]), kappa_plus=table.kappa[even],
        signals=callback.signals[:n].copy() if callback.signals.shape[1] else None,
        states=callback.states[:n].copy() if getattr(callback, "states", np.zeros((0, 0))).shape[1] else None,
        aero=callback.aero[:n].copy() if getattr(callback, "air_model", None) is not None
        or getattr(callback, "aero_on", False) else None,
        motor=callback.motor_rec[:n].copy() if plant.motor is not None else None)


def _first_bad_step(block: StepBlock, max_position_error: float) -> tuple[int, str] | None:
    """Index and reason of the first step with a non-finite state or too large an error."""
    i = int(first_bad(block.x[:, None], block.x_ref, max_position_error)[0])
    if i == len(block):
        return None
    before = (block.t[i - 1], block.x[i - 1]) if i else None
    return i, reason(block.x[i], block.x_ref[i], block.t[i], max_position_error, before=before)


def _first_singular_step(table: LawTable, law) -> tuple[int, str] | None:
    """(steps before the first singular point, reason), or None: step i needs its whole
    stage stencil (half-step grid points 2i .. 2i+2) to be regular."""
    point = singular_point(table, law.nominal)
    return None if point is None else (max(point[0] - 1, 0) // 2, point[1])


def _completed_steps(elapsed: float, h: float) -> int:
    """Steps certainly completed when an exception left MjData at stage time `elapsed`.

    Mid-step stages sit at k + 1/2 steps; a whole k is either the first stage of
    step k or the last of step k − 1, which time alone can't tell: count k − 1.
    """
    halves = round(2 * elapsed / h)
    return max((halves + 1) // 2 - 1, 0)


def _warned(data: mujoco.MjData) -> bool:
    return any(w.number > 0 for w in data.warning)


_STATE = mujoco.mjtState.mjSTATE_INTEGRATION


@contextlib.contextmanager
def _restored_gains(model, actuators, gains):
    """Rotor losses scale the model's gains during a run; the model is left as it was."""
    try:
        yield
    finally:
        model.actuator_gainprm[actuators, 0] = gains


def _first_warning_step(model, data, saved: np.ndarray, n: int) -> int:
    """Re-step the block one step at a time from its saved start: the step that warned.

    Only on the failure path; deterministic, so the records come out the same.
    """
    mujoco.mj_setState(model, data, saved, _STATE)
    for w in data.warning:
        w.number = 0
    for k in range(n):
        mujoco.mj_step(model, data)
        if _warned(data):
            return k
    return n - 1


def simulate(plant: Plant, law, *, n_steps: int, x0: np.ndarray,
             max_position_error: float, sink: Callable[[StepBlock], None],
             block_steps: int = 2000, native: bool | None = None,
             stop: Callable[[], bool] | None = None,
             disturbances: Disturbances = Disturbances()) -> Outcome:
    """Run n_steps physics steps from x0 (6,), handing each block of steps to `sink`.

    A run stops at the first non-finite state, MuJoCo warning or error beyond
    `max_position_error` (m): the steps before it still reach the sink. On an
    exception (including KeyboardInterrupt) the completed steps reach the sink first; a
    ControllerError (a user's controller raised, or returned a non-finite command) ends the
    run as "failed" with its message as the reason.
    `native` picks the callback (see make_callback); Outcome.law says which ran.
    `stop` is polled before every block: when it returns True the run ends as
    "interrupted" with every step simulated so far already in the sink.
    `disturbances` act in the physics (forces, rotor loss) and on what the law sees (noise).
    """
    if hasattr(law, "bind"):
        raise ValueError("a flight computer (control rate, delay, sensors, estimator) runs in the sampled "
                         "engine: controller.sampling step")
    model = plant.model
    h = model.opt.timestep
    data = mujoco.MjData(model)
    # A controller failing here, at its first call, raises: nothing has flown (fly logs why).
    plant.set_state(data, x0, law.initial_command(x0), law.initial_states(x0))
    # One spare row: the last stage of a block's last step lands on row n.
    air = disturbances.air
    callback = make_callback(plant, law, block_steps + 1, native=native, air=air is not None)
    if air is not None:
        callback.set_air(air)
    kind = callback.kind
    saved = np.empty(mujoco.mj_stateSize(model, _STATE))
    losses = [(int(round(loss.at / h)), loss) for loss in disturbances.rotor_losses()]
    gains = model.actuator_gainprm[plant.index.actuators, 0].copy()

    def prepare(start: int):
        """(steps, table, singular, x_ref_seen, force, force_end) of the block from `start`: cut at rotor
        losses and at a singular point of the reference (met when run --force flies an
        unflyable one); what the law sees and the force, all functions of time alone."""
        n = min(block_steps, n_steps - start, *(step - start for step, _ in losses if step > start))
        table = law.tabulate(start * h, h / 2, 2 * n + 1)
        singular = _first_singular_step(table, law)
        if singular is not None and singular[0]:
            table = law.tabulate(start * h, h / 2, 2 * singular[0] + 1)
        return ((n if singular is None else singular[0]), table, singular,
                disturbances.noise(2 * start, len(table.t)),
                disturbances.force(table.t) if disturbances.has_force else None,
                disturbances.force_end(table.t),
                None if air is None else air.table(table.t))

    # The next block's tables depend on time alone, so a thread computes them while MuJoCo
    # steps this block with the GIL released (the logging thread shares the other core).
    with control_callback(callback.function), captured_warnings() as warnings, \
            _restored_gains(model, plant.index.actuators, gains), \
            ThreadPoolExecutor(max_workers=1, thread_name_prefix="planquad-tables") as tables:
        start = 0
        prepared = prepare(0) if n_steps > 0 else None
        while start < n_steps:
            if stop is not None and stop():
                return Outcome("interrupted", start, "interrupted", kind)
            for step, loss in losses:
                if step == start:   # blocks are cut at the loss, so it starts exactly there
                    model.actuator_gainprm[plant.index.actuators[loss.rotor - 1], 0] *= 1 - loss.fraction
            n, table, singular, noise, force, force_end, air_table = prepared
            if singular is not None and n == 0:
                return Outcome("diverged", start, singular[1], kind)
            callback.load(table, noise=noise, force=force, force_end=force_end, air=air_table)
            upcoming = (tables.submit(prepare, start + n) if singular is None and start + n < n_steps
                        else None)
            data.time = start * h   # MuJoCo's clock on the table's grid at every block start
            mujoco.mj_getState(model, data, saved, _STATE)
            try:
                mujoco.mj_step(model, data, nstep=n)
            except BaseException as error:
                # MjData is left mid-step (docs/architecture.md): keep the steps that certainly completed.
                done = _completed_steps(data.time - start * h, h)
                sink(_block(plant, table, callback, done))
                if isinstance(error, ControllerError):     # the controller's failure ends the run, logged
                    return Outcome("failed", start + done, str(error), kind)
                if isinstance(error, mujoco.FatalError):   # mju_error in mj_step (a model_file's stack)
                    from planquad.errors import physics_error

                    raise physics_error(str(error), (start + done) * h) from None
                raise
            failure = callback.failure() if hasattr(callback, "failure") else None
            if failure is not None:     # a compiled controller's non-finite answer, met in C: as above
                done = _completed_steps(failure[0] * h / 2, h)
                sink(_block(plant, table, callback, done))
                return Outcome("failed", start + done, str(failure[1]), kind)
            if callback.out_of_range:
                raise RuntimeError(f"{callback.out_of_range} integrator stages fell outside the "
                                   f"law's table in the block at t = {start * h} s")
            prepared = upcoming.result() if upcoming is not None else None
            if _warned(data):
                # The steps up to and including the start of the one that warned are sound.
                k = _first_warning_step(model, data, saved, n)
                block = _block(plant, table, callback, k + 1)
                text = warnings[0] if warnings else "a MuJoCo warning"
                bad = _first_bad_step(block, max_position_error) or (
                    k + 1, f"MuJoCo warning: {text} in the step from t = {block.t[k]:.4f} s "
                           f"(x = {format_state(block.x[k])})")
            else:
                block = _block(plant, table, callback, n)
                bad = _first_bad_step(block, max_position_error)
            if bad is not None:
                k, reason = bad
                sink(_block(plant, table, callback, k))
                return Outcome("diverged", start + k, reason, kind)
            sink(block)
            if singular is not None:
                return Outcome("diverged", start + n, singular[1], kind)
            start += n
    return Outcome("completed", n_steps, "", kind)
