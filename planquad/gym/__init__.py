"""Gymnasium environments over planquad's plant, scenarios and logs.

    import gymnasium, planquad.gym
    env = gymnasium.make("planquad/Track-v0", scenario="scenarios/case_b.yaml", residual=True)
    envs = planquad.gym.TrackVectorEnv("scenarios/case_b.yaml", num_envs=1000)

`TrackEnv`: one plant; `TrackVectorEnv`: S plants stepped together in a mujoco Batch
(Gymnasium's VectorEnv, autoreset on the next step). The spaces, the reward and the
episode's end are documented in planquad.gym.core and docs/gym.md.
"""

from __future__ import annotations

import pathlib

import gymnasium
import numpy as np
from gymnasium import spaces

from planquad.gym.core import BatchCore

OBSERVATION = spaces.Box(-np.inf, np.inf, (12,), np.float64)
ACTION = spaces.Box(-1.0, 1.0, (2,), np.float64)


def _scenario(scenario, trust_code: bool = False, trust=()):
    """The scenario (a Scenario, or a file read with this consent: docs/api.md, "Trust")."""
    from planquad.factories import Trust
    from planquad.scenario.loader import load_resolved

    if isinstance(scenario, (str, pathlib.Path)):
        scenario = load_resolved(scenario, trust=Trust.given(trust_code, trust))
    # The environment holds the command over each physics step, as the sampled engine does.
    return scenario.with_overrides({"controller.sampling": "step"})


def _core(scenario, num: int, residual: bool, nthread: int = 1) -> BatchCore:
    from planquad.experiments.assemble import law_for, plant_for

    law = law_for(scenario)
    if hasattr(law, "bind"):
        raise ValueError("planquad.gym: a scenario with a flight computer (rate, delay, sensors, estimator) "
                         "is not an environment yet; remove those fields")
    return BatchCore(scenario, [plant_for(scenario, law, artefacts=False) for _ in range(num)], law,
                     residual=residual, nthread=nthread)


class TrackEnv(gymnasium.Env):
    """Track the scenario's reference with one plant. residual: the action corrects planquad's own
    law (a zero action flies the paper's law exactly); else it is the rotor command itself.
    reset(seed=) reseeds every seeded disturbance of the scenario from the episode's generator."""

    metadata = {"render_modes": []}

    def __init__(self, scenario="scenarios/case_b.yaml", residual: bool = False, log_dir=None,
                 sample_plants: bool = False, *, trust_code: bool = False, trust=()):
        """log_dir: write every episode to log_dir/episode-NNNN.mcap (planquad.gym.episode_log).
        sample_plants: each reset(seed=) draws a new plant from the scenario's `sweep:` block.
        trust_code, trust: a scenario file naming modules, as planquad.load_scenario's."""
        self.base = _scenario(scenario, trust_code, trust)
        if sample_plants and self.base.sweep is None:
            raise ValueError("planquad.gym.TrackEnv: sample_plants needs a scenario with a `sweep:` block")
        self.sample_plants = sample_plants
        self.residual = residual
        self.log_dir = None if log_dir is None else pathlib.Path(log_dir)
        self.episodes, self.log = 0, None
        self.observation_space, self.action_space = OBSERVATION, ACTION
        self.core: BatchCore | None = None
        self.scenario = self.base
        self.steps: list = []

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        seeded = [i for i, d in enumerate(self.base.disturbances.items) if hasattr(d, "seed")]
        overrides = {}
        if seeded and seed is not None:
            draws = self.np_random.integers(0, 2**31, len(seeded))
            overrides = {f"disturbances[{i}].seed": int(v) for i, v in zip(seeded, draws)}
        if self.sample_plants:       # one draw of the sweep's distributions, from the episode's generator
            import dataclasses

            from planquad.experiments.sweep import sample_scenario

            spec = dataclasses.replace(self.base.sweep, samples=1, seed=int(self.np_random.integers(0, 2**62)))
            plant = sample_scenario(self.base, spec.fields, spec.draw()[0], self.episodes)
            self.scenario = plant.with_overrides(overrides) if overrides else plant
        elif overrides or self.core is None:
            self.scenario = self.base.with_overrides(overrides) if overrides else self.base
        self.core = _core(self.scenario, 1, self.residual)
        if self.log is not None:                 # the last episode did not end: cut short
            self.log.finish(None)
        self.log = None
        if self.log_dir is not None:
            from planquad.gym.episode_log import EpisodeLog

            self.log = EpisodeLog(self.log_dir / f"episode-{self.episodes:04d}.mcap", self.scenario,
                                  self.core.law, self.core)
        self.episodes += 1
        return self.core.observe()[0].copy(), {}

    def step(self, action):
        if self.core is None:
            raise RuntimeError("planquad.gym.TrackEnv: call reset() before step()")
        action = np.asarray(action, dtype=float)
        if action.shape != (2,):
            raise ValueError(f"planquad.gym.TrackEnv: expected an action of shape (2,), got {action.shape}")
        if not np.isfinite(action).all():
            raise ValueError(f"planquad.gym.TrackEnv: the action must be finite, got {action.tolist()}")
        k = int(self.core.k[0])
        obs, reward, terminated, truncated, info = self.core.step(action[None])
        if self.log is not None:
            self._log_step(k, info, bool(terminated[0]), bool(truncated[0]))
        return obs[0].copy(), float(reward[0]), bool(terminated[0]), bool(truncated[0]), \
            {"rotor_command": info["cmd"][0], "state": info["x"][0]}

    def _log_step(self, k: int, info: dict, terminated: bool, truncated: bool) -> None:
        self.log.record(k, info)
        if truncated:
            self.log.finish("completed")
            self.log = None
        elif terminated:       # the engine's wording of why, at the state it stopped at
            from planquad.sim.verdict import reason

            table, j = self.core._row(k + 1)
            warned = bool(self.core.batch.warning[0, :, 0].any())
            warning = f"MuJoCo warning in the step before t = {table.t[j]:.4f} s" if warned else None
            self.log.finish("diverged", reason(info["x_next"][0], table.x_ref[j], table.t[j],
                                               self.scenario.abort_position_error, warning=warning))
            self.log = None

    def close(self):
        if self.log is not None:
            self.log.finish(None)
            self.log = None
        super().close()


