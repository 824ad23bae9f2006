"""The gym's flight computers in C: every environment's loop stepped by one call a physics step.

Each environment of a planquad.gym.core.BatchCore flying a flight computer has its own episode,
reset at its own step. `GymFlight` keeps every environment's running loop (its step counter, the
phase of its control rate, its commands in flight, its sensors' biases and draws, its filter) in
the arrays of one planquad_flight_each (planquad/sim/native/avionics.c), so that a physics step
of all environments is one C call (planquad_flight_each_step) and one Batch.step: the twin, bit
for bit, of S RunningFlightComputer objects of one sample each stepped in Python (the path
planquad.gym.core takes otherwise, and where `not_native_because` names a reason).

Per environment step the tables are gathered for each environment's own steps k .. k+repeat (its
law's tables, tabulated in blocks as the Python path's); the sensors' normals are drawn in C per
measurement from each environment's seeds (avionics.c, as SensorBank draws them).
"""

from __future__ import annotations

import collections

import numpy as np

from planquad.avionics.flight_computer import filter_failure
from planquad.avionics.sensors import CHANNELS
from planquad.sim.native.ekf import set_filter
from planquad.sim.native.flight import FlightBatchLaw

BLOCK = 1000            # steps of a law's tables computed at a time (planquad.gym.core.BLOCK)


def not_native_because(laws) -> str | None:
    """Why the environments' flight computers (`laws`, one design each) run in Python, or None."""
    first = laws[0]
    if not hasattr(first, "bind"):
        return "no flight computer"
    for law in laws:
        if not hasattr(law, "bind"):
            return "some environments fly without a flight computer"
        if law.not_native_because is not None:
            return law.not_native_because
        if law.inner.params.adaptive:
            return "the adaptive law (controller.adaptation) under a flight computer runs in Python in the gym"
        if _structure(law) != _structure(first):
            return ("the environments' flight computers differ in rate, delay, sensors, estimator or the "
                    "law's structure (one C loop flies one design)")
    return None


def _structure(law) -> tuple:
    """What one C loop fixes for all its environments."""
    p = law.inner.params
    sensors = law.sensors
    channels = () if sensors is None else tuple((n, c.rate) for n, c in sensors.channels().items())
    return (law.options, channels, float(law.inner.nominal.arm), np.asarray(p.mix, dtype=float).tobytes(),
            p.n_gain, bool(p.integral), len(law.state_names), law.h)


