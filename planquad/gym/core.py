"""The stepping core of the Gymnasium environments: S plants in a mujoco Batch, each with its own
scenario (a plant drawn from a sweep, its own disturbance seeds), advanced by an external action
held over `repeat` physics steps (planquad.sim.sampled's engine, the law's command corrected or
replaced by the action).

Action (2,) in [−1, 1]: residual=False the rotor commands, cmd = (m g / 2)(1 + a); residual=True
a correction to the law's own command, cmd = cmd_law + residual_scale·(m g / 2)·a (m, g the
nominal model's); MuJoCo clamps to the rotors' range. Without a flight computer the law runs at
every physics step and the action is held for `repeat` of them; with one (controller.rate,
delay, sensors, estimator) the action joins the law's command when the computer computes it
and shares its zero-order hold and its delay, so `repeat` is the computer's divisor.

An environment step ends early at the physics step a plant terminates (a non-finite state, a
MuJoCo warning, or ‖e_p‖ beyond the scenario's abort.position_error) or reaches the scenario's
duration (truncated). Observation and reward: planquad.gym.shaping.
"""

from __future__ import annotations

import contextlib

import mujoco
import mujoco.batch
import numpy as np

from planquad.gym.shaping import Reward, observe
from planquad.sim.hooks import captured_warnings
from planquad.sim.sampled import warned_rows
from planquad.vehicle.mixer import input_from_thrust

RESIDUAL = 0.5          # the residual's default full scale, as a fraction of the hover thrust per rotor
BLOCK = 1000            # steps of the law's tables computed at a time


def repeat_for(scenario, law, *, control_rate: float | None, action_repeat: int | None) -> int:
    """Physics steps per action: from action_repeat, or control_rate (Hz, a whole divisor of the
    physics rate: checked, never rounded), or the flight computer's divisor, or 1."""
    computer = getattr(law, "options", None) if hasattr(law, "bind") else None
    if control_rate is not None and action_repeat is not None:
        raise ValueError("planquad.gym: give control_rate or action_repeat, not both")
    given = None if control_rate is None else f"control_rate = {control_rate:g} Hz ({{}} physics steps)"
    if control_rate is not None:
        if not (np.isfinite(control_rate) and control_rate > 0):
            raise ValueError(f"planquad.gym: control_rate must be > 0 Hz, got {control_rate}")
        steps = 1.0 / (control_rate * scenario.timestep)
        if not steps <= scenario.n_steps:       # 1e-320 Hz: an infinite hold (round() overflowed)
            raise ValueError(f"planquad.gym: control_rate = {control_rate:g} Hz holds an action longer than the "
                             f"episode ({scenario.n_steps} physics steps of {scenario.timestep:g} s)")
        if abs(steps - round(steps)) > 1e-9 * steps or round(steps) < 1:
            raise ValueError(f"planquad.gym: control_rate = {control_rate:g} Hz is not the physics rate "
                             f"({1 / scenario.timestep:g} Hz) divided by a whole number; pick e.g. "
                             f"{1 / (scenario.timestep * max(1, round(steps))):g} Hz")
        action_repeat = int(round(steps))
    if action_repeat is not None and (not isinstance(action_repeat, (int, np.integer)) or isinstance(action_repeat, bool)
                                      or not 1 <= action_repeat <= scenario.n_steps):
        # An action held past the episode holds nothing more (10**20 overflowed the engines' counters).
        raise ValueError(f"planquad.gym: action_repeat must be a whole number from 1 to the episode's "
                         f"{scenario.n_steps} physics steps, got {action_repeat!r}")
    if computer is not None:
        if action_repeat is not None and action_repeat != computer.divisor:
            asked = f"action_repeat = {action_repeat}" if given is None else given.format(action_repeat)
            raise ValueError(f"planquad.gym: the scenario's flight computer acts every {computer.divisor} physics "
                             f"steps (controller.rate); {asked} must equal it (or leave "
                             f"control_rate and action_repeat out)")
        return computer.divisor
    return 1 if action_repeat is None else int(action_repeat)


