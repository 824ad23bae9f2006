"""The control rate: an action held N physics steps; with a flight computer, the computer's own
rate, zero-order hold and delay, so that the zero residual is `planquad run` of the scenario."""

import numpy as np
import pytest

import planquad.gym
from conftest import REPO
from planquad.experiments.run import run_loaded
from planquad.logs.reader import read_log
from planquad.scenario.loader import load_resolved


def _short(name, tmp_path, **overrides):
    s = load_resolved(REPO / "scenarios" / f"{name}.yaml").replace(duration=0.3)
    return s.with_overrides({"log": str(tmp_path / "run.mcap"), "controller.sampling": "step", **overrides})


@pytest.mark.parametrize("native", [None, False])              # the computer's loop in C, in Python
@pytest.mark.parametrize("name, overrides", [
    ("flight_computer", {}),                                   # 100 Hz, 10 ms late, sensors, EKF, Dryden
    ("case_b_rates", {"controller.rate": 200, "controller.delay": 0.012}),
])
def test_a_flight_computer_scenario_is_an_env_its_zero_residual_planquad_run(tmp_path, name, overrides, native):
    """Action repeat = physics rate / controller.rate; every state after an environment step is
    the log's at that physics step, bit for bit, with the computer's loop in C or in Python."""
    s = _short(name, tmp_path, **overrides)
    run_loaded(s)
    logged = read_log(s.log).steps.x
    env = planquad.gym.TrackEnv(s, residual=True, native=native)
    assert (env.core.native is not None) == (native is None), env.core.not_native_because
    n = round(1 / (s.controller.rate * s.timestep))
    assert env.repeat == n
    env.reset()
    states, done = [], False
    while not done:
        *_, terminated, truncated, info = env.step(np.zeros(2))
        states.append(info["state"])
        done = terminated or truncated
    assert len(states) == s.n_steps // n and truncated
    np.testing.assert_array_equal(np.array(states[:-1]).view(np.int64), logged[n::n].view(np.int64))


def test_a_residual_is_held_and_delayed_with_the_computer_s_command(tmp_path):
    """With a 12 ms delay at 200 Hz, a residual given at step 0 reaches the rotors 12 physics
    steps later, for one control period (5 steps), by residual_scale·(m g/2)·a."""
    s = _short("case_b_rates", tmp_path, **{"controller.rate": 200, "controller.delay": 0.012})
    env = planquad.gym.TrackEnv(s, residual=True)
    law = planquad.gym.TrackEnv(s, residual=True)
    commands, law_commands = [], []
    env.reset()
    law.reset()
    for k in range(6):
        def grab(into, e):
            return lambda ids, info: into.append(info["cmd"][0].copy())
        env.core.step(np.array([[0.5 if k == 0 else 0.0, 0.0]]), on_physics_step=grab(commands, env))
        law.core.step(np.zeros((1, 2)), on_physics_step=grab(law_commands, law))
    differs = np.flatnonzero(np.any(np.array(commands) != np.array(law_commands), axis=1))
    hover = s.model.mass * s.model.gravity / 2
    extra = np.array(commands)[12:17, 0] - np.array(law_commands)[12:17, 0]
    assert differs[0] == 12 and np.allclose(extra, 0.5 * planquad.gym.RESIDUAL * hover, rtol=1e-12)


def test_control_rate_is_checked_never_rounded(tmp_path):
    s = _short("case_b", tmp_path)
    assert planquad.gym.TrackEnv(s, control_rate=50).repeat == 20
    assert planquad.gym.TrackEnv(s, action_repeat=4).repeat == 4
    with pytest.raises(ValueError, match="not the physics rate .* divided by a whole number"):
        planquad.gym.TrackEnv(s, control_rate=300)
    with pytest.raises(ValueError, match="not both"):
        planquad.gym.TrackEnv(s, control_rate=50, action_repeat=20)
    with pytest.raises(ValueError, match="action_repeat"):
        planquad.gym.TrackEnv(s, action_repeat=0)
    fc = _short("flight_computer", tmp_path)
    with pytest.raises(ValueError, match="acts every 10 physics steps"):
        planquad.gym.TrackEnv(fc, action_repeat=5)
    # A control_rate is named as given (the line said "action_repeat = 20", which the caller never gave).
    with pytest.raises(ValueError, match=r"\(controller.rate\); control_rate = 50 Hz \(20 physics steps\) must equal it"):
        planquad.gym.TrackEnv(fc, control_rate=50)


def test_an_episode_that_ends_mid_repeat_stops_there(tmp_path):
    s = _short("case_b", tmp_path, **{"abort.position_error": 0.01})
    env = planquad.gym.TrackEnv(s, residual=False, action_repeat=50)
    env.reset()
    for _ in range(6):
        *_, terminated, truncated, info = env.step(np.array([-1.0, -1.0]))     # no thrust: it falls
        if terminated:
            break
    assert terminated and 0 < info["physics_steps"] <= 50
    assert np.hypot(*info["error"][[0, 2]]) > 0.01


def test_flight_computer_episodes_are_logs_that_verify(tmp_path):
    """The computer's signals (command time, measurements, the estimate, NEES) go in the log, so
    replay --verify re-flies a zero-residual episode of the vector env bit for bit."""
    from conftest import planquad as command

    s = _short("flight_computer", tmp_path).replace(duration=0.1)
    envs = planquad.gym.TrackVectorEnv(s, num_envs=2, residual=True, log_dir=tmp_path)
    envs.reset(seed=None)
    for _ in range(10):
        envs.step(np.zeros((2, 2)))
    envs.close()
    verified = command("replay", tmp_path / "episode-0001.mcap", "--verify")
    assert verified.returncode == 0, verified.stderr
    assert "all 100 logged steps reproduced bit for bit" in verified.stdout
    from planquad.logs.reader import read_log
    log = read_log(tmp_path / "episode-0000.mcap")
    assert "nees" in log.signal_names and np.isfinite(log.signal("nees")).all()


def test_the_vector_env_flies_each_plant_s_own_flight_computer(tmp_path):
    """Sampled plants, each with its running computer (sensors, EKF, commands in flight): env i
    of the vector env equals TrackEnv on its scenario, step for step, under random residuals."""
    s = _short("flight_computer", tmp_path).replace(duration=0.2)
    s = s.with_overrides({"sweep": {"samples": 4, "vary": {"plant.mass": {"uniform": [0.4, 0.6]}}}})
    envs = planquad.gym.TrackVectorEnv(s, num_envs=3, residual=True, sample_plants=True)
    envs.reset(seed=2)
    assert len({sc.plant.mass for sc in envs.core.scenarios}) == 3 and envs.core.native is not None
    singles = [planquad.gym.TrackEnv(envs.core.scenarios[i], residual=True, native=False) for i in range(3)]
    for env in singles:
        env.reset()
    rng = np.random.default_rng(0)
    for _ in range(20):
        actions = rng.uniform(-0.5, 0.5, (3, 2))
        obs, *_ = envs.step(actions)
        for i, env in enumerate(singles):
            np.testing.assert_array_equal(obs[i], env.step(actions[i])[0])


def test_a_sweep_of_the_computer_s_rate_is_refused_at_the_plant_that_differs(tmp_path):
    s = _short("case_b_rates", tmp_path).with_overrides({"sweep": {"grid": {"controller.rate": [100, 50]}}})
    env = planquad.gym.TrackEnv(s, sample_plants=True)
    with pytest.raises(ValueError, match="acts every 20 physics steps, the environment every 10"):
        for seed in range(20):                     # the cells come uniformly: 50 Hz within a few draws
            env.reset(seed=seed)
