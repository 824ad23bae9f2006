"""The stepping core of the Gymnasium environments: S plants of one scenario in a mujoco Batch,
advanced one physics step at a time by an external action (planquad.sim.sampled's engine, with
the law's command replaced or corrected by the action).

Observation (12,) per plant: [x − x_ref (6), x_ref (6)], x = [X, Ẋ, Z, Ż, θ, θ̇] in the
scenario's units. Action (2,) in [−1, 1]: the rotor commands as a fraction of the nominal
hover thrust per rotor, cmd = (m g / 2)·(1 + a) (residual=False), or a correction to the
law's own command, cmd = cmd_law + RESIDUAL·(m g / 2)·a (residual=True); MuJoCo clamps to
the rotors' range. Reward: −‖e_p‖²/E² − W‖a‖², E = ERROR_SCALE m, and DIVERGED on
termination. Terminated: a non-finite state, a MuJoCo warning, or ‖e_p‖ beyond the
scenario's abort.position_error. Truncated: the scenario's duration.
"""

from __future__ import annotations

import mujoco
import numpy as np

from planquad.sim.hooks import captured_warnings
from planquad.vehicle.mixer import input_from_thrust

RESIDUAL = 0.5          # the residual's full scale, as a fraction of the hover thrust per rotor
ERROR_SCALE = 0.1       # m
ACTION_WEIGHT = 0.01
DIVERGED = -100.0
BLOCK = 1000            # steps of the law's tables computed at a time


class BatchCore:
    """S copies of the scenario's plant (`plants`: S Plants of one structure) under its law."""

    def __init__(self, scenario, plants, law, *, residual: bool, nthread: int = 1):
        from mujoco.batch import Batch

        from planquad.experiments.assemble import initial_state

        self.scenario, self.law, self.residual, self.S = scenario, law, residual, len(plants)
        self.plants, first = plants, plants[0]
        self.h, self.index, self.lagged = scenario.timestep, first.index, first.lagged
        self.batch = Batch(first.model, nsim=self.S, nthread=nthread)
        self.batch.set_models([p.model for p in plants])
        self.qpos, self.qvel, self.act, self.ctrl, self.xfrc = (
            self.batch.bind(name) for name in ("qpos", "qvel", "act", "ctrl", "xfrc_applied"))
        self.x0 = initial_state(scenario)
        data = mujoco.MjData(first.model)
        first.set_state(data, self.x0, law.initial_command(self.x0), law.initial_states(self.x0))
        self.qpos[:], self.qvel[:], self.act[:] = data.qpos, data.qvel, data.act
        self.initial = self.batch.state.copy()                   # (S, nstate) the start, for resets
        low, high = first.command_range()
        self.low, self.high = np.broadcast_to(low[:, None], (2, self.S)), np.broadcast_to(high[:, None], (2, self.S))
        self.hover = scenario.model.mass * scenario.model.gravity / 2
        self.body = first.model.body("vehicle").id
        self.state_act = first.controller_act_index()
        self.k = np.zeros(self.S, dtype=np.int64)               # each plant's step in its episode
        self.n_steps = scenario.n_steps
        self._block = (-1, None)                                # (index, table) of the steps in use
        at = getattr(law, "table_at", None)                     # the built-in law: no margin evaluated
        self._end = (at(np.array([self.n_steps * self.h])) if at is not None else
                     law.tabulate(self.n_steps * self.h, self.h, 1, per_step=1))

    def _row(self, k: int):
        """(table, row) of step k. The tables cover the run's steps exactly as the sampled engine's
        do (the margin's minimum depends on the times the law is tabulated at); the state after the
        last step, k = n_steps, has a one-point table of its own."""
        if k >= self.n_steps:
            return self._end, 0
        block = k // BLOCK
        if self._block[0] != block:
            n = min(BLOCK, self.n_steps - block * BLOCK)
            self._block = (block, self.law.tabulate(block * BLOCK * self.h, self.h, n, per_step=1))
        return self._block[1], k - block * BLOCK

    def state(self) -> np.ndarray:
        """x of every plant. Shape (S, 6)."""
        return np.concatenate((self.qpos, self.qvel), axis=1)[:, self.index.state]

    def x_ref(self) -> np.ndarray:
        """The reference at each plant's step. Shape (S, 6)."""
        ref = np.empty((self.S, 6))
        for k in np.unique(self.k):             # after autoresets the plants are at a few steps
            table, j = self._row(int(min(k, self.n_steps)))
            ref[self.k == k] = table.x_ref[j]
        return ref

    def observe(self) -> np.ndarray:
        x, ref = self.state(), self.x_ref()
        return np.concatenate((x - ref, ref), axis=1)           # (S, 12)

    def step(self, action: np.ndarray):
        """One physics step with action (S, 2). Returns (obs, reward, terminated, truncated, info)
        per plant, after the step."""
        a = np.clip(np.asarray(action, dtype=float).reshape(self.S, 2), -1.0, 1.0)
        x = self.state().T                                      # (6, S)
        cmd = np.empty((2, self.S))
        u = np.empty((2, self.S))
        zdot = np.zeros((len(self.state_act), self.S))
        rotor_act = (self.act[:, self.plants[0].rotor_act_index()] if self.lagged else np.zeros((self.S, 2))).copy()
        for k in np.unique(self.k):                             # plants at the same step share a row
            rows = np.flatnonzero(self.k == k)
            table, j = self._row(int(k))
            if self.residual:
                law_u, law_cmd, law_zdot, _ = self.law.step(table, j, x[:, rows], self.act[rows][:, self.state_act].T,
                                                            low=self.low[:, rows], high=self.high[:, rows], step=int(k))
                correction = RESIDUAL * self.hover * a[rows].T
                cmd[:, rows] = law_cmd + correction
                u[:, rows] = law_u + input_from_thrust(correction.T, self.law.nominal.arm).T
                zdot[:, rows] = law_zdot
            else:
                cmd[:, rows] = self.hover * (1.0 + a[rows].T)
                u[:, rows] = input_from_thrust(cmd[:, rows].T, self.law.nominal.arm).T
            if self.scenario.disturbances.has_force:
                force = self.scenario.disturbances.force(table.t[j:j + 1])[0]
                self.xfrc[rows, self.body, 0], self.xfrc[rows, self.body, 2] = force
        self.ctrl[:, self.index.actuators] = cmd.T
        self.ctrl[:, self.index.controller] = zdot.T
        with captured_warnings():
            self.batch.step()
        self.k += 1
        x_new = self.state()
        ref = self.x_ref()
        e = x_new - ref
        position = np.hypot(e[:, 0], e[:, 2])
        warned = self.batch.warning[:, :, 0].any(axis=1)
        terminated = ~np.isfinite(x_new).all(axis=1) | warned | (position > self.scenario.abort_position_error)
        truncated = (self.k >= self.n_steps) & ~terminated
        reward = -(np.nan_to_num(position, nan=1e6) / ERROR_SCALE) ** 2 - ACTION_WEIGHT * np.sum(a**2, axis=1)
        reward = np.where(terminated, DIVERGED, reward)
        obs = np.nan_to_num(np.concatenate((e, ref), axis=1), nan=0.0, posinf=1e6, neginf=-1e6)
        return obs, reward, terminated, truncated, {"cmd": cmd.T.copy(), "x": x.T.copy(), "u": u.T.copy(),
                                                    "rotor_act": rotor_act, "x_next": x_new}

    def reset(self, rows: np.ndarray) -> None:
        """Put plants `rows` back at the start."""
        self.batch.state[rows] = self.initial[rows]
        self.batch.warning[rows] = 0
        self.k[rows] = 0
