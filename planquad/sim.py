"""The simulation loop: installs the control callback around a run, steps, feeds sinks.

The law runs in MuJoCo's control callback at every integrator stage, at the
stage's own time (RK4: t, t+h/2, t+h/2, t+h), so the simulation integrates the
continuous closed loop of eq. (43) to 4th order. The run is cut into blocks of
steps; for each block the law's time-dependent parts are tabulated on the
half-step grid before stepping, so memory does not grow with the duration.
"""

from __future__ import annotations

import contextlib
import dataclasses
from typing import Callable

import mujoco
import numpy as np

from planquad.controller import LawTable, TrackingLaw
from planquad.disturbances import Disturbances
from planquad.inversion import first_violation
from planquad.plant import Plant
from planquad.recording import StepBlock


@contextlib.contextmanager
def control_callback(callback):
    """Install `callback` as mjcb_control for the duration of the block; restore the old one."""
    previous = mujoco.get_mjcb_control()
    mujoco.set_mjcb_control(callback)
    try:
        yield callback
    finally:
        mujoco.set_mjcb_control(previous)


class StageCallback:
    """u = u_ff[j] − K[j](x − x_ref[j]) at grid index j of the stage time; thrusts by eq. (6).

    The plain-Python law, and the reference its native twin (planquad.native) is
    tested against. It records what it saw and sent at every even grid point (a
    step start): the last stage of step i−1 lands on the same point as the first
    stage of step i and comes first, so row i ends up holding step i's own start.
    """

    def __init__(self, plant: Plant, law: TrackingLaw, capacity: int):
        self.state_index = plant.index.state
        self.actuators = plant.index.actuators
        self.act_index = plant.model.actuator_actadr[self.actuators] if plant.lagged else None
        self.mix = law.mix
        self.capacity = capacity
        self.x = np.zeros((capacity, 6))
        self.u = np.zeros((capacity, 2))
        self.cmd = np.zeros((capacity, 2))
        self.act = np.zeros((capacity, 2))
        self.out_of_range = 0
        self.function = self
        self.integral = plant.integral_act_index() if plant.integral else None
        self.integrators = plant.index.integrators
        self.low, self.high = plant.command_range()
        self.body = plant.model.body("vehicle").id
        self.force = None
        self.adaptation = law.adaptation
        self.adapt_act, self.adapters = plant.adapter_act_index(), plant.index.adapters
        self.r, self.m_nom = np.asarray(law.r), law.nominal.mass

    def _adapt(self, data, j, x, e, u):
        """MRAC (docs/controllers.md): F = ρ̂ F_law, M = σ̂ M_law, the reference and feedforward
        for g_nom + δĝ; rates −γ u_i s_i with s_i = bᵢᵀPe = R_ii K[i,:6] e (as K = R⁻¹BᵀP) and
        −γ P[3,:] e for δĝ; ρ̂, σ̂ projected on their bounds."""
        a, low, high = self.adaptation, *self.adaptation.rho_bounds
        s_thrust, s_torque = self.r * (self.K[j][:, :6] @ e[:6])
        rho, _, sigma = data.act[self.adapt_act]
        rate = -a.rates[0] * u[0] * s_thrust
        if (rho <= low and rate < 0) or (rho >= high and rate > 0):
            rate = 0.0
        srate = -a.rates[2] * u[1] * s_torque
        if (sigma <= low and srate < 0) or (sigma >= high and srate > 0):
            srate = 0.0
        data.ctrl[self.adapters] = rate, -a.rates[1] * float(self.p_zdot[j] @ e[:6]), srate
        return np.array([rho * u[0], sigma * u[1]])

    def load(self, table: LawTable, *, x_ref_seen=None, force=None) -> None:
        """The block's tables. x_ref_seen (n, 6): the reference minus the sensor noise, since
        e = (x + noise) − x_ref; force (n, 2): the external force on the vehicle, or None."""
        self.t0, self.inv_dt, self.n = table.t0, 1.0 / table.dt, len(table.t)
        self.x_ref = table.x_ref if x_ref_seen is None else x_ref_seen
        self.u_ff, self.K, self.force = table.u_ff, table.K, force
        self.dx_ref_dg, self.du_ff_dg, self.p_zdot = table.dx_ref_dg, table.du_ff_dg, table.p_zdot

    def __call__(self, model, data) -> None:
        j = round((data.time - self.t0) * self.inv_dt)
        if not 0 <= j < self.n:
            self.out_of_range += 1
            j = min(max(j, 0), self.n - 1)
        if self.force is not None:
            data.xfrc_applied[self.body, [0, 2]] = self.force[j]
        x = np.concatenate((data.qpos, data.qvel))[self.state_index]
        x_ref, u_ff = self.x_ref[j], self.u_ff[j]
        if self.adaptation is not None:
            # The reference and feedforward for the estimated gravity g_nom + δĝ (first order).
            dg = data.act[self.adapt_act[1]]
            x_ref, u_ff = x_ref + dg * self.dx_ref_dg[j], u_ff + dg * self.du_ff_dg[j]
        e = x - x_ref
        if self.integral is not None:
            e = np.concatenate((e, data.act[self.integral]))
        u = u_ff - self.K[j] @ e
        if self.adaptation is not None:
            u = self._adapt(data, j, x, e, u)
        cmd = self.mix @ u
        data.ctrl[self.actuators] = cmd
        if self.integral is not None:
            # Anti-windup by conditional integration: hold the integrals while a rotor saturates.
            saturated = ((cmd < self.low) | (cmd > self.high)).any()
            data.ctrl[self.integrators] = 0.0 if saturated else e[[0, 2]]
        row = j >> 1
        if not j & 1 and row < self.capacity:
            self.x[row], self.u[row], self.cmd[row] = x, u, cmd
            if self.act_index is not None:
                self.act[row] = data.act[self.act_index]