class GymFlight(FlightBatchLaw):
    """The C loop of a BatchCore's S flight computers (`core.running`, one sample each)."""

    def __init__(self, core):
        self.core = core
        first = core.running[0]
        x0 = np.stack([core.state()[i] for i in range(core.S)])
        running = first.design.bind([core.scenarios[i].sensors for i in range(core.S)], x0)
        super().__init__(core.batch, core.plants, running)
        e, S = self.each, core.S
        self.capacity = int(self.flight.capacity)
        self.head, self.count = np.zeros(S, dtype=np.int32), np.zeros(S, dtype=np.int32)
        self.ring_step = np.zeros((S, self.capacity), dtype=np.int64)
        self.ring_time = np.zeros((S, self.capacity))
        self.applied_time = np.full(S, -1.0)
        self.live = np.zeros(S, dtype=np.uint8)
        self.action, self.hover = np.zeros((S, 2)), np.zeros(S)
        self.out_cmd, self.out_u = np.zeros((S, 2)), np.zeros((S, 2))
        self.out_signals = np.zeros((S, max(1, int(self.flight.n_signal))))
        e.S, e.failed = S, -1
        e.step = self._pointer("step", core.k, "long long *")
        e.live = self._pointer("live", self.live, "unsigned char *")
        e.head, e.count = (self._pointer(n, getattr(self, n), "int *") for n in ("head", "count"))
        e.ring_step = self._pointer("ring_step", self.ring_step, "long long *")
        for name in ("ring_time", "applied_time", "action", "hover", "out_cmd", "out_u", "out_signals"):
            setattr(e, name, self._pointer(name, getattr(self, name)))
        e.scale, e.residual = float(core.scale), int(core.residual)
        c = self.flight
        c.base.low, c.base.high = self._pointer("low", core.low), self._pointer("high", core.high)
        self.tables: dict[int, tuple] = {}          # id(design) -> (design, {block: arrays})
        self._step_each = self.module.lib.planquad_flight_each_step
        self._loop_for(core)
        for i in range(S):
            self.place(i)

    def _loop_for(self, core) -> None:
        """The C loop over an environment step's physics steps (planquad_gym_env_step), or
        `not_loop_because` saying why each physics step returns to Python."""
        from planquad.errors import NativeUnavailable
        from planquad.sim.native.loop import NativeLoop, not_loop_because

        self.loop, self.not_loop_because = None, not_loop_because(self)
        if self.not_loop_because is not None:
            return
        self.gym = self.module.ffi.new("planquad_gym_loop *")
        try:
            self.loop = NativeLoop(core.batch, core.plants, self, nthread=core.batch.nthread,
                                   ctx=self.module.ffi.addressof(self.gym, "loop"))
        except NativeUnavailable as error:
            self.not_loop_because = str(error)
            return
        g, reward = self.gym, core.reward
        g.each, g.live = self.each, self.each.live
        g.h = float(core.h)
        g.position_scale, g.action_weight, g.diverged = (float(reward.position_scale), float(reward.action_weight),
                                                         float(reward.diverged))
        self._env_step = self.module.lib.planquad_gym_env_step

    def _new_flight(self):
        self.each = self.module.ffi.new("planquad_flight_each *")
        return self.module.ffi.addressof(self.each, "f")

    # -- environments -------------------------------------------------------------------------

    def place(self, i: int) -> None:
        """Environment i at the start of its episode: its running computer's state and constants
        (core.running[i], just bound) into row i."""
        running = self.core.running[i]
        cmd, u, when = running.applied
        self.applied_cmd[i], self.applied_u[i], self.applied_time[i] = cmd[:, 0], u[:, 0], when
        self.head[i] = self.count[i] = 0
        m = len(running.state_names)
        if m:
            self.zdot[i, :m] = running.zdot[:, 0]
        bank = running.sensors
        for ci, name in enumerate(self.names):
            arrays, n = self.channels[name], len(CHANNELS[name])
            arrays["std"][:, i] = bank.std[name][:n, 0]
            arrays["walk"][:, i] = bank.walk[name][:, 0]
            for field in ("bias", "latest", "previous"):
                arrays[field][:, i] = getattr(bank, field)[name][:, 0]
            self.keep[f"{name}.seed"][i] = bank.seeds[name][0]     # its draws' Philox key
        reference = running.filter
        if reference is not None:
            set_filter(self.keep["ekf"][i], reference, 0)
            self.ekf_x[i], self.ekf_P[i] = reference.x[0], reference.P[0]
            for name in self.names:
                self.keep[f"{name}.r"][i] = reference.R[name][0]
            if running.rotor_thrust is not None:
                self.rotor_thrust[i] = running.rotor_thrust[:, 0]
        self.hover[i] = self.core.hover(i)
        if self.loop is not None:
            self.loop.set_model(i, self.core.plants[i].model)      # the batch's set_models follows
        design = self.core.laws[i]
        self.tables.setdefault(id(design), (design, {}))
        if len(self.tables) > 4:                        # designs no env flies any more
            flown = {id(law) for law in self.core.laws}
            for key in [key for key in self.tables if key not in flown]:
                del self.tables[key]

    def store(self, i: int) -> None:
        """Row i's state back into core.running[i] (the Python path goes on from there)."""
        running = self.core.running[i]
        running.applied = (self.applied_cmd[i][:, None].copy(), self.applied_u[i][:, None].copy(),
                           float(self.applied_time[i]))
        cap = self.capacity
        running.in_flight = collections.deque(
            (int(self.ring_step[i, slot]), self.flight_cmd[slot, i][:, None].copy(),
             self.flight_u[slot, i][:, None].copy(), float(self.ring_time[i, slot]))
            for slot in ((self.head[i] + j) % cap for j in range(self.count[i])))
        m = len(running.state_names)
        if m:
            running.zdot = self.zdot[i, :m][:, None].copy()
        for name, arrays in self.channels.items():
            for field in ("bias", "latest", "previous"):
                getattr(running.sensors, field)[name] = arrays[field][:, i:i + 1].copy()
        if running.filter is not None:
            running.filter.x, running.filter.P = self.ekf_x[i:i + 1].copy(), self.ekf_P[i:i + 1].copy()
            if running.rotor_thrust is not None:
                running.rotor_thrust = self.rotor_thrust[i][:, None].copy()

    # -- an environment step ------------------------------------------------------------------

    def prepare(self, a: np.ndarray, live: np.ndarray, repeat: int) -> None:
        """Before an environment step of the live envs: the action (S, 2) and each env's tables
        for its steps k .. k+repeat."""
        core = self.core
        self.action[:] = a
        ks = core.k[None, :] + np.arange(repeat + 1)[:, None]            # (repeat+1, S)
        self._gather(ks)

    def _gather(self, ks: np.ndarray) -> None:
        """x_ref (rows, S, 6) at ks (the end's one-point table at n_steps), u_ff where each
        command lands, K and t at min(ks, n_steps − 1): from each env's law's block tables."""
        core, S = self.core, self.S
        rows = ks.shape[0]
        if getattr(self, "x_ref", None) is None or self.x_ref.shape[0] != rows:
            ng = int(self.flight.base.law.n_gain)
            self.x_ref, self.u_ff = np.zeros((rows, S, 6)), np.zeros((rows, S, 2))
            self.K, self.t = np.zeros((rows, S, 2, ng)), np.zeros((rows, S))
            e = self.each
            for name in ("x_ref", "u_ff", "K", "t"):
                setattr(e, name, self._pointer(f"gathered.{name}", getattr(self, name)))
        n_steps = core.n_steps
        inside = np.minimum(ks, n_steps - 1)
        designs = [id(core.laws[i]) for i in range(S)]
        keys = {}
        for i, d in enumerate(designs):
            keys.setdefault(d, []).append(i)
        for d, envs in keys.items():
            design, blocks = self.tables[d]
            envs = np.array(envs)
            sub = inside[:, envs]
            wanted = np.unique(sub // BLOCK)
            for block in wanted:
                mask = (sub // BLOCK) == block
                x_ref, u_ff, K, t = self._block(design, blocks, int(block))
                at = sub[mask] - block * BLOCK
                r_idx, e_idx = np.nonzero(mask)
                self.x_ref[r_idx, envs[e_idx]] = x_ref[at]
                self.u_ff[r_idx, envs[e_idx]] = u_ff[at]
                self.K[r_idx, envs[e_idx]] = K[at]
                self.t[r_idx, envs[e_idx]] = t[at]
            for block in [b for b in blocks if b not in wanted]:
                del blocks[block]                      # no env of this law is there any more
            end = ks[:, envs] >= n_steps
            if end.any():
                table, j = core.row(int(envs[0]), n_steps)
                r_idx, e_idx = np.nonzero(end)
                self.x_ref[r_idx, envs[e_idx]] = table.x_ref[j]

    def _block(self, design, blocks: dict, block: int):
        """One block of design's tables as the Python path computes them (RunningFlightComputer.
        tabulate: the inner law's table and the feedforward where each command lands)."""
        if block not in blocks:
            core = self.core
            i = next(i for i in range(self.S) if core.laws[i] is design)
            running = core.running[i]
            n = min(BLOCK, core.n_steps - block * BLOCK)
            table = running.tabulate(block * BLOCK * core.h, core.h, n, per_step=1)
            blocks[block] = (np.ascontiguousarray(table.x_ref), np.ascontiguousarray(running._landing_u_ff),
                             np.ascontiguousarray(table.K), np.ascontiguousarray(table.t))
        return blocks[block]

    def physics_step(self, r: int, ids: np.ndarray) -> None:
        """Row r of the environment step for envs ids: every computer in C, then (in Python, as the
        Python path) the forces and aerodynamics of the envs that have them."""
        self.live[:] = 0
        self.live[ids] = 1
        if not self._step_each(self.each, r):
            i = int(self.each.failed)
            raise filter_failure(int(self.core.k[i]), self.h)

    def env_step(self, live: np.ndarray, repeat: int):
        """After prepare(): the whole environment step of the live envs (S,) bool in C, as
        BatchCore.step's Python loop over its physics steps (no per-step hook; forces and
        aerodynamics are Python's). Returns (reward, terminated, truncated, steps), (S,) each."""
        core, g, S = self.core, self.gym, self.S
        reward, steps = np.zeros(S), np.zeros(S, dtype=np.int64)
        terminated, truncated = np.zeros(S, dtype=bool), np.zeros(S, dtype=bool)
        self.live[:] = live
        g.n_steps = int(core.n_steps)
        g.integral = self._pointer("integral", core.integral)
        g.bound = self._pointer("bound", core.bound)
        g.reward = self._pointer("reward", reward)
        g.steps = self._pointer("steps", steps, "long long *")
        g.terminated = self._pointer("terminated", terminated.view(np.uint8), "unsigned char *")
        g.truncated = self._pointer("truncated", truncated.view(np.uint8), "unsigned char *")
        if not self._env_step(g, repeat):
            if g.loop.error_sample >= 0:     # MuJoCo raised inside mj_step (loop.c): one line
                raise self.loop.error(float(core.k[int(g.loop.error_sample)]) * self.h)
            i = int(self.each.failed)
            raise filter_failure(int(core.k[i]), self.h)
        return reward, terminated, truncated, steps

    def ref_next(self, r: int) -> np.ndarray:
        """The reference at each env's step after row r. Shape (S, 6)."""
        return self.x_ref[r + 1]

    def signals(self) -> list:
        n = int(self.flight.n_signal)
        return [self.out_signals[i, :n].copy() for i in range(self.S)]
