"""The gym environments with the MPC as the base law (controller.feedback: mpc): the residual
joins the MPC's command on the flight computer, and with a zero residual an episode is
`planquad run` of the scenario: states, observations and rewards, bit for bit."""

import numpy as np
import pytest

import planquad.gym
from conftest import REPO
from planquad.experiments.run import run_loaded
from planquad.gym.shaping import Reward, observe
from planquad.logs.reader import read_log
from planquad.scenario.loader import load_resolved


def _short(tmp_path, duration=0.3, **overrides):
    s = load_resolved(REPO / "scenarios" / "case_b_mpc.yaml").replace(duration=duration)
    return s.with_overrides({"log": str(tmp_path / "run.mcap"), "controller.sampling": "step", **overrides})


def _from_log(steps, n: int, h: float):
    """What the env must give after each of its steps of n physics steps, from a run's log: the
    observation (zero residual: no previous action) and the reward (the sum over its physics
    steps of Reward.per_step at each step's end), in the env's order of operations."""
    e = steps.x - steps.x_ref                        # (n_steps, 6): at each physics step's start
    reward, integral = Reward(), np.zeros((1, 2))
    observations, rewards = [], []
    for j in range(len(e) // n - 1):
        total = 0.0
        for k in range(j * n + 1, (j + 1) * n + 1):      # the state after physics step k − 1
            integral = integral + h * e[k][None, [0, 2]]
            total += reward.per_step(np.hypot(e[k, 0], e[k, 2])[None], np.zeros((1, 2)))[0]
        observations.append(observe(e[k][None], steps.x_ref[k][None], integral, np.zeros((1, 2)))[0])
        rewards.append(total)
    return np.array(observations), np.array(rewards)


def test_a_zero_residual_episode_is_planquad_run_of_the_mpc_scenario(tmp_path):
    s = _short(tmp_path)
    run_loaded(s, fly_unflyable=True)
    log = read_log(s.log)
    assert log.summary["mpc"]["solves"] == 30 and log.summary["mpc"]["fallbacks"] == 0
    env = planquad.gym.TrackEnv(s, residual=True)
    n = round(1 / (s.controller.rate * s.timestep))
    assert env.repeat == n == 10
    env.reset()
    states, observations, rewards, done = [], [], [], False
    while not done:
        obs, reward, terminated, truncated, info = env.step(np.zeros(2))
        states.append(info["state"]), observations.append(obs), rewards.append(reward)
        done = terminated or truncated
    assert truncated and len(states) == s.n_steps // n
    logged = log.steps.x
    np.testing.assert_array_equal(np.array(states[:-1]).view(np.int64), logged[n::n].view(np.int64))
    expected_obs, expected_rewards = _from_log(log.steps, n, s.timestep)
    np.testing.assert_array_equal(np.array(observations[:-1]).view(np.int32), expected_obs.view(np.int32))
    np.testing.assert_array_equal(np.array(rewards[:-1]).view(np.int64), expected_rewards.view(np.int64))


def test_a_residual_moves_the_mpc_s_command_and_the_rotors_stay_in_range(tmp_path):
    """The residual is added to the MPC's (in-range) command; MuJoCo clamps the sum to the rotors'."""
    s = _short(tmp_path, duration=0.1)
    env, law = planquad.gym.TrackEnv(s, residual=True), planquad.gym.TrackEnv(s, residual=True)
    env.reset(), law.reset()
    commands, law_commands = [], []
    for k in range(3):
        env.core.step(np.array([[-0.5, 0.0]]), on_physics_step=lambda ids, info: commands.append(info["cmd"][0].copy()))
        law.core.step(np.zeros((1, 2)), on_physics_step=lambda ids, info: law_commands.append(info["cmd"][0].copy()))
    commands, law_commands = np.array(commands), np.array(law_commands)
    assert (law_commands >= 0).all() and (law_commands <= 0.3 + 1e-12).all()
    hover = s.model.mass * s.model.gravity / 2
    np.testing.assert_allclose(commands[:10, 0] - law_commands[:10, 0], -0.5 * planquad.gym.RESIDUAL * hover,
                               rtol=1e-12)


@pytest.mark.parametrize("num_envs", [3])
def test_the_vector_env_flies_the_mpc_on_each_plant(tmp_path, num_envs):
    """Each plant its own running MPC (solver, warm start, commands in flight): env i of the vector
    env equals TrackEnv on its scenario, and with zero residuals plant 0 is the single env."""
    s = _short(tmp_path, duration=0.2)
    s = s.with_overrides({"sweep": {"samples": 4, "vary": {"plant.mass": {"uniform": [0.4, 0.6]}}}})
    envs = planquad.gym.TrackVectorEnv(s, num_envs=num_envs, residual=True, sample_plants=True)
    envs.reset(seed=2)
    assert len({sc.plant.mass for sc in envs.core.scenarios}) == num_envs
    singles = [planquad.gym.TrackEnv(envs.core.scenarios[i], residual=True) for i in range(num_envs)]
    for env in singles:
        env.reset()
    rng = np.random.default_rng(0)
    for _ in range(15):
        actions = rng.uniform(-0.3, 0.3, (num_envs, 2))
        obs, reward, *_ = envs.step(actions)
        for i, env in enumerate(singles):
            one = env.step(actions[i])
            np.testing.assert_array_equal(obs[i], one[0])
            assert reward[i] == one[1]
