"""stable-baselines3's VecEnv over TrackVectorEnv (pip install 'planquad[rl]'; this module alone
imports stable_baselines3).

    venv = TrackVecEnv(planquad.gym.TrackVectorEnv(scenario, num_envs=16, residual=True))
    model = stable_baselines3.PPO("MlpPolicy", venv)

SB3's conventions: an env that ends is reset in the same step; its last observation is in
info["terminal_observation"] and info["TimeLimit.truncated"] says whether the duration ended it.
venv.seed(s) then venv.reset() reseeds the TrackVectorEnv with s (its one generator draws every
env's episodes, so the env index needs no seed of its own).
"""

from __future__ import annotations

import numpy as np
from stable_baselines3.common.vec_env import VecEnv


class TrackVecEnv(VecEnv):
    """`envs` (a planquad.gym.TrackVectorEnv) as an SB3 VecEnv."""

    def __init__(self, envs):
        self.envs = envs
        self.render_mode = None
        super().__init__(envs.num_envs, envs.single_observation_space, envs.single_action_space)
        self._actions: np.ndarray | None = None

    def reset(self) -> np.ndarray:
        seed = self._seeds[0]
        obs, _ = self.envs.reset(seed=seed)
        self._reset_seeds()
        self.reset_infos = [{} for _ in range(self.num_envs)]
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions, dtype=float).reshape(self.num_envs, 2)

    def step_wait(self):
        obs, reward, terminated, truncated = self.envs.advance(self._actions)
        done = terminated | truncated
        infos = [{} for _ in range(self.num_envs)]
        ended = np.flatnonzero(done)
        for i in ended:
            infos[i] = {"terminal_observation": obs[i].copy(), "TimeLimit.truncated": bool(truncated[i])}
        if ended.size:
            obs[ended] = self.envs.begin(ended)[ended]
        return obs, reward.astype(np.float32), done, infos

    def close(self) -> None:
        self.envs.close()

    def get_attr(self, attr_name, indices=None):
        if attr_name == "render_mode":
            return [None] * len(self._get_indices(indices))
        return [getattr(self.envs, attr_name)] * len(self._get_indices(indices))

    def set_attr(self, attr_name, value, indices=None) -> None:
        raise AttributeError(f"planquad.gym.sb3.TrackVecEnv: the {self.num_envs} envs share one TrackVectorEnv; "
                             f"set {attr_name!r} on it (venv.envs) instead")

    def env_method(self, method_name, *method_args, indices=None, **method_kwargs):
        raise AttributeError(f"planquad.gym.sb3.TrackVecEnv: call {method_name!r} on the TrackVectorEnv (venv.envs)")

    def env_is_wrapped(self, wrapper_class, indices=None):
        return [False] * len(self._get_indices(indices))

    def get_images(self):
        return [None] * self.num_envs
