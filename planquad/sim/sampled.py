"""The sampled engine: the law held over each physics step, for one plant or many, in a mujoco Batch.

`controller.sampling: step` and `planquad sweep` both run here. The law is
evaluated at each step's start and held over the step (zero-order hold, the
sampled-data controller of a real flight computer running at the physics rate),
for S simulations that `mujoco.batch.Batch` steps together on native threads
(results bit-identical to one MjData per simulation at any thread count).

Every operation across the samples is elementwise and in a fixed order (the
gain-times-error sums are written out term by term, no BLAS, no reductions over
the state), so a sample's numbers never depend on which others share its batch:
a sweep's row equals the same sample run alone, bit for bit. The per-step law
is planquad.controllers.law.law_step over the S samples, or its C twin where it can
be built (planquad.sim.native.NativeBatchLaw, which also judges and measures each
step in C); the two agree bit for bit.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import Callable, Sequence

import mujoco
import numpy as np

from planquad.controllers.tracking import LawTable
from planquad.errors import ControllerError, NativeUnavailable, PlanquadError
from planquad.sim.continuous import Outcome, simulate
from planquad.sim.disturbances import Disturbances
from planquad.sim.hooks import captured_warnings
from planquad.sim.metrics import TrackingStats
from planquad.sim.plant import Plant
from planquad.sim.records import StepBlock, logged_states
from planquad.sim.verdict import first_bad, reason, singular_point
from planquad.vehicle.motor import MotorParams, motor_step

WARNINGS = [name for name in mujoco.mjtWarning.__members__ if name != "mjNWARNING"]
# batch.warning is (S, mjNWARNING, 2) of mjWarningStat's fields: (lastinfo, number). A sample warned
# where a warning's count is > 0 (WARNING_COUNT); planquad 0.7.0 and earlier read lastinfo
# (WARNING_LASTINFO), which is 0 for BADQACC at DOF 0 or BADCTRL on actuator 0, as if it were the
# count: their logs re-simulate that way (Scenario.warning_field, planquad.version.BEFORE_WARNING_COUNT).
WARNING_LASTINFO, WARNING_COUNT = 0, 1


def warned_rows(warning: np.ndarray, field: int = WARNING_COUNT) -> np.ndarray:
    """Which simulations warned: warning (S, mjNWARNING, 2) as mujoco.batch keeps it, nonzero at
    `field` (the count; WARNING_LASTINFO as releases up to 0.7.0 read it). Shape (S,) bool."""
    return warning[:, :, field].any(axis=1)


def warning_names(warning: np.ndarray, field: int = WARNING_COUNT) -> str:
    """The names of the warnings one simulation raised, comma-separated (e.g. "mjWARN_BADQACC"),
    from its warning (mjNWARNING, 2) read at `field`."""
    return ", ".join(WARNINGS[w] for w in np.flatnonzero(warning[:, field]))


def check_warning_field(field) -> int:
    """field, a warning_field (WARNING_COUNT or WARNING_LASTINFO), as an int; ValueError otherwise."""
    if not isinstance(field, (int, np.integer)) or isinstance(field, bool) \
            or field not in (WARNING_LASTINFO, WARNING_COUNT):
        raise ValueError(f"warning_field: expected {WARNING_COUNT} (the count, mjWarningStat.number) or "
                         f"{WARNING_LASTINFO} (lastinfo, as planquad 0.7.0 and earlier read it), got {field!r}")
    return int(field)


@dataclasses.dataclass(frozen=True)
class SampledBlock:
    """Steps start .. start+n−1 of S simulations; the arrays are at each step's start.

    x, u and cmd are the loop's own buffers, valid until the next block is stepped;
    x, u, cmd, thrust and saturated are None when the loop does not record (a sweep).
    """

    start: int
    table: LawTable          # the law on the step grid, n points (or fewer: a controller failed)
    x: np.ndarray            # (n, S, 6) the state simulated (the law saw it plus any sensor noise)
    u: np.ndarray            # (n, S, 2) [F, M] the law asked for
    cmd: np.ndarray          # (n, S, 2) rotor commands sent
    thrust: np.ndarray       # (n, S, 2) rotor thrusts applied (N)
    saturated: np.ndarray    # (n, S, 2) bool: command outside its ctrlrange
    alive: np.ndarray        # (n, S) bool: the step counts (the sample had not diverged)
    signals: np.ndarray | None = None   # (n, S, k) a user's controller's logged values, or None
    states: np.ndarray | None = None    # (n, S, m) a user's controller's own states, or None
    aero: np.ndarray | None = None      # (n, S, 10) the aerodynamics' record (planquad.sim.aero), or None
    motor: np.ndarray | None = None     # (n, S, k) the motors' columns (Motor.log_names), or None


LOOP_CALL_STEPS = 20_000     # mj_steps a call of the C loop at most (about 0.1-0.5 s)


class _StoppedInBlock(Exception):
    """stop() said so inside a block, between the C loop's calls (or as many per-step calls): the
    block's steps are dropped and SampledLoop.run goes back to the block's start."""

class SampledLoop:
    """S plants (one structure, their own parameters) under one law, from x0 (6,) or (S, 6).

    The law is a TrackingLaw (with its native twin) or any law of the same interface,
    e.g. a user's controller (planquad.controllers.python_law.PythonLaw).
    """

    def __init__(self, plants: Sequence[Plant], law, x0: np.ndarray, *,
                 max_position_error: float, disturbances: Sequence[Disturbances], nthread: int = 1,
                 native: bool | None = None, record: bool = True, sensors: Sequence | None = None,
                 loop: bool | None = None, warning_field: int = WARNING_COUNT):
        """native: the per-step law in C (None: where it can be built, else Python; the two
        are bit-identical, tested). record: hand every step's state and commands on in the
        blocks (a logged run); False keeps only the verdicts and `stats` (a sweep: with the
        native law, nothing per step leaves C). sensors: each plant's planquad.avionics.sensors.
        Sensors, for a law run as a flight computer (None: the design's own). loop: a block's
        native steps in one C call (planquad.sim.native.loop; None: where it can run, else one
        Python call a step, `not_loop_because` saying why; the two are bit-identical, tested).
        warning_field: the column of batch.warning read as "warned" (WARNING_COUNT; WARNING_LASTINFO
        re-simulates a log of planquad 0.7.0 or earlier, Scenario.warning_field)."""
        from mujoco.batch import Batch

        if hasattr(law, "bind"):    # a flight computer: its running state is this loop's
            law = law.bind(list(sensors) if sensors is not None else [None] * len(plants),
                           np.broadcast_to(np.asarray(x0, dtype=float), (len(plants), 6)))

        self.plants, self.law, self.S = list(plants), law, len(plants)
        self.warning_field = check_warning_field(warning_field)
        self.max_position_error, self.disturbances = max_position_error, list(disturbances)
        first = self.plants[0]
        self.h, self.index = first.model.opt.timestep, first.index
        # The applied thrust is gain · ACT where ACT records it: the rotor filters' act, or with
        # motors the thrust k_T ω² written to the rotors' ctrl (held over the step).
        self.lagged = first.lagged or first.motor is not None
        self.motor = (None if first.motor is None else
                      MotorParams.of([p.motor for p in plants], held_over=self.h))
        self.batch = Batch(first.model, nsim=self.S, nthread=nthread)
        self.batch.set_models([p.model for p in self.plants])
        self.qpos, self.qvel, self.act, self.ctrl, self.xfrc = (
            self.batch.bind(name) for name in ("qpos", "qvel", "act", "ctrl", "xfrc_applied"))
        data = mujoco.MjData(first.model)
        starts = np.broadcast_to(np.asarray(x0, dtype=float), (self.S, 6))
        initial = {}                               # (command, states) per distinct x0
        for i, plant in enumerate(self.plants):       # the start a continuous run would take
            key = starts[i].tobytes()
            if key not in initial:
                initial[key] = law.initial_command(starts[i]), law.initial_states(starts[i])
            plant.set_state(data, starts[i], *initial[key])
            self.qpos[i], self.qvel[i], self.act[i] = data.qpos, data.qvel, data.act
        bounds = [p.command_range() for p in self.plants]
        self.low = np.array([b[0] for b in bounds]).T     # (2, S)
        self.high = np.array([b[1] for b in bounds]).T
        self.rotors = [p.index.actuators for p in self.plants]
        self.gains = np.array([p.model.actuator_gainprm[ids, 0] for p, ids in zip(self.plants, self.rotors)])
        self.body = first.model.body("vehicle").id
        self.diverged_step = np.full(self.S, -1)
        self.reasons = [""] * self.S
        self.stats = TrackingStats(self.S)     # each sample's metrics over its counted steps
        self.record = record
        self._stop: Callable[[], bool] | None = None    # run()'s stop inside the block in flight, or None
        self.x_diverged = np.full((self.S, 6), np.nan)         # the state where each diverged
        self.warned_diverged = np.zeros(self.S, dtype=bool)
        # The warnings' entries (at warning_field) before the step each diverged at: the reason
        # names those, not the ones its later steps in the block raised (0.7.0 named those too).
        self.warnings_diverged = np.zeros((self.S, self.batch.warning.shape[1]), dtype=np.int32)
        airs = [d.air for d in self.disturbances]
        if any(a is None for a in airs) and any(a is not None for a in airs):
            raise ValueError("SampledLoop: every sample flies with aerodynamics, or none does")
        self.airs = airs if airs and airs[0] is not None else None
        self.aero = self.air_table = None
        self.native = None
        self.start = 0                             # the next block's first step
        self.partial: SampledBlock | None = None   # the steps a failing controller completed
        # A flight computer whose law runs in Python at its ticks (the MPC): the steps between in C
        held = native is not False and not law.native and _held(law)
        if native and not law.native and not held:
            raise NativeUnavailable(f"{law!r} has no native twin here: "
                                    f"{getattr(law, 'not_native_because', 'it runs in Python')}")
        compiled_with_air = self.airs is not None and hasattr(law, "address")
        if native and compiled_with_air:
            raise NativeUnavailable("a compiled controller's native step has no aerodynamics yet: "
                                    "fly it with native=False")
        if native is not False and (law.native or held) and not compiled_with_air:
            from planquad.sim.native import NativeBatchLaw
            try:
                if hasattr(law, "address"):     # a user's compiled controller (planquad.controllers.compiled)
                    from planquad.sim.native.user import UserBatchLaw as NativeBatchLaw
                elif held:                      # its ticks in Python, the steps between in C (sim.native.held)
                    from planquad.sim.native.held import HeldFlightBatchLaw as NativeBatchLaw
                elif _flight_computer(law):     # a flight computer's loop (planquad.sim.native.flight)
                    from planquad.sim.native.flight import FlightBatchLaw as NativeBatchLaw
                self.native = NativeBatchLaw(self.batch, self.plants, law)
                if hasattr(self.native, "set_threads"):     # the flight computer's loop, as the Batch's
                    self.native.set_threads(nthread)
                self.native.set_air(self.airs)
                self.native.set_warning_field(self.warning_field)
                self.native.measure_into(self.stats, self.diverged_step, self.gains,
                                         bound=max_position_error, lagged=self.lagged,
                                         x_diverged=self.x_diverged, warned_diverged=self.warned_diverged,
                                         warnings_diverged=self.warnings_diverged)
            except NativeUnavailable:
                if native:
                    raise
        # The block's steps in one C call where the per-step work is native (planquad.sim.native.loop)
        self.loop = None
        self.not_loop_because = "the per-step work runs in Python"
        if self.native is not None:
            from planquad.sim.native.loop import NativeLoop, not_loop_because
            self.not_loop_because = "loop=False" if loop is False else not_loop_because(self.native)
            if self.not_loop_because is None:
                try:
                    self.loop = NativeLoop(self.batch, self.plants, self.native, nthread=nthread)
                except NativeUnavailable as error:
                    self.not_loop_because = str(error)
        if loop and self.loop is None:
            raise NativeUnavailable(f"no C loop over the steps: {self.not_loop_because}")

    def run(self, n_steps: int, on_block: Callable[[SampledBlock], None], *, block_steps: int = 2000,
            stop: Callable[[], bool] | None = None) -> str:
        """Step every sample n_steps; "completed", or "interrupted" when stop() said so. stop()
        is polled before each block and inside it every _per_call() steps (between the C loop's
        calls: more than 10 samples); inside, the block is dropped and the loop is back at its
        start, where checkpoint() then stands.

        A sample that diverges (non-finite state, a MuJoCo warning, error beyond
        max_position_error) keeps its steps before that point (alive) and a reason;
        `stats` holds every sample's metrics over its counted steps.
        """
        losses = sorted({(round(loss.at / self.h), i, loss.rotor, loss.fraction)
                         for i, d in enumerate(self.disturbances) for loss in d.rotor_losses()})
        saved = [p.model.actuator_gainprm[ids, 0].copy() for p, ids in zip(self.plants, self.rotors)]
        start = self.start        # 0, or where a restored checkpoint stopped
        try:
            with captured_warnings():     # a warning marks its sample failed; not printed
                for step, i, rotor, fraction in losses:
                    if step < start:      # a resumed loop: the losses it had already met
                        self.plants[i].model.actuator_gainprm[self.rotors[i][rotor - 1], 0] *= 1 - fraction
                while start < n_steps:
                    self.start = start
                    if stop is not None and stop():
                        return "interrupted"
                    # Where to go back to if stop() says so inside the block (_stopping): what is
                    # kept (the blocks handed on, the checkpoint) always ends on a block boundary.
                    # Neither taken nor polled inside at 10 samples or fewer (a run): between blocks only.
                    inside = stop is not None and self._per_call() < block_steps
                    before = self.checkpoint() if inside else None
                    self._stop = stop if inside else None        # polled inside the block (_stopping)
                    for step, i, rotor, fraction in losses:
                        if step == start:     # blocks are cut at losses, so one starts exactly there
                            model = self.plants[i].model
                            model.actuator_gainprm[self.rotors[i][rotor - 1], 0] *= 1 - fraction
                            self.gains[i, rotor - 1] *= 1 - fraction
                    n = min(block_steps, n_steps - start, *(s - start for s, *_ in losses if s > start))
                    table = self.law.tabulate(start * self.h, self.h, n, per_step=1)
                    singular = singular_point(table, self.law.nominal)
                    if singular is not None:
                        n = singular[0]
                        table = self.law.tabulate(start * self.h, self.h, n, per_step=1) if n else None
                    if n:
                        try:
                            block = self._block(start, n, table)
                        except _StoppedInBlock:
                            self.restore(before)
                            return "interrupted"
                        except PlanquadError:
                            if self.partial is not None:     # its steps before the failure stand
                                on_block(self.partial)
                            raise
                        on_block(block)
                    if singular is not None:
                        for i in np.flatnonzero(self.diverged_step < 0):
                            self.diverged_step[i], self.reasons[i] = start + n, singular[1]
                    start += n
                    self.start = start
                    if (self.diverged_step >= 0).all():
                        break           # nothing left to fly
        finally:
            self._stop = None
            for plant, ids, gains in zip(self.plants, self.rotors, saved):
                plant.model.actuator_gainprm[ids, 0] = gains
        return "completed"

    def _per_call(self) -> int:
        """Physics steps a call of the C loop takes at most: LOOP_CALL_STEPS mj_steps over the samples."""
        return max(1, LOOP_CALL_STEPS // max(1, self.S))

    def _stopping(self, k: int, *, call: bool = False) -> None:
        """Inside a block, before its step k > 0: _StoppedInBlock where stop() says so, polled every
        _per_call() steps, or before every C call of the loop (`call`: also those that go on from a
        held law's tick, sim.native.held). Python's signal handlers run between the C loop's calls,
        never inside one: a first SIGINT is seen there, as a second one is raised there (signals.py)."""
        stop = self._stop
        if stop is not None and k and (call or k % self._per_call() == 0) and stop():
            raise _StoppedInBlock

    def checkpoint(self) -> dict:
        """Everything needed to go on, bit for bit, from the block boundary it stopped at (after
        run() returned "interrupted"): each simulation's mjSTATE_INTEGRATION row and warnings,
        every sample's verdict and metric accumulators, and the step. Plain arrays (npz-able)."""
        law = {f"law.{k}": v for k, v in self.law.state().items()} if hasattr(self.law, "state") else {}
        return {**law, "start": np.array(self.start), "state": self.batch.state.copy(),
                "warning": self.batch.warning.copy(), "gains": self.gains.copy(),
                **{f"stats.{name}": getattr(self.stats, name).copy() for name in TrackingStats.FIELDS},
                "diverged_step": self.diverged_step.copy(), "x_diverged": self.x_diverged.copy(),
                "warned_diverged": self.warned_diverged.copy(), "warnings_diverged": self.warnings_diverged.copy(),
                "reasons": np.array(self.reasons, dtype=str)}

    def restore(self, checkpoint: dict) -> None:
        """Go on from a checkpoint of a loop over the same plants, law and disturbances. Arrays are
        copied into the loop's own (the native step holds their addresses)."""
        for name, target in (("state", self.batch.state), ("warning", self.batch.warning),
                             ("diverged_step", self.diverged_step), ("x_diverged", self.x_diverged),
                             ("warned_diverged", self.warned_diverged), ("gains", self.gains),
                             ("warnings_diverged", self.warnings_diverged)):
            if checkpoint[name].shape != target.shape:
                raise ValueError(f"checkpoint {name}: shape {checkpoint[name].shape}, expected {target.shape}")
            np.copyto(target, checkpoint[name])
        for name in TrackingStats.FIELDS:
            np.copyto(getattr(self.stats, name), checkpoint[f"stats.{name}"])
        self.reasons = [str(r) for r in checkpoint["reasons"]]
        if hasattr(self.law, "set_state"):
            self.law.set_state({k[len("law."):]: v for k, v in checkpoint.items() if k.startswith("law.")})
        self.start = int(checkpoint["start"])

    def _block(self, start: int, n: int, table: LawTable) -> SampledBlock:
        # The noise the continuous law would see at the step starts (half-step grid, even points).
        noises = [d.noise(2 * start, 2 * n - 1) for d in self.disturbances]
        noise = (np.stack([np.zeros((n, 6)) if v is None else v[::2] for v in noises], axis=2)
                 if any(v is not None for v in noises) else None)                   # (n, 6, S)
        forces = (np.stack([d.force(table.t) for d in self.disturbances], axis=2)
                  if any(d.has_force for d in self.disturbances) else None)       # (n, 2, S)
        self.air_table = (np.ascontiguousarray(np.stack([a.table(table.t) for a in self.airs], axis=2))
                          if self.airs is not None else None)                       # (n, 3, S)
        adaptive = None if table.p_zdot is None else tuple(
            np.ascontiguousarray(a) for a in (table.dx_ref_dg, table.du_ff_dg, table.p_zdot))
        # e = (x + noise) − x_ref, computed as x − (x_ref − noise), as the continuous law does
        x_seen_ref = table.x_ref if noise is None else table.x_ref[:, :, None] - noise
        if hasattr(self.native, "load_user"):     # a compiled controller or a flight computer: the block's
            # reference and noise as given
            self.native.load_user(table=table, noise=noise, signals=None)
        if self.native is not None and not self.record:
            self._native_steps(start, n, table, x_seen_ref, forces, adaptive, None)
            return SampledBlock(start, table, None, None, None, None, None, self._explain(start, n, table))
        X, U, CMD, ACT, warned, SIG, Z, MOT = (buffer[:n] for buffer in self._buffers(n))
        self.aero = np.zeros((n, self.S, 10)) if self.airs is not None else None
        try:
            if self.native is not None:
                if self.motor is not None:
                    self.native.load_motor(MOT)
                if hasattr(self.native, "load_user") and (SIG.shape[2] or Z.shape[2]):
                    self.native.load_user(table=table, noise=noise, signals=SIG if SIG.shape[2] else None,
                                          states=Z if Z.shape[2] else None)
                self._native_steps(start, n, table, x_seen_ref, forces, adaptive, ((X, U, CMD, ACT), warned))
            else:
                self._python_steps(start, n, table, noise, forces, (X, U, CMD, ACT, SIG, Z, MOT), warned)
        except PlanquadError:
            if self.done:    # hand on the steps before the failing one, judged as usual
                self.partial = self._finish(start, self.done, dataclasses.replace(
                    table, t=table.t[:self.done]), X[:self.done], U[:self.done], CMD[:self.done],
                    ACT[:self.done], warned[:self.done], SIG[:self.done], Z[:self.done], MOT[:self.done])
            raise
        return self._finish(start, n, table, X, U, CMD, ACT, warned, SIG, Z, MOT)

    def _finish(self, start, n, table, X, U, CMD, ACT, warned, SIG, Z, MOT) -> SampledBlock:
        """The block's thrusts, saturation, verdicts and metrics from its records."""
        applied = ACT if self.lagged else np.clip(CMD, self.low.T, self.high.T)
        thrust, saturated = self.gains[None] * applied, (CMD < self.low.T) | (CMD > self.high.T)
        if self.native is not None:     # judged and measured step by step in C
            alive = self._explain(start, n, table)
        else:
            alive = self._judge(start, table, X, warned)
            self.stats.update_arrays(X, table.x_ref[:n], saturated, thrust, alive)
        aero = None if self.aero is None else self.aero[:n]
        return SampledBlock(start, table, X, U, CMD, thrust, saturated, alive,
                            SIG if SIG.shape[2] else None, Z if Z.shape[2] else None, aero,
                            MOT if self.motor is not None else None)

    def _native_steps(self, start: int, n: int, table: LawTable, x_ref: np.ndarray,
                      forces: np.ndarray | None, adaptive: tuple | None, records: tuple | None) -> None:
        """n steps with the law, the verdicts and the metrics in C; records ((x, u, cmd, act),
        warned) filled when given."""
        self.native.set_block(start, table.x_ref)
        self.native.load(low=np.ascontiguousarray(self.low), high=np.ascontiguousarray(self.high),
                         x_ref=np.ascontiguousarray(x_ref), u_ff=np.ascontiguousarray(table.u_ff),
                         K=np.ascontiguousarray(table.K),
                         force=None if forces is None else np.ascontiguousarray(forces),
                         records=None if records is None else records[0],
                         warned=None if records is None else records[1], adaptive=adaptive,
                         air=self.air_table, aero_records=self.aero if records is not None else None)
        self.done = 0
        if self.loop is not None:
            # At most LOOP_CALL_STEPS mj_steps a C call: Python's signal handlers run between calls
            # (they cannot while C runs), so a first SIGINT is seen between them (_stopping: the
            # block is dropped) and a second one stops at once (signals.py), as between the
            # per-step path's calls; the same bits in any split.
            per_call = self._per_call()
            turn = getattr(self.native, "law_turn", None)     # a law in Python at its ticks (sim.native.held)
            while self.done < n:
                self._stopping(self.done, call=True)
                end = min(n, self.done + per_call)
                self.done = self.loop.run(self.done, end)
                if self.done < end:
                    error = self.loop.error((start + self.done) * self.h)
                    if error is None and turn is not None and turn(self.done):
                        continue        # the command of the tick it stopped at given: on from there
                    raise error if error is not None else self.native.failure(self.done)
            return
        for k in range(n):
            self._stopping(k)
            self.native.step(k)
            self._batch_step(start + k)
            self.done = k + 1

    def _batch_step(self, step: int) -> None:
        """batch.step(), MuJoCo's error inside it one PhysicsError line (step: the run's step)."""
        try:
            self.batch.step()
        except mujoco.batch.SimulationError as error:
            from planquad.errors import physics_error

            sample = int(error.ids[0])
            raise physics_error(self.batch.error(sample), step * self.h,
                                sample if self.S > 1 else None) from None

    def _buffers(self, n: int) -> tuple[np.ndarray, ...]:
        """The block's records x, u, cmd, act, warned, signals, states, motor, reused from block to block (each
        block is handed on, and consumed or copied, before the next one is stepped)."""
        if getattr(self, "_records", None) is None or len(self._records[0]) < n:
            S = self.S
            self._records = (np.empty((n, S, 6)), np.empty((n, S, 2)), np.empty((n, S, 2)),
                             np.empty((n, S, 2)), np.empty((n, S), dtype=bool),
                             np.empty((n, S, len(self.law.signal_names))),
                             np.empty((n, S, len(logged_states(self.law)))),
                             np.empty((n, S, 0 if self.motor is None else len(self.plants[0].motor.log_names()))))
        return self._records

    def _python_steps(self, start: int, n: int, table: LawTable, noise: np.ndarray | None,
                      forces: np.ndarray | None, records: tuple, warned: np.ndarray) -> None:
        """n steps of the law in Python, `law.step` over the S samples (for the TrackingLaw, the
        reference its native step is held to, bit for bit). `self.done` counts the steps done."""
        X, U, CMD, ACT, SIG, Z, MOT = records
        index, law = self.index, self.law
        first = self.plants[0]
        rotor_act = first.rotor_act_index() if first.lagged else None
        if self.motor is not None:
            motor_act, motor_actuators = first.motor_act_index(), first.motor_actuators()
            battery = first.battery_index() if self.motor.battery else None
        state_act = self.plants[0].controller_act_index()
        self.done = 0
        self._warned_in_block = self.diverged_step >= 0     # their verdicts stand: not theirs to record
        for k in range(n):
            self._stopping(k)
            x = np.concatenate((self.qpos, self.qvel), axis=1)[:, index.state].T      # (6, S)
            u, cmd, zdot, signals = law.step(table, k, x, self.act[:, state_act].T, low=self.low,
                                             high=self.high, noise=None if noise is None else noise[k],
                                             step=start + k)
            drive = cmd
            if self.motor is not None:      # ω̇ and the thrust at the step's start, held over the step
                charge = self.act[:, battery[0]] if battery else None
                _, omega_dot, drive, _, row = motor_step(self.motor, cmd, self.act[:, motor_act].T, charge)
                self.ctrl[:, motor_actuators] = omega_dot.T
                if battery:
                    self.ctrl[:, battery[1]] = row[-1]
                MOT[k] = row.T
            self.ctrl[:, index.actuators] = drive.T
            self.ctrl[:, index.controller] = zdot.T
            if self.airs is not None:
                self._aero(k, x, cmd, forces, drive if self.motor is not None else None,
                           self.act[:, motor_act].T if self.motor is not None else None)
            elif forces is not None:
                self.xfrc[:, self.body, 0], self.xfrc[:, self.body, 2] = forces[k]
            X[k], U[k], CMD[k], SIG[k] = x.T, u.T, cmd.T, signals.T
            if Z.shape[2]:
                Z[k] = self.act[:, state_act]
            ACT[k] = self.act[:, rotor_act] if rotor_act is not None else drive.T if self.motor is not None else 0.0
            # Raised by a step before k; the whole array first, as it is almost always clean.
            warnings = self.batch.warning
            warned[k] = warned_rows(warnings, self.warning_field) if np.count_nonzero(warnings) else False
            if warned[k].any():     # what the reason names, if the sample diverges here (_judge)
                now = np.flatnonzero(warned[k] & ~self._warned_in_block)
                self.warnings_diverged[now] = warnings[now, :, self.warning_field]
                self._warned_in_block[now] = True
            self._batch_step(start + k)
            self.done = k + 1

    def _aero(self, k: int, x: np.ndarray, cmd: np.ndarray, forces: np.ndarray | None,
              drive: np.ndarray | None = None, speeds: np.ndarray | None = None) -> None:
        """The aerodynamic wrench at step k's start into xfrc_applied, held over the step (the twin
        of the native step's): each sample's from its state x (6, S), the thrust its rotors give
        now (with motors their thrust `drive` (2, S) and speeds (2, S); else the filter's act with
        lag, or the command cmd (2, S) clamped) and the air."""
        from planquad.sim.aero import wrench

        if drive is not None:
            applied = drive
        else:
            applied = (self.act[:, self.plants[0].rotor_act_index()].T if self.lagged
                       else np.clip(cmd, self.low, self.high))
        thrust = self.gains.T * applied                                              # (2, S)
        for i, air in enumerate(self.airs):
            w, record = wrench(air.params, x[:, i:i + 1], thrust[:, i:i + 1], self.air_table[k][:, i:i + 1],
                               air.mean, motor=None if speeds is None else speeds[:, i:i + 1])
            if forces is not None:
                self.xfrc[i, self.body, 0] = forces[k, 0, i] + w[0, 0]
                self.xfrc[i, self.body, 2] = forces[k, 1, i] + w[1, 0]
            else:
                self.xfrc[i, self.body, 0], self.xfrc[i, self.body, 2] = w[0, 0], w[1, 0]
            self.xfrc[i, self.body, 4] = w[2, 0]
            if self.aero is not None:
                self.aero[k, i] = record[:, 0]

    def _judge(self, start: int, table: LawTable, X: np.ndarray, warned: np.ndarray) -> np.ndarray:
        """alive (n, S): the steps before each sample's first bad one (planquad.sim.verdict);
        marks the samples that diverge here, with the reason.

        Judged once per block from the recorded states: a sample goes on being stepped after
        it fails (its later steps do not count), so the verdict need not wait on every step.
        """
        first = first_bad(X, table.x_ref[:len(X)], self.max_position_error, warned)     # (S,)
        first = np.where(self.diverged_step < 0, first, 0)                   # dead before the block
        for i in np.flatnonzero((self.diverged_step < 0) & (first < len(X))):
            k = first[i]
            self.diverged_step[i] = start + k
            if not warned[k, i]:        # as the native judge: the (zero) entries at that step
                self.warnings_diverged[i] = 0
            self.reasons[i] = self._reason(X[k, i], table.x_ref[k], warned[k, i], table.t[k], i)
        return np.arange(len(X))[:, None] < first[None, :]

    def _explain(self, start: int, n: int, table: LawTable) -> np.ndarray:
        """alive (n, S) from the verdicts the native step gave, and the reasons of those given
        in this block (from the state it kept where each diverged)."""
        for i in np.flatnonzero((self.diverged_step >= start) & (self.diverged_step < start + n)):
            if not self.reasons[i]:
                k = self.diverged_step[i] - start
                self.reasons[i] = self._reason(self.x_diverged[i], table.x_ref[k], self.warned_diverged[i],
                                               table.t[k], i)
        return (self.diverged_step < 0) | (start + np.arange(n)[:, None] < self.diverged_step)

    def _reason(self, x: np.ndarray, x_ref: np.ndarray, warned: bool, t: float, i: int) -> str:
        warning = None
        if warned:
            # 0.7.0 named the warnings at the block's end (its later steps' too), as its logs say
            at = self.batch.warning[i, :, 0] if self.warning_field == WARNING_LASTINFO else self.warnings_diverged[i]
            names = ", ".join(WARNINGS[w] for w in np.flatnonzero(at))
            warning = f"MuJoCo warning: {names} in the step before t = {t:.4f} s"
        return reason(x, x_ref, t, self.max_position_error, warning=warning)


def _held(law) -> bool:
    """Whether law is a running flight computer whose law runs in Python at its ticks and whose
    steps between can run in C (planquad.sim.native.held)."""
    if not _flight_computer(law):
        return False
    from planquad.sim.native.held import not_held_because

    return not_held_because(law) is None


def _flight_computer(law) -> bool:
    """Whether law is a running flight computer (planquad.avionics), whose loop has its own C step."""
    from planquad.avionics.flight_computer import RunningFlightComputer

    return isinstance(law, RunningFlightComputer)


def simulate_sampled(plant: Plant, law, *, n_steps: int, x0: np.ndarray,
                     max_position_error: float, sink: Callable[[StepBlock], None],
                     block_steps: int = 2000, stop: Callable[[], bool] | None = None,
                     disturbances: Disturbances = Disturbances(), native=None, sensors=None,
                     loop: bool | None = None, warning_field: int = WARNING_COUNT) -> Outcome:
    """sim.simulate's contract with the law sampled at each step's start (a SampledLoop of one;
    loop and warning_field as SampledLoop's)."""
    # A controller failing at its first call (its initial command or states) raises: nothing flew.
    loop = SampledLoop([plant], law, x0, max_position_error=max_position_error, disturbances=[disturbances],
                       native=native, sensors=None if sensors is None else [sensors], loop=loop,
                       warning_field=warning_field)
    kind = "python" if loop.native is None else getattr(loop.native, "law_kind", "native")
    done = 0

    def hand_on(block: SampledBlock) -> None:
        nonlocal done
        k = int(block.alive[:, 0].sum())     # the counted steps are a prefix of the block
        done = block.start + k
        if k:
            sink(step_block(block, 0, k))

    try:
        status = loop.run(n_steps, hand_on, block_steps=block_steps, stop=stop)
    except ControllerError as error:      # the controller's failure ends the run, logged
        if loop.diverged_step[0] >= 0:    # diverged before it failed: that ended the run
            return Outcome("diverged", int(loop.diverged_step[0]), loop.reasons[0], kind)
        return Outcome("failed", done, str(error), kind)
    if loop.diverged_step[0] >= 0:
        return Outcome("diverged", int(loop.diverged_step[0]), loop.reasons[0], kind)
    if status == "interrupted":
        return Outcome("interrupted", done, "interrupted", kind)
    return Outcome("completed", n_steps, "", kind)


def engine_for(sampling: str, *, warning_field: int = WARNING_COUNT) -> Callable[..., Outcome]:
    """The engine of a controller.sampling: "continuous" (simulate) or "step" (simulate_sampled,
    reading batch.warning at warning_field: a Scenario's). The continuous engine reads MjData's
    warning counts in every release."""
    if sampling == "step":
        return functools.partial(simulate_sampled, warning_field=check_warning_field(warning_field))
    return simulate


def step_block(block: SampledBlock, sample: int, k: int) -> StepBlock:
    """The first k steps of one sample as the StepBlock a log records (copies: the loop
    reuses its buffers for the next block while a logging thread still writes this one)."""
    table = block.table
    return StepBlock(t=table.t[:k], x=block.x[:k, sample].copy(), x_ref=table.x_ref[:k],
                     flat_X=table.flat[:k, 0], flat_Z=table.flat[:k, 1], u_ff=table.u_ff[:k],
                     u=block.u[:k, sample].copy(), thrust_cmd=block.cmd[:k, sample].copy(),
                     thrust=block.thrust[:k, sample],
                     saturated=block.saturated[:k, sample].astype(float), kappa_plus=table.kappa[:k],
                     signals=None if block.signals is None else block.signals[:k, sample].copy(),
                     states=None if block.states is None else block.states[:k, sample].copy(),
                     aero=None if block.aero is None else block.aero[:k, sample].copy(),
                     motor=None if block.motor is None else block.motor[:k, sample].copy())
