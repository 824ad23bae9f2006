"""Gymnasium environments over planquad's plant, scenarios and logs.

    import gymnasium, planquad.gym
    env = gymnasium.make("planquad/Track-v0", residual=True, control_rate=50)    # Case B, packaged
    envs = planquad.gym.TrackVectorEnv("scenarios/case_b_monte_carlo.yaml", num_envs=16, sample_plants=True)
    venv = planquad.gym.sb3.TrackVecEnv(envs)       # stable-baselines3's VecEnv (pip install planquad[rl])

`TrackEnv`: one plant; `TrackVectorEnv`: S plants stepped together in a mujoco Batch
(Gymnasium's VectorEnv, autoreset on the next step). The spaces and the reward:
planquad.gym.shaping; the stepping and the control rate: planquad.gym.core; docs/gym.md.
"""

from __future__ import annotations

import gymnasium

from planquad.gym.core import RESIDUAL
from planquad.gym.shaping import ACTION, OBSERVATION, Reward
from planquad.gym.single import TrackEnv
from planquad.gym.vector import TrackVectorEnv

__all__ = ["ACTION", "OBSERVATION", "RESIDUAL", "Reward", "TrackEnv", "TrackVectorEnv"]

gymnasium.register(id="planquad/Track-v0", entry_point="planquad.gym:TrackEnv",
                   max_episode_steps=None, disable_env_checker=False)
