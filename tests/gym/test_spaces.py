"""The spaces are float32, the observation's bounds and layout are what planquad.gym.shaping and
docs/gym.md say, and the reward's weights are parameters that change what is paid."""

import numpy as np
import pytest

import planquad.gym
from conftest import REPO
from planquad.gym import shaping
from planquad.scenario.loader import parse_scenario
from planquad.sim.plant import default_vehicle

SHORT = (REPO / "scenarios" / "case_b.yaml").read_text().replace("duration: 20.0", "duration: 0.5")


def _scenario(extra=""):
    return parse_scenario(SHORT + extra, source="case_b.yaml", defaults=default_vehicle())


def test_the_spaces_are_float32_and_bounded():
    env = planquad.gym.TrackEnv(_scenario(), residual=True)
    for space in (env.observation_space, env.action_space):
        assert space.dtype == np.float32 and np.isfinite(space.low).all() and np.isfinite(space.high).all()
    assert env.observation_space.shape == (16,) and (env.observation_space.high == shaping.OBS_BOUND).all()
    obs, _ = env.reset(seed=0)
    assert obs.dtype == np.float32 and env.observation_space.contains(obs)


def test_the_observation_is_the_scaled_error_reference_integral_and_last_action():
    """Each block of the observation against its definition, from the raw error in info; and
    the bounds hold with a flight that leaves them (full thrust, spinning)."""
    env = planquad.gym.TrackEnv(_scenario("abort: {position_error: 50.0}\n"), residual=False, action_repeat=10)
    env.reset(seed=0)
    integral = np.zeros(2)
    action = np.array([0.3, -0.2], dtype=np.float32)
    for _ in range(3):
        obs, _, _, _, info = env.step(action)
        ref = info["state"] - info["error"]
        expected_error = np.clip(info["error"] / shaping.ERROR_SCALES, -10, 10).astype(np.float32)
        np.testing.assert_array_equal(obs[0:6], expected_error)
        np.testing.assert_allclose(obs[6:12], ref / shaping.REFERENCE_SCALES, rtol=1e-6, atol=1e-7)
        np.testing.assert_array_equal(obs[14:16], action)
    # the integral: ∫ e_p dt by rectangles over each physics step, from a fresh episode
    one = planquad.gym.TrackEnv(_scenario(), residual=False)
    one.reset(seed=0)
    core = one.core
    for _ in range(20):
        core.step(np.zeros((1, 2)))
        integral += core.h * (core.state()[0] - core.x_ref()[0])[[0, 2]]
    np.testing.assert_allclose(core.integral[0], integral, rtol=1e-12)
    far = shaping.observe(np.full((1, 6), 50.0), np.full((1, 6), -50.0), np.full((1, 2), np.nan), np.ones((1, 2)))
    assert far.dtype == np.float32 and env.observation_space.contains(far[0])
    np.testing.assert_array_equal(far[0], [10] * 6 + [-10] * 6 + [0, 0, 1, 1])     # clipped; NaN reads 0


def test_the_reward_weights_are_parameters():
    weights = planquad.gym.Reward(position_scale=0.2, action_weight=0.5, diverged=-7.0)
    plain = planquad.gym.TrackEnv(_scenario(), residual=True, action_repeat=4)
    weighted = planquad.gym.TrackEnv(_scenario(), residual=True, action_repeat=4, reward=weights)
    plain.reset(seed=0)
    weighted.reset(seed=0)
    a = np.array([0.1, 0.2])
    _, r_plain, *_, info = plain.step(a)
    _, r_weighted, *_ = weighted.step(a)
    # four physics steps summed; the position part scales by (0.1/0.2)², the action's by 0.5/0.01
    position = r_plain + 4 * 0.01 * np.sum(a**2)
    assert r_weighted == pytest.approx(position * 0.25 - 4 * 0.5 * np.sum(a**2), rel=1e-9)
    with pytest.raises(ValueError, match="position_scale"):
        planquad.gym.Reward(position_scale=0.0)


def test_the_documented_spaces_are_the_code_s():
    page = (REPO / "docs" / "gym.md").read_text()
    for fact in ("(16,) float32", f"±{shaping.OBS_BOUND:g}", "(2,) float32"):
        assert fact in page, fact
    for scale in shaping.ERROR_SCALES:
        assert f"{scale:g}" in page