def make_callback(plant: Plant, law: TrackingLaw, capacity: int, *, native: bool | None = None):
    """The native callback where it can be built (native=None or True), else the Python one.

    native=True raises NativeUnavailable instead of falling back.
    """
    if native is not False:
        from planquad.native import NativeCallback, NativeUnavailable
        try:
            return NativeCallback(plant, law, capacity)
        except NativeUnavailable:
            if native:
                raise
    return StageCallback(plant, law, capacity)


@dataclasses.dataclass(frozen=True)
class Outcome:
    """How a run ended: "completed" or "diverged" (with the reason), and the steps simulated."""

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
        saturated=plant.saturated(callback.cmd[:n]), kappa_plus=table.kappa[even])


def _first_bad_step(block: StepBlock, max_position_error: float) -> tuple[int, str] | None:
    """Index and reason of the first step with a non-finite state or too large an error."""
    finite = np.isfinite(block.x).all(axis=1)
    with np.errstate(invalid="ignore"):
        error = np.hypot(block.x[:, 0] - block.x_ref[:, 0], block.x[:, 2] - block.x_ref[:, 2])
    bad = ~finite | (error > max_position_error)
    if not bad.any():
        return None
    i = int(np.argmax(bad))
    if not finite[i]:
        before = (f", last finite state x = {format_state(block.x[i - 1])} at t = {block.t[i - 1]:.4f} s"
                  if i else "")
        return i, non_finite_reason(block.t[i], block.x[i]) + before
    return i, too_far_reason(error[i], block.t[i], max_position_error, block.x[i])


def non_finite_reason(t: float, x: np.ndarray) -> str:
    return f"state became non-finite at t = {t:.4f} s: x = {format_state(x)}"


def too_far_reason(error: float, t: float, max_position_error: float, x: np.ndarray) -> str:
    return (f"position error {error:.6g} m at t = {t:.4f} s exceeds "
            f"abort.position_error = {max_position_error:g} m (x = {format_state(x)})")


def singular_point(table: LawTable, law: TrackingLaw) -> tuple[int, str] | None:
    """(grid index of the reference's first singular point in the table, reason), or None.

    Only a forced run (run --force) meets one.
    """
    # Cheap test on what the table holds; the full diagnosis only on the failure path.
    regular = ((table.flat[:, 1, 2] + law.nominal.gravity > 0) & (np.abs(table.x_ref[:, 4]) < np.pi / 2)
               & np.isfinite(table.u_ff).all(axis=1) & np.isfinite(table.x_ref).all(axis=1)
               & np.isfinite(table.K).all(axis=(1, 2)))
    if regular.all():
        return None
    j = int(np.argmax(~regular))
    violation = first_violation(table.t[j:j + 1], table.flat[j:j + 1], law.nominal, singular_only=True)
    why = violation.message() if violation else f"non-finite feedforward or gain at t = {table.t[j]:.4f} s"
    return j, f"{why} (met mid-run)"


