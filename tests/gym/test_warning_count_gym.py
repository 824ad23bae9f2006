"""The gym ends an episode on a MuJoCo warning by its count, not its lastinfo (as the sampled
engine: tests/sim/test_warning_count.py), in Python, with its flight computers in C, and in the
environment step in one C call; and an episode that a warning ended verifies as a run's log."""

import mujoco
import numpy as np
import pytest
from sim.test_warning_count import GUSTED

import planquad.gym
from planquad.logs.reader import read_log
from planquad.scenario.loader import parse_scenario
from planquad.sim.plant import default_vehicle

BADQACC, BADCTRL = (int(getattr(mujoco.mjtWarning, name)) for name in ("mjWARN_BADQACC", "mjWARN_BADCTRL"))
FLIGHT = "duration: 0.3\ntrajectory: {type: hover}\ncontroller: {rate: 1000}\n"
PATHS = {"python": (False, None), "computers in C": (None, "python"), "env step in C": (None, None)}


@pytest.mark.parametrize("path", PATHS)
def test_a_warning_counted_ends_the_episode_and_a_cleared_count_does_not(monkeypatch, path):
    """Env 0 a BADCTRL on actuator 0 (lastinfo 0, number 1), env 1 a BADQACC with lastinfo 4 and
    a cleared count, env 2 none: only env 0 terminates, at its first physics step."""
    native, loop = PATHS[path]
    if loop is None:
        monkeypatch.delenv("PLANQUAD_STEP_LOOP", raising=False)
    else:
        monkeypatch.setenv("PLANQUAD_STEP_LOOP", loop)
    s = parse_scenario(FLIGHT, source="hover.yaml", defaults=default_vehicle())
    env = planquad.gym.TrackVectorEnv(s, num_envs=3, residual=True, native=native, nthread=1)
    core = env.core
    assert (core.native is None) == (native is False), core.not_native_because
    if path == "env step in C":
        assert core.native.loop is not None, core.native.not_loop_because
    elif core.native is not None:
        assert core.native.loop is None
    env.reset(seed=0)
    env.step(np.zeros((3, 2)))
    core.batch.warning[0, BADCTRL] = (0, 1)
    core.batch.warning[1, BADQACC] = (4, 0)
    _, reward, terminated, truncated, _ = env.step(np.zeros((3, 2)))
    assert terminated.tolist() == [True, False, False] and not truncated.any(), path
    assert reward[0] == core.reward.diverged


@pytest.mark.parametrize("native", [None, False])
def test_an_episode_a_warning_ended_is_a_log_that_verifies(tmp_path, native):
    """The gust's BADQACC at DOF 0 ends the zero residual's episode at the step after it, its
    summary's reason naming the warning as the sampled engine words it: replay --verify
    re-simulates it with the sampled engine and certifies every record."""
    from conftest import planquad as command

    s = parse_scenario(GUSTED, source="gusted.yaml", defaults=default_vehicle())
    env = planquad.gym.TrackEnv(s, residual=True, log_dir=tmp_path, native=native)
    env.reset()
    for _ in range(s.n_steps):
        *_, terminated, truncated, _ = env.step(np.zeros(2))
        if terminated or truncated:
            break
    env.close()
    assert terminated
    log = read_log(tmp_path / "episode-0000.mcap")
    assert log.summary["outcome"] == "diverged" and len(log.steps) == 21
    assert log.summary["reason"].startswith("MuJoCo warning: mjWARN_BADQACC in the step before t = 0.0210 s")
    verified = command("replay", tmp_path / "episode-0000.mcap", "--verify")
    assert verified.returncode == 0 and "all 21 logged steps reproduced bit for bit" in verified.stdout, \
        verified.stderr


def test_the_reward_of_a_diverged_state_warns_nothing():
    """A state of 1e294 m squared overflowed with numpy's 'overflow encountered in square' on stderr."""
    import warnings

    import numpy as np

    from planquad.gym.shaping import Reward

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        r = Reward().per_step(np.array([1e294, 0.1]), np.zeros((2, 2)))
    assert r[0] == -np.inf and np.isfinite(r[1])