class _Corrected:
    """A flight computer's inner law with the agent's action joined to its command when the
    computer computes (so the action is held and delayed as the command is)."""

    def __init__(self, inner, hover: float, residual: bool, scale: float):
        self.inner, self.hover, self.residual, self.scale = inner, hover, residual, scale
        self.action = np.zeros((2, 1))

    def __getattr__(self, name):
        if name == "inner":
            raise AttributeError(name)
        return getattr(self.inner, name)

    def step(self, table, j, x, z, **kwargs):
        u, cmd, zdot, signals = self.inner.step(table, j, x, z, **kwargs)
        if self.residual:
            correction = self.scale * self.hover * self.action
            return u + input_from_thrust(correction.T, self.inner.nominal.arm).T, cmd + correction, zdot, signals
        cmd = self.hover * (1.0 + self.action)
        return input_from_thrust(cmd.T, self.inner.nominal.arm).T, cmd, zdot, signals


class BatchCore:
    """S plants (`plants`, one structure) of `scenarios` (one per plant: the same timestep and
    duration) under `laws` (one per plant; the same object shares its tables)."""

    def __init__(self, scenarios, plants, laws, *, residual: bool, repeat: int = 1, reward: Reward = Reward(),
                 residual_scale: float = RESIDUAL, nthread: int = 1, native: bool | None = None):
        """native: the flight computers' loop in C (None: where the design allows it and a C compiler
        is present, else Python, `not_native_because` saying why; True: raise NativeUnavailable
        instead; False: Python). The two are bit for bit the same."""
        from mujoco.batch import Batch

        self.S, self.residual, self.repeat, self.reward = len(plants), residual, int(repeat), reward
        if not (np.isfinite(residual_scale) and residual_scale > 0):
            raise ValueError(f"planquad.gym: residual_scale must be > 0, got {residual_scale}")
        self.scale = float(residual_scale)
        first = plants[0]
        if first.motor is not None:
            raise ValueError("planquad.gym: motors with a speed (plant.actuator.model: motor) are not an "
                             "environment yet; fly them with planquad run, or give the paper's lag")
        self.h, self.index, self.lagged = scenarios[0].timestep, first.index, first.lagged
        self.n_steps = scenarios[0].n_steps
        self.batch = Batch(first.model, nsim=self.S, nthread=nthread)
        self.qpos, self.qvel, self.act, self.ctrl, self.xfrc = (
            self.batch.bind(name) for name in ("qpos", "qvel", "act", "ctrl", "xfrc_applied"))
        self.body = first.model.body("vehicle").id
        self.state_act = first.controller_act_index()
        self.blank = self.batch.state[0].copy()                 # time 0, nothing warned
        self.k = np.zeros(self.S, dtype=np.int64)               # each plant's physics step in its episode
        self.integral = np.zeros((self.S, 2))                   # ∫ e_p dt
        self.previous = np.zeros((self.S, 2))                   # the last action
        self.scenarios, self.plants, self.laws = [None] * self.S, [None] * self.S, [None] * self.S
        self.running: list = [None] * self.S                    # each plant's running flight computer
        self.low, self.high = np.zeros((2, self.S)), np.zeros((2, self.S))
        self.bound, self.noisy, self.forced = np.zeros(self.S), np.zeros(self.S, dtype=bool), np.zeros(self.S, dtype=bool)
        self.aired = np.zeros(self.S, dtype=bool)              # with aerodynamics
        # Each plant's law as a small integer (the same object, the same slot; a running flight
        # computer a slot of its own), so that plants are grouped by array operations, not loops.
        self._slots: list = []
        self.slot = np.full(self.S, -1, dtype=np.int64)         # the law that commands plant i
        self.ref_slot = np.full(self.S, -1, dtype=np.int64)     # the law whose tables give its reference
        self._tables: dict[int, tuple] = {}                     # id(law) -> (block, table, end table)
        self.native = None                                      # the flight computers' C loop (planquad.gym.native)
        self.not_native_because: str | None = "no flight computer"
        for i in range(self.S):
            self.place(i, scenarios[i], plants[i], laws[i], set_models=False)
        self.batch.set_models([p.model for p in self.plants])
        self._go_native(native)

    # -- plants -------------------------------------------------------------------------------

    def place(self, i: int, scenario, plant, law, *, set_models: bool = True) -> None:
        """Plant i becomes `plant` of `scenario` under `law`, at the start of its episode."""
        from planquad.experiments.assemble import initial_state

        if scenario.timestep != self.h or scenario.n_steps != self.n_steps:
            raise ValueError(f"planquad.gym: every plant of an environment needs the same timestep and duration; "
                             f"got {scenario.timestep} s x {scenario.n_steps} steps beside {self.h} s x {self.n_steps}")
        if scenario.disturbances.noise(0, 1) is not None and hasattr(law, "bind"):
            raise ValueError("planquad.gym: a sensor_noise disturbance with a flight computer is not an environment "
                             "yet; give the computer `sensors:` instead")
        if hasattr(law, "bind") and law.options.divisor != self.repeat:
            raise ValueError(f"planquad.gym: this plant's flight computer acts every {law.options.divisor} physics steps, "
                             f"the environment every {self.repeat}; a sweep that varies controller.rate is not an "
                             f"environment (give every plant one rate)")
        if self.native is not None:
            from planquad.gym.native import not_native_because

            because = not_native_because(self.laws[:i] + [law] + self.laws[i + 1:])
            if because is not None:                              # this episode's design leaves the C loop
                self._leave_native(because)
        for old in (self.running[i], self.laws[i]):              # tables nothing else will read
            if old is not None and not any(other is old for other in self.laws[:i] + self.laws[i + 1:]):
                self._tables.pop(id(old), None)
        self.scenarios[i], self.plants[i], self.laws[i] = scenario, plant, law
        self.bound[i], self.noisy[i] = scenario.abort_position_error, scenario.disturbances.noise(0, 1) is not None
        self.forced[i] = scenario.disturbances.has_force
        self.aired[i] = scenario.disturbances.air is not None
        x0 = initial_state(scenario)
        data = mujoco.MjData(plant.model)
        plant.set_state(data, x0, law.initial_command(x0), law.initial_states(x0))
        self.batch.state[i] = self.blank
        self.qpos[i], self.qvel[i], self.act[i] = data.qpos, data.qvel, data.act
        self.low[:, i], self.high[:, i] = plant.command_range()
        self.running[i] = None
        if hasattr(law, "bind"):
            running = law.bind([scenario.sensors], x0[None])
            running.inner = _Corrected(running.inner, self.hover(i), self.residual, self.scale)
            self.running[i] = running
        self.slot[i] = self.ref_slot[i] = -1                     # plant i's old laws are let go
        self.slot[i] = self._slot_of(self.running[i] if self.running[i] is not None else law)
        self.ref_slot[i] = self._slot_of(self._reference_law(i))
        self.k[i], self.integral[i], self.previous[i] = 0, 0.0, 0.0
        if set_models:
            self.batch.set_models([p.model for p in self.plants])
        self.batch.warning[i] = 0
        if self.native is not None:
            self.native.place(i)

    def _go_native(self, native: bool | None) -> None:
        """Fly the flight computers in C where `native` and the design allow it."""
        from planquad.errors import NativeUnavailable
        from planquad.gym.native import GymFlight, not_native_because

        self.not_native_because = not_native_because(self.laws)
        if native is False:
            self.not_native_because = "native=False"
            return
        if self.not_native_because is None:
            try:
                self.native = GymFlight(self)
            except NativeUnavailable as error:
                self.not_native_because = str(error)
        if native and self.native is None:
            raise NativeUnavailable(f"planquad.gym: the flight computers run in Python: {self.not_native_because}")

    def _leave_native(self, because: str) -> None:
        """Every env's loop state out of C into its running computer; the Python path goes on."""
        for i in range(self.S):
            self.native.store(i)
            self._tables.pop(id(self.running[i]), None)       # its tables were tabulated by the C loop's
        self.native, self.not_native_because = None, because

    def _slot_of(self, law) -> int:
        """law's slot: its own if it has one, else a slot no plant uses any more, else a new one."""
        for n, other in enumerate(self._slots):
            if other is law:
                return n
        used = set(self.slot.tolist()) | set(self.ref_slot.tolist())
        free = next((n for n in range(len(self._slots)) if n not in used), len(self._slots))
        if free == len(self._slots):
            self._slots.append(law)
        else:
            self._slots[free] = law
        return free

    def restart(self, rows: np.ndarray) -> None:
        """Plants `rows` back at the start, as they are."""
        for i in np.atleast_1d(rows):
            self.place(int(i), self.scenarios[i], self.plants[i], self.laws[i], set_models=False)

    def hover(self, i: int) -> float:
        model = self.scenarios[i].model
        return model.mass * model.gravity / 2

    # -- tables -------------------------------------------------------------------------------

    def _reference_law(self, i: int):
        law = self.laws[i]
        return law.inner if hasattr(law, "bind") else law

    def row(self, i: int, k: int):
        """(table, row) of plant i's step k. The tables cover the run's steps exactly as the
        sampled engine's do; the state after the last step, k = n_steps, has a one-point table."""
        law = self._reference_law(i)
        return self._table(law, k)

    def _table(self, law, k: int):
        # Keyed by id, the law kept beside its tables: an id is only unique while its object lives.
        owner, block, table, end = self._tables.get(id(law), (None, -1, None, None))
        if owner is not law:
            block, table, end = -1, None, None
        if k >= self.n_steps:
            if end is None:
                at = getattr(law, "table_at", None)             # the built-in law: no margin evaluated
                end = at(np.array([self.n_steps * self.h])) if at is not None else \
                    law.tabulate(self.n_steps * self.h, self.h, 1, per_step=1)
                self._tables[id(law)] = (law, block, table, end)
            return end, 0
        if block != k // BLOCK:
            block = k // BLOCK
            n = min(BLOCK, self.n_steps - block * BLOCK)
            table = law.tabulate(block * BLOCK * self.h, self.h, n, per_step=1)
            self._tables[id(law)] = (law, block, table, end)
        return table, k - block * BLOCK

    # -- read-outs ----------------------------------------------------------------------------

    def state(self) -> np.ndarray:
        """x of every plant. Shape (S, 6)."""
        return np.concatenate((self.qpos, self.qvel), axis=1)[:, self.index.state]

    def x_ref(self) -> np.ndarray:
        """The reference at each plant's step. Shape (S, 6)."""
        ref = np.empty((self.S, 6))
        for rows in _groups(self.ref_slot, np.minimum(self.k, self.n_steps)):   # a few steps of a few laws
            table, j = self.row(rows[0], int(min(self.k[rows[0]], self.n_steps)))
            ref[rows] = table.x_ref[j]
        return ref

    def observe(self) -> np.ndarray:
        """The observation of every plant (planquad.gym.shaping). Shape (S, 16) float32."""
        ref = self.x_ref()
        return observe(self.state() - ref, ref, self.integral, self.previous)

    # -- stepping -----------------------------------------------------------------------------

    def step(self, action: np.ndarray, rows=None, on_physics_step=None):
        """One environment step of plants `rows` (None: all) with action (S, 2): up to `repeat`
        physics steps, fewer where a plant's episode ends. on_physics_step(live, info) is called
        after each physics step (live: the rows stepped; info: (S, ...) arrays, state x at its
        start, cmd, u, rotor_act, x_next, terminated, truncated; signals: a list of each plant's law's
        signals). Returns (obs, reward, terminated, truncated, steps),
        (S, ...) each; rows not stepped hold zeros."""
        a = np.clip(np.asarray(action, dtype=float).reshape(self.S, 2), -1.0, 1.0)
        live = np.zeros(self.S, dtype=bool)
        live[np.arange(self.S) if rows is None else np.asarray(rows, dtype=int)] = True
        reward = np.zeros(self.S)
        terminated, truncated = np.zeros(self.S, dtype=bool), np.zeros(self.S, dtype=bool)
        steps = np.zeros(self.S, dtype=np.int64)
        native = self.native
        if native is not None:
            native.prepare(a, live, self.repeat)
            if native.loop is not None and on_physics_step is None and not (self.forced | self.aired)[live].any():
                with captured_warnings():      # the whole env step in C (planquad_gym_env_step)
                    reward, terminated, truncated, steps = native.env_step(live, self.repeat)
                live[:] = False
        for r in range(self.repeat):
            ids = np.flatnonzero(live)
            if not ids.size:
                break
            if native is not None:
                info = self._native_step(r, ids, on_physics_step is not None)
                ref = native.ref_next(r)
            else:
                info = self._physics_step(a, ids)
                ref = self.x_ref()
            x_new = info["x_next"]
            e = x_new[ids] - ref[ids]
            self.integral[ids] += self.h * e[:, [0, 2]]
            position = np.hypot(e[:, 0], e[:, 2])
            warned = warned_rows(self.batch.warning[ids])       # the counts (as the sampled engine)
            bound = self.bound[ids]
            ended = ~np.isfinite(x_new[ids]).all(axis=1) | warned | ~(position <= bound)
            step_reward = np.where(ended, self.reward.diverged, self.reward.per_step(position, a[ids]))
            reward[ids] += step_reward
            steps[ids] += 1
            terminated[ids] = ended
            truncated[ids] = (self.k[ids] >= self.n_steps) & ~ended
            if on_physics_step is not None:
                on_physics_step(ids, {**info, "terminated": terminated, "truncated": truncated})
            live[ids] = ~(terminated[ids] | truncated[ids])
        stepped = steps > 0
        self.previous[stepped] = a[stepped]
        obs = self.observe()
        obs[~stepped] = 0.0
        return obs, reward, terminated, truncated, steps

    def _physics_step(self, a: np.ndarray, ids: np.ndarray) -> dict:
        """One physics step of plants ids under the action a (S, 2)."""
        x = self.state().T                                      # (6, S)
        cmd, u = np.zeros((2, self.S)), np.zeros((2, self.S))
        zdot = np.zeros((len(self.state_act), self.S))
        rotor_act = self.act[:, self.plants[0].rotor_act_index()].copy() if self.lagged else np.zeros((self.S, 2))
        signals: list = [None] * self.S                        # each plant's law's signals (k,), for its log
        for rows in _groups(self.slot[ids], self.k[ids]):       # plants at one step of one law share a call
            self._command(ids[rows].tolist(), a, x, cmd, u, zdot, signals)
        ctrl = self.ctrl[ids]
        ctrl[:, self.index.actuators] = cmd[:, ids].T
        ctrl[:, self.index.controller] = zdot[:, ids].T
        self.ctrl[ids] = ctrl
        with captured_warnings(), _physics_errors(self):
            self.batch.step(ids)
        self.k[ids] += 1
        return {"x": x.T.copy(), "cmd": cmd.T.copy(), "u": u.T.copy(), "rotor_act": rotor_act,
                "x_next": self.state(), "signals": signals}

    def _native_step(self, r: int, ids: np.ndarray, full: bool) -> dict:
        """One physics step of plants ids with every flight computer in C (row r of the environment
        step); full: the info a log or TrackEnv reads, else x_next alone."""
        extra = ids[self.forced[ids] | self.aired[ids]]
        x = self.state().T if full or extra.size else None                # (6, S)
        rotor_act = None
        if full:
            rotor_act = self.act[:, self.plants[0].rotor_act_index()].copy() if self.lagged else np.zeros((self.S, 2))
        self.native.physics_step(r, ids)
        for i in extra:                                          # as the Python path's _command
            table, j = self.row(i, int(self.k[i]))
            if self.forced[i]:
                force = self.scenarios[i].disturbances.force(table.t[j:j + 1])[0]
                self.xfrc[i, self.body, 0], self.xfrc[i, self.body, 2] = force
            if self.aired[i]:
                self._aero(i, x[:, i:i + 1], self.native.out_cmd[i].copy(), table.t[j:j + 1])
        with captured_warnings(), _physics_errors(self):
            if ids.size == self.S:
                self.batch.step()                                # all of them: no selection to make
            else:
                self.batch.step(ids)
        self.k[ids] += 1
        info = {"x_next": self.state()}
        if full:
            info.update({"x": x.T.copy(), "cmd": self.native.out_cmd.copy(), "u": self.native.out_u.copy(),
                         "rotor_act": rotor_act, "signals": self.native.signals()})
        return info

    def _command(self, rows: list[int], a, x, cmd, u, zdot, signals: list) -> None:
        i, k = rows[0], int(self.k[rows[0]])
        table, j = self.row(i, k)
        noise = None
        if self.noisy[i]:       # what the sensors add, as the sampled engine's
            noise = np.stack([self.scenarios[r].disturbances.noise(2 * k, 1)[0] for r in rows], axis=1)
        z = self.act[rows][:, self.state_act].T
        low, high = self.low[:, rows], self.high[:, rows]
        if self.running[i] is not None:
            running = self.running[i]
            running.inner.action = a[i].reshape(2, 1)
            step_table, step_j = self._table(running, k)
            u[:, rows], cmd[:, rows], zdot[:, rows], sig = running.step(step_table, step_j, x[:, rows], z, low=low,
                                                                       high=high, noise=noise, step=k)
            signals[i] = sig[:, 0]
        elif self.residual:
            law_u, law_cmd, law_zdot, sig = self.laws[i].step(table, j, x[:, rows], z, low=low, high=high,
                                                             noise=noise, step=k)
            for column, r in enumerate(rows):
                signals[r] = sig[:, column]
            correction = self.scale * self.hover(i) * a[rows].T
            cmd[:, rows] = law_cmd + correction
            u[:, rows] = law_u + input_from_thrust(correction.T, self.laws[i].nominal.arm).T
            zdot[:, rows] = law_zdot
        else:
            cmd[:, rows] = self.hover(i) * (1.0 + a[rows].T)
            u[:, rows] = input_from_thrust(cmd[:, rows].T, self.laws[i].nominal.arm).T
            for r in rows:                                      # the law did not run: nothing it signals
                signals[r] = np.full(len(self.laws[r].signal_names), np.nan)
        for r in (r for r in rows if self.forced[r]):
            force = self.scenarios[r].disturbances.force(table.t[j:j + 1])[0]
            self.xfrc[r, self.body, 0], self.xfrc[r, self.body, 2] = force
        for r in (r for r in rows if self.scenarios[r].disturbances.air is not None):
            self._aero(r, x[:, r:r + 1], cmd[:, r], table.t[j:j + 1])

    def _aero(self, r: int, x: np.ndarray, cmd: np.ndarray, t: np.ndarray) -> None:
        """Plant r's aerodynamic wrench at the step's start, held over the step, added to its force
        (as the sampled engine's, planquad.sim.sampled.SampledLoop._aero)."""
        from planquad.sim.aero import wrench

        air, plant = self.scenarios[r].disturbances.air, self.plants[r]
        applied = (self.act[r, plant.rotor_act_index()] if self.lagged
                   else np.clip(cmd, self.low[:, r], self.high[:, r]))
        thrust = plant.model.actuator_gainprm[plant.index.actuators, 0] * applied
        w, _ = wrench(air.params, x, thrust[:, None], air.table(t).T, air.mean)
        xfrc = self.xfrc[r, self.body]
        if self.forced[r]:
            xfrc[0], xfrc[2] = xfrc[0] + w[0, 0], xfrc[2] + w[1, 0]
        else:
            xfrc[0], xfrc[2] = w[0, 0], w[1, 0]
        xfrc[4] = w[2, 0]
        self.xfrc[r, self.body] = xfrc


@contextlib.contextmanager
def _physics_errors(core):
    """MuJoCo's error inside Batch.step (a model_file whose stack overflows) as one PhysicsError."""
    try:
        yield
    except mujoco.batch.SimulationError as error:
        from planquad.errors import physics_error

        i = int(error.ids[0])
        raise physics_error(core.batch.error(i), float(core.k[i]) * core.h, i if core.S > 1 else None) from None


def _groups(slots: np.ndarray, steps: np.ndarray) -> list[np.ndarray]:
    """The positions of equal (slot, step) pairs, in order of first appearance. Shapes (n,) each."""
    if len(slots) and (slots == slots[0]).all() and (steps == steps[0]).all():
        return [np.arange(len(slots))]                          # the common case: all in step
    _, first, inverse = np.unique(np.stack((slots, steps), axis=1), axis=0, return_index=True, return_inverse=True)
    order = np.argsort(first)
    return [np.flatnonzero(inverse.ravel() == g) for g in order]