def _first_singular_step(table: LawTable, law: TrackingLaw) -> tuple[int, str] | None:
    """(steps before the first singular point, reason), or None: step i needs its whole
    stage stencil (half-step grid points 2i .. 2i+2) to be regular."""
    point = singular_point(table, law)
    return None if point is None else (max(point[0] - 1, 0) // 2, point[1])


def format_state(x: np.ndarray) -> str:
    """x (6,) as a message shows it: six significant digits each."""
    return "[" + ", ".join(f"{v:.6g}" for v in x) + "]"


def _completed_steps(elapsed: float, h: float) -> int:
    """Steps certainly completed when an exception left MjData at stage time `elapsed`.

    Mid-step stages sit at k + 1/2 steps; a whole k is either the first stage of
    step k or the last of step k − 1, which time alone can't tell: count k − 1.
    """
    halves = round(2 * elapsed / h)
    return max((halves + 1) // 2 - 1, 0)


def _warned(data: mujoco.MjData) -> bool:
    return any(w.number > 0 for w in data.warning)


@contextlib.contextmanager
def captured_warnings():
    """MuJoCo's warning texts, kept (in a list) instead of printed, for the block's duration."""
    messages: list[str] = []
    previous = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(lambda message: messages.append(message.strip()))
    try:
        yield messages
    finally:
        mujoco.set_mju_user_warning(previous)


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


def simulate(plant: Plant, law: TrackingLaw, *, n_steps: int, x0: np.ndarray,
             max_position_error: float, sink: Callable[[StepBlock], None],
             block_steps: int = 2000, native: bool | None = None,
             stop: Callable[[], bool] | None = None,
             disturbances: Disturbances = Disturbances()) -> Outcome:
    """Run n_steps physics steps from x0 (6,), handing each block of steps to `sink`.

    A run stops at the first non-finite state, MuJoCo warning or error beyond
    `max_position_error` (m): the steps before it still reach the sink. On an
    exception (including KeyboardInterrupt) the completed steps reach the sink first.
    `native` picks the callback (see make_callback); Outcome.law says which ran.
    `stop` is polled before every block: when it returns True the run ends as
    "interrupted" with every step simulated so far already in the sink.
    `disturbances` act in the physics (forces, rotor loss) and on what the law sees (noise).
    """
    model = plant.model
    h = model.opt.timestep
    data = mujoco.MjData(model)
    plant.set_state(data, x0, law.initial_filter_state(x0))
    # One spare row: the last stage of a block's last step lands on row n.
    callback = make_callback(plant, law, block_steps + 1, native=native)
    kind = "python" if isinstance(callback, StageCallback) else "native"
    saved = np.empty(mujoco.mj_stateSize(model, _STATE))
    losses = [(int(round(loss.at / h)), loss) for loss in disturbances.rotor_losses()]
    gains = model.actuator_gainprm[plant.index.actuators, 0].copy()

    def prepare(start: int):
        """(steps, table, singular) of the block from `start`: cut at rotor losses and at a
        singular point of the reference (met when run --force flies an unflyable one)."""
        n = min(block_steps, n_steps - start, *(step - start for step, _ in losses if step > start))
        table = law.tabulate(start * h, h / 2, 2 * n + 1)
        singular = _first_singular_step(table, law)
        if singular is not None and singular[0]:
            table = law.tabulate(start * h, h / 2, 2 * singular[0] + 1)
        return (n if singular is None else singular[0]), table, singular

    with control_callback(callback.function), captured_warnings() as warnings, \
            _restored_gains(model, plant.index.actuators, gains):
        start = 0
        prepared = prepare(0) if n_steps > 0 else None
        while start < n_steps:
            if stop is not None and stop():
                return Outcome("interrupted", start, "interrupted", kind)
            for step, loss in losses:
                if step == start:   # blocks are cut at the loss, so it starts exactly there
                    model.actuator_gainprm[plant.index.actuators[loss.rotor - 1], 0] *= 1 - loss.fraction
            n, table, singular = prepared
            if singular is not None and n == 0:
                return Outcome("diverged", start, singular[1], kind)
            noise = disturbances.noise(2 * start, len(table.t))
            callback.load(table, x_ref_seen=None if noise is None else table.x_ref - noise,
                          force=disturbances.force(table.t) if disturbances.has_force else None)
            data.time = start * h   # MuJoCo's clock on the table's grid at every block start
            mujoco.mj_getState(model, data, saved, _STATE)
            try:
                mujoco.mj_step(model, data, nstep=n)
            except BaseException:
                # MjData is left mid-step (DESIGN.md): keep the steps that certainly completed.
                sink(_block(plant, table, callback, _completed_steps(data.time - start * h, h)))
                raise
            if callback.out_of_range:
                raise RuntimeError(f"{callback.out_of_range} integrator stages fell outside the "
                                   f"law's table in the block at t = {start * h} s")
            # The next block's tables now, while the logging thread is idle: it then has
            # the whole next stepping (GIL released) to write this block.
            if singular is None and start + n < n_steps:
                prepared = prepare(start + n)
            if _warned(data):
                # The steps up to and including the start of the one that warned are sound.
                k = _first_warning_step(model, data, saved, n)
                block = _block(plant, table, callback, k + 1)
                text = warnings[0] if warnings else "a MuJoCo warning"
                bad = _first_bad_step(block, max_position_error) or (
                    k + 1, f"{text} (during the step from t = {block.t[k]:.4f} s, "
                           f"x = {format_state(block.x[k])})")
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
