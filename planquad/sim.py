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

    At the first stage of each step (the step's start, the loop's `record_at`) it
    also records what it saw and sent, so the log holds exactly what was applied.
    """

    def __init__(self, plant: Plant, law: TrackingLaw, capacity: int):
        self.state_index = plant.index.state
        self.actuators = plant.index.actuators
        self.act_index = plant.model.actuator_actadr[self.actuators] if plant.lagged else None
        self.mix = law.mix
        self.x = np.zeros((capacity, 6))
        self.u = np.zeros((capacity, 2))
        self.cmd = np.zeros((capacity, 2))
        self.act = np.zeros((capacity, 2))
        self.record_at = -1

    def load(self, table: LawTable) -> None:
        self.t0, self.inv_dt = table.t0, 1.0 / table.dt
        self.x_ref, self.u_ff, self.K = table.x_ref, table.u_ff, table.K

    def __call__(self, model, data) -> None:
        j = round((data.time - self.t0) * self.inv_dt)
        x = np.concatenate((data.qpos, data.qvel))[self.state_index]
        u = self.u_ff[j] - self.K[j] @ (x - self.x_ref[j])
        cmd = self.mix @ u
        data.ctrl[self.actuators] = cmd
        if j == self.record_at:
            i = j >> 1
            self.x[i], self.u[i], self.cmd[i] = x, u, cmd
            if self.act_index is not None:
                self.act[i] = data.act[self.act_index]


@dataclasses.dataclass(frozen=True)
class Outcome:
    """How a run ended: "completed" or "diverged" (with the reason), and the steps simulated."""

    status: str
    steps: int
    reason: str = ""


def _block(plant: Plant, table: LawTable, callback: StageCallback, n: int) -> StepBlock:
    """The first n recorded steps as a StepBlock (step i sits at grid index 2i)."""
    even = slice(0, 2 * n, 2)
    return StepBlock(
        t=table.t[even],
        x=callback.x[:n].copy(), x_ref=table.x_ref[even], flat_X=table.flat[even, 0],
        flat_Z=table.flat[even, 1], u_ff=table.u_ff[even], u=callback.u[:n].copy(),
        thrust_cmd=callback.cmd[:n].copy(),
        thrust=plant.applied_thrust(callback.cmd[:n], callback.act[:n]))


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
        return i, f"state became non-finite at t = {block.t[i]:.4f} s"
    return i, (f"position error {error[i]:.6g} m at t = {block.t[i]:.4f} s exceeds "
               f"abort.position_error = {max_position_error:g} m")


def _warnings(data: mujoco.MjData) -> list[str]:
    return [mujoco.mjtWarning(i).name for i, w in enumerate(data.warning) if w.number > 0]


def simulate(plant: Plant, law: TrackingLaw, *, n_steps: int, x0: np.ndarray,
             max_position_error: float, sink: Callable[[StepBlock], None],
             block_steps: int = 1000) -> Outcome:
    """Run n_steps physics steps from x0 (6,), handing each block of steps to `sink`.

    A run stops at the first non-finite state, MuJoCo warning or error beyond
    `max_position_error` (m): the steps before it still reach the sink. On an
    exception (including KeyboardInterrupt) the completed steps reach the sink first.
    """
    model = plant.model
    h = model.opt.timestep
    data = mujoco.MjData(model)
    plant.set_state(data, x0, law.thrust(0.0, x0[None])[0])
    callback = StageCallback(plant, law, block_steps)
    with control_callback(callback):
        for start in range(0, n_steps, block_steps):
            n = min(block_steps, n_steps - start)
            table = law.tabulate(start * h, h / 2, 2 * n + 1)
            callback.load(table)
            i = 0
            try:
                for i in range(n):
                    callback.record_at = 2 * i
                    data.time = (start + i) * h  # keep MuJoCo's clock on the table's grid
                    mujoco.mj_step(model, data)
            except BaseException:
                # MjData is left mid-step (DESIGN.md): keep the steps that completed, stop.
                sink(_block(plant, table, callback, i))
                raise
            block = _block(plant, table, callback, n)
            bad = _first_bad_step(block, max_position_error)
            warnings = _warnings(data)
            if bad is not None or warnings:
                k, reason = bad if bad is not None else (n, "")
                if warnings:
                    reason = "; ".join(filter(None, [reason, "MuJoCo warning " + ", ".join(warnings)]))
                sink(_block(plant, table, callback, k))
                return Outcome("diverged", start + k, reason)
            sink(block)
    return Outcome("completed", n_steps)