class TrackVectorEnv(gymnasium.vector.VectorEnv):
    """num_envs plants of one scenario stepped together in a mujoco Batch; each episode resets on
    the step after it ends (Gymnasium's next-step autoreset: that step's action is ignored and
    it returns the first observation with reward 0)."""

    metadata = {"autoreset_mode": gymnasium.vector.AutoresetMode.NEXT_STEP}

    def __init__(self, scenario="scenarios/case_b.yaml", num_envs: int = 1000, residual: bool = False,
                 nthread: int = 2, *, trust_code: bool = False, trust=()):
        self.scenario = _scenario(scenario, trust_code, trust)
        self.num_envs, self.residual = int(num_envs), residual
        self.single_observation_space, self.single_action_space = OBSERVATION, ACTION
        self.observation_space = gymnasium.vector.utils.batch_space(OBSERVATION, self.num_envs)
        self.action_space = gymnasium.vector.utils.batch_space(ACTION, self.num_envs)
        self.core = _core(self.scenario, self.num_envs, residual, nthread)
        self._ended = np.zeros(self.num_envs, dtype=bool)

    def reset(self, *, seed=None, options=None):
        if seed is not None:
            self._np_random, _ = gymnasium.utils.seeding.np_random(seed)
        self.core.reset(np.arange(self.num_envs))
        self._ended[:] = False
        return self.core.observe(), {}

    def step(self, actions):
        actions = np.asarray(actions, dtype=float)
        if actions.shape != (self.num_envs, 2):
            raise ValueError(f"planquad.gym.TrackVectorEnv: expected actions of shape ({self.num_envs}, 2), "
                             f"got {actions.shape}")
        bad = ~np.isfinite(actions)
        if bad.any():     # nothing reaches MuJoCo unchecked (docs/gym.md), an ended env's action too
            env, k = np.argwhere(bad)[0]
            raise ValueError(f"planquad.gym.TrackVectorEnv: the actions must be finite, got "
                             f"{actions[env, k]} for env {env} (component {k})")
        obs, reward, terminated, truncated, _ = self.core.step(actions)
        restart = np.flatnonzero(self._ended)
        if restart.size:         # ended last step: this step's result is discarded, the episode begins
            self.core.reset(restart)
            obs[restart] = self.core.observe()[restart]
            reward[restart], terminated[restart], truncated[restart] = 0.0, False, False
        self._ended = terminated | truncated
        return obs, reward, terminated, truncated, {}


gymnasium.register(id="planquad/Track-v0", entry_point="planquad.gym:TrackEnv",
                   max_episode_steps=None, disable_env_checker=False)
