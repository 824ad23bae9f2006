"""TrackEnv: one plant of a scenario as a Gymnasium environment (planquad.gym.core's stepping)."""

from __future__ import annotations

import gymnasium
import numpy as np

from planquad.gym.core import RESIDUAL, BatchCore, repeat_for
from planquad.gym.plants import Episodes
from planquad.gym.shaping import ACTION, OBSERVATION, Reward


def load(scenario, trust_code: bool = False, trust=()):
    """The scenario (a Scenario, a file read with this consent: docs/api.md, "Trust"; None: the
    packaged Case B), the law held over each physics step as `controller.sampling: step`."""
    import pathlib

    from planquad.factories import Trust
    from planquad.scenario.loader import load_resolved

    if scenario is None:
        scenario = pathlib.Path(__file__).parent / "scenarios" / "case_b.yaml"
    if isinstance(scenario, (str, pathlib.Path)):
        scenario = load_resolved(scenario, trust=Trust.given(trust_code, trust))
    from planquad.scenario.model import Scenario

    if not isinstance(scenario, Scenario):     # a dict, say: "'dict' object has no attribute 'with_overrides'"
        raise TypeError(f"planquad.gym: scenario must be a Scenario (planquad.load_scenario, parse_scenario), a "
                        f"scenario file's path or None (Case B), got a {type(scenario).__name__}")
    return scenario.with_overrides({"controller.sampling": "step"})


def check_seed(seed, who: str):
    """A reset's seed: None or a whole number >= 0 (what numpy's SeedSequence takes); ValueError
    naming it otherwise (Gymnasium's own error said nothing of planquad's envs)."""
    if seed is None or (isinstance(seed, (int, np.integer)) and not isinstance(seed, bool) and seed >= 0):
        return None if seed is None else int(seed)
    raise ValueError(f"planquad.gym.{who}: reset(seed=) takes None (a fresh generator) or a whole number >= 0, "
                     f"got {seed!r}")


def check_action(action, shape: tuple, who: str) -> np.ndarray:
    """The action as float64 of `shape`; ValueError naming what is wrong (nothing reaches MuJoCo unchecked):
    real numbers only (a complex action was silently cast to its real part)."""
    given = np.asarray(action)
    if given.dtype.kind not in "biuf":
        raise ValueError(f"planquad.gym.{who}: expected real-valued actions, got an array of {given.dtype}")
    action = given.astype(float, copy=False)
    if action.shape != shape:
        raise ValueError(f"planquad.gym.{who}: expected actions of shape {shape}, got {action.shape}")
    bad = ~np.isfinite(action)
    if bad.any():
        where = np.argwhere(bad)[0]
        place = f" for env {where[0]} (component {where[1]})" if action.ndim == 2 else ""
        raise ValueError(f"planquad.gym.{who}: the actions must be finite, got {action[tuple(where)]}{place}")
    return action


class TrackEnv(gymnasium.Env):
    """Track the scenario's reference with one plant. residual: the action corrects planquad's own
    law (a zero action flies the paper's law exactly); else it is the rotor command itself.
    reset(seed=) reseeds every seeded disturbance of the scenario from the episode's generator."""

    metadata = {"render_modes": []}

    def __init__(self, scenario=None, residual: bool = False, log_dir=None, sample_plants: bool = False, *,
                 control_rate: float | None = None, action_repeat: int | None = None, reward: Reward = Reward(),
                 residual_scale: float = RESIDUAL, trust_code: bool = False, trust=(), native: bool | None = None):
        """scenario: a Scenario or a file (None: Case B, shipped with planquad). log_dir: write every
        episode to log_dir/episode-NNNN.mcap, numbered on from what is there. sample_plants: each
        reset draws a plant from the scenario's `sweep:` block. control_rate (Hz) or action_repeat
        (physics steps): how long an action is held (planquad.gym.core). reward: its weights.
        residual_scale: the residual's full scale, a fraction of the hover thrust per rotor.
        trust_code, trust: a scenario file naming modules, as planquad.load_scenario's. native: a
        flight computer's loop in C (planquad.gym.core.BatchCore; None: where it can be)."""
        from planquad.gym.episode_log import log_folder

        self.base = load(scenario, trust_code, trust)
        self.draws = Episodes(self.base, sample_plants=sample_plants)
        self.sample_plants, self.residual = sample_plants, residual
        first = self.draws.first
        self.repeat = repeat_for(self.base, first.law, control_rate=control_rate, action_repeat=action_repeat)
        self.log_dir, self.next_log = log_folder(log_dir) if log_dir is not None else (None, 0)
        self.episodes, self.log = 0, None
        self.observation_space, self.action_space = OBSERVATION, ACTION
        self.core = BatchCore([first.scenario], [first.plant], [first.law], residual=residual, repeat=self.repeat,
                              reward=reward, residual_scale=residual_scale, native=native)
        self.scenario, self.started = self.base, False

    def reset(self, *, seed=None, options=None):
        super().reset(seed=check_seed(seed, "TrackEnv"))
        episode = self.draws.draw(self.np_random, reseed=seed is not None or self.sample_plants, index=self.episodes)
        self.scenario = episode.scenario
        self.core.place(0, episode.scenario, episode.plant, episode.law)
        if self.log is not None:                 # the last episode did not end: cut short
            self.log.finish(None)
        self.log = None
        if self.log_dir is not None:
            from planquad.gym.episode_log import EpisodeLog, episode_path

            self.log = EpisodeLog(episode_path(self.log_dir, self.next_log), self.scenario, episode.law, self.core)
            self.next_log += 1
        self.episodes += 1
        self.started = True
        return self.core.observe()[0], {}

    def step(self, action):
        if not self.started:
            raise RuntimeError("planquad.gym.TrackEnv: call reset() before step()")
        action = check_action(action, (2,), "TrackEnv")
        last = {}

        def physics_step(ids, info):
            last.update(info)
            if self.log is not None and self.log.record(int(self.core.k[0]) - 1, info):
                self.log = None

        obs, reward, terminated, truncated, steps = self.core.step(action[None], on_physics_step=physics_step)
        x = self.core.state()[0]
        info = {"rotor_command": last["cmd"][0], "state": x, "error": x - self.core.x_ref()[0],
                "physics_steps": int(steps[0])}
        return obs[0], float(reward[0]), bool(terminated[0]), bool(truncated[0]), info

    def close(self):
        if self.log is not None:
            self.log.finish(None)
            self.log = None
        super().close()
