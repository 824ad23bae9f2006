"""The gym's environment step in one C call (planquad_gym_env_step, planquad/sim/native/loop.c)
against the same C computers stepped one Python call a physics step (PLANQUAD_STEP_LOOP=python),
bit for bit: observations, rewards, terminations, truncations and the batch's states over resets,
S = 1 and S = 37 split over threads, thrust and residual actions, tight abort bounds."""

import numpy as np
import pytest

import planquad.gym
from gym.test_native_fc import _random_scenario


def _envs(s, S, residual, monkeypatch, *, loop):
    if loop:
        monkeypatch.delenv("PLANQUAD_STEP_LOOP", raising=False)
    else:
        monkeypatch.setenv("PLANQUAD_STEP_LOOP", "python")
    env = planquad.gym.TrackVectorEnv(s, num_envs=S, residual=residual, nthread=2)
    native = env.core.native
    assert native is not None, env.core.not_native_because
    if loop:
        assert native.loop is not None, native.not_loop_because
        native.loop.set_threads(2, per_thread=1)
    else:
        assert native.loop is None and native.not_loop_because == "PLANQUAD_STEP_LOOP=python"
    return env


@pytest.mark.parametrize("seed", range(6))
def test_the_env_step_in_c_is_the_per_step_path_bit_for_bit(tmp_path, monkeypatch, seed):
    rng = np.random.default_rng(50 + seed)
    s, what = _random_scenario(rng, tmp_path)
    residual = bool(rng.random() < 0.6)
    S = 37 if seed % 2 else 1
    envs = [_envs(s, S, residual, monkeypatch, loop=loop) for loop in (True, False)]
    for env in envs:
        env.reset(seed=seed)
    scale = 0.5 if residual else 0.2
    ended = 0
    for step in range(int(rng.integers(30, 60))):
        actions = rng.uniform(-scale, scale, (S, 2))
        out = [env.step(actions)[:4] for env in envs]
        for name, a, b in zip(("obs", "reward", "terminated", "truncated"), out[0], out[1]):
            np.testing.assert_array_equal(np.asarray(a).view(np.uint8), np.asarray(b).view(np.uint8),
                                          err_msg=f"{name}: {what}, step {step}")
        ended += int(out[0][2].sum() + out[0][3].sum())
    a, b = (env.core.batch for env in envs)
    np.testing.assert_array_equal(a.state.view(np.int64), b.state.view(np.int64))
    np.testing.assert_array_equal(a.warning, b.warning)
    assert ended > 0, what          # episodes ended (their own ends or the abort bound) and were reset
