"""TrackVectorEnv: S plants of one scenario stepped together in a mujoco Batch, as Gymnasium's
VectorEnv (next-step autoreset), with plant sampling and episode logs per env."""

from __future__ import annotations

import gymnasium
import numpy as np

from planquad.gym.core import RESIDUAL, BatchCore, repeat_for
from planquad.gym.plants import Episodes
from planquad.gym.shaping import ACTION, OBSERVATION, Reward
from planquad.gym.single import check_action, check_seed, load

MAX_ENVS = 16_384        # envs of one TrackVectorEnv (PLANQUAD_MAX_ENVS raises it): see ENV_COST
ENV_COST = "2 kB of memory and 9 ms of set-up (building and first reset; measured on 2 busy cores)"


def max_envs() -> int:
    """MAX_ENVS, or PLANQUAD_MAX_ENVS where the user set a whole number (they pay its cost)."""
    import os

    given = os.environ.get("PLANQUAD_MAX_ENVS", "")
    return int(given) if given.isdigit() and int(given) >= 1 else MAX_ENVS


class TrackVectorEnv(gymnasium.vector.VectorEnv):
    """num_envs plants of one scenario stepped together in a mujoco Batch; each episode resets on
    the step after it ends (Gymnasium's next-step autoreset: that step's action is ignored and
    it returns the first observation with reward 0). Every episode draws its disturbance seeds
    (once the env was seeded) and, with sample_plants, its plant from the env's generator, in
    env order: reset(seed=) fixes them all."""

    metadata = {"autoreset_mode": gymnasium.vector.AutoresetMode.NEXT_STEP}

    def __init__(self, scenario=None, num_envs: int = 1000, residual: bool = False, nthread: int = 2, *,
                 sample_plants: bool = False, log_dir=None, control_rate: float | None = None,
                 action_repeat: int | None = None, reward: Reward = Reward(), residual_scale: float = RESIDUAL,
                 trust_code: bool = False, trust=(), native: bool | None = None):
        """The arguments as TrackEnv's; nthread: the Batch's threads."""
        from planquad.gym.episode_log import log_folder

        if not (isinstance(num_envs, (int, np.integer)) and 1 <= num_envs <= max_envs()):
            raise ValueError(f"planquad.gym.TrackVectorEnv: num_envs must be a whole number from 1 to {max_envs()} "
                             f"(each env costs about {ENV_COST}; PLANQUAD_MAX_ENVS raises the limit), got {num_envs!r}")
        self.scenario = load(scenario, trust_code, trust)
        self.draws = Episodes(self.scenario, sample_plants=sample_plants)
        self.num_envs, self.residual, self.sample_plants = int(num_envs), residual, sample_plants
        first = self.draws.first
        self.repeat = repeat_for(self.scenario, first.law, control_rate=control_rate, action_repeat=action_repeat)
        self.single_observation_space, self.single_action_space = OBSERVATION, ACTION
        self.observation_space = gymnasium.vector.utils.batch_space(OBSERVATION, self.num_envs)
        self.action_space = gymnasium.vector.utils.batch_space(ACTION, self.num_envs)
        self.core = BatchCore([first.scenario] * self.num_envs, [first.plant] * self.num_envs,
                              [first.law] * self.num_envs, residual=residual, repeat=self.repeat, reward=reward,
                              residual_scale=residual_scale, nthread=nthread, native=native)
        self.log_dir, self.next_log = log_folder(log_dir) if log_dir is not None else (None, 0)
        self.logs: list = [None] * self.num_envs
        self.episodes, self._seeded = 0, False
        self._np_random = np.random.default_rng()
        self._ended = np.zeros(self.num_envs, dtype=bool)

    def reset(self, *, seed=None, options=None):
        seed = check_seed(seed, "TrackVectorEnv")
        if seed is not None:
            self._np_random, _ = gymnasium.utils.seeding.np_random(seed)
            self._seeded = True
        self.begin(np.arange(self.num_envs))
        self._ended[:] = False
        return self.core.observe(), {}

    def begin(self, rows) -> np.ndarray:
        """Start a new episode in envs `rows` (each drawn in turn); returns every env's observation (S, 16)."""
        changed = False
        for i in np.atleast_1d(rows).astype(int):
            episode = self.draws.draw(self.np_random, reseed=self._seeded or self.sample_plants, index=self.episodes)
            changed |= episode.plant is not self.core.plants[i]
            self.core.place(i, episode.scenario, episode.plant, episode.law, set_models=False)
            if self.logs[i] is not None:              # cut short
                self.logs[i].finish(None)
                self.logs[i] = None
            if self.log_dir is not None:
                from planquad.gym.episode_log import EpisodeLog, episode_path

                self.logs[i] = EpisodeLog(episode_path(self.log_dir, self.next_log), episode.scenario, episode.law,
                                          self.core, row=i)
                self.next_log += 1
            self.episodes += 1
        if changed:
            self.core.batch.set_models([p.model for p in self.core.plants])
        return self.core.observe()

    def advance(self, actions, rows=None):
        """One step of envs `rows` (None: all), no autoreset. Returns (obs, reward, terminated,
        truncated) of every env (S, ...); envs not stepped hold zeros."""
        actions = check_action(actions, (self.num_envs, 2), "TrackVectorEnv")
        on_step = self._log_step if self.log_dir is not None else None
        obs, reward, terminated, truncated, _ = self.core.step(actions, rows, on_physics_step=on_step)
        return obs, reward, terminated, truncated

    def _log_step(self, ids, info) -> None:
        for i in ids:
            if self.logs[i] is not None and self.logs[i].record(int(self.core.k[i]) - 1, info):
                self.logs[i] = None

    def step(self, actions):
        actions = check_action(actions, (self.num_envs, 2), "TrackVectorEnv")
        restart = np.flatnonzero(self._ended)
        going = np.flatnonzero(~self._ended)
        obs, reward, terminated, truncated = self.advance(actions, going)
        if restart.size:         # ended last step: this step's action is ignored, the episode begins
            obs[restart] = self.begin(restart)[restart]
        self._ended = terminated | truncated
        return obs, reward, terminated, truncated, {}

    def close(self, **kwargs):
        for i, log in enumerate(self.logs):
            if log is not None:
                log.finish(None)
                self.logs[i] = None
        super().close(**kwargs)
