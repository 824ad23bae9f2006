"""planquad.gym: Gymnasium's own checkers, the zero residual as the paper's law bit for bit,
bad actions, the vector environment's autoreset."""

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from gymnasium.utils.passive_env_checker import env_reset_passive_checker, env_step_passive_checker

import planquad.gym
from conftest import REPO
from planquad.experiments.run import run_loaded
from planquad.logs.reader import read_log
from planquad.scenario.loader import parse_scenario
from planquad.sim.plant import default_vehicle

SHORT = (REPO / "scenarios" / "case_b.yaml").read_text().replace("duration: 20.0", "duration: 1.0")


def _scenario(tmp_path, extra=""):
    s = parse_scenario(SHORT + extra, source="case_b.yaml", defaults=default_vehicle())
    return s.with_overrides({"log": str(tmp_path / "run.mcap"), "controller.sampling": "step"})


@pytest.mark.parametrize("residual", [False, True])
def test_gymnasiums_checkers_pass(tmp_path, residual):
    env = gymnasium.make("planquad/Track-v0", scenario=_scenario(tmp_path), residual=residual)
    check_env(env.unwrapped, skip_render_check=True)
    env_reset_passive_checker(env.unwrapped, seed=3)
    env_step_passive_checker(env.unwrapped, env.action_space.sample())


@pytest.mark.parametrize("repeat, disturbance", [(1, "{type: random_force, std: [0.02, 0.02], seed: 4}"),
                                                 (5, "{type: random_force, std: [0.02, 0.02], seed: 4}"),
                                                 (4, "{type: sensor_noise, std: [0.01, 0.01, 0.01, 0.01, 0.01, 0.01], seed: 3}")])
def test_the_zero_residual_is_planquads_law_bit_for_bit(tmp_path, repeat, disturbance):
    """planquad run of the scenario (the law sampled per step) and the environment with a zero
    residual, its action held `repeat` physics steps (the law still runs at every one): the same
    state after every environment step as the log's at that physics step, as int64 bit patterns."""
    s = _scenario(tmp_path, f"disturbances: [{disturbance}]\n")
    run_loaded(s)
    logged = read_log(s.log).steps.x                  # (n, 6): the state at each step's start
    env = planquad.gym.TrackEnv(s, residual=True, action_repeat=repeat)
    env.reset()
    states = []
    for _ in range(s.n_steps // repeat):
        *_, info = env.step(np.zeros(2))
        states.append(info["state"])
        assert info["physics_steps"] == repeat
    np.testing.assert_array_equal(np.array(states[:-1]).view(np.int64), logged[repeat::repeat].view(np.int64))


def test_an_episode_ends_as_the_scenario_says(tmp_path):
    env = planquad.gym.TrackEnv(_scenario(tmp_path, "abort: {position_error: 0.1}\n"), residual=False)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (16,) and env.observation_space.contains(obs)
    for k in range(1000):
        obs, reward, terminated, truncated, _ = env.step(np.array([1.0, -1.0]))    # full thrust, spinning
        if terminated:
            break
    assert terminated and reward == planquad.gym.Reward().diverged and k < 999
    env.reset()
    for k in range(1000):
        *_, terminated, truncated, _ = env.step(np.zeros(2))
    assert truncated or terminated


@pytest.mark.parametrize("action, words", [(np.zeros(3), "shape"), (np.array([np.nan, 0.0]), "finite")])
def test_bad_actions_are_errors_not_crashes(tmp_path, action, words):
    env = planquad.gym.TrackEnv(_scenario(tmp_path))
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(2))
    env.reset()
    with pytest.raises(ValueError, match=words):
        env.step(action)


def test_the_vector_env_steps_s_plants_and_resets_each_on_the_next_step(tmp_path):
    s = _scenario(tmp_path).with_overrides({"duration": 0.01})         # 10 steps an episode
    envs = planquad.gym.TrackVectorEnv(s, num_envs=4)
    single = planquad.gym.TrackEnv(s)
    first, _ = envs.reset(seed=0)
    start, _ = single.reset()
    np.testing.assert_array_equal(first, np.tile(start, (4, 1)))
    for k in range(10):
        obs, reward, terminated, truncated, _ = envs.step(np.zeros((4, 2)))
        one = single.step(np.zeros(2))
        np.testing.assert_array_equal(obs[0], one[0])                  # plant 0 is the single env
    assert truncated.all() and not terminated.any()
    obs, reward, terminated, truncated, _ = envs.step(np.ones((4, 2)))  # the autoreset step
    np.testing.assert_array_equal(obs, first)
    assert (reward == 0).all() and not (terminated | truncated).any()


def test_the_random_search_example_runs_and_improves_on_nothing_worse_than_the_law():
    import subprocess
    import sys

    result = subprocess.run([sys.executable, "examples/gym_random_search.py", "--iterations", "1"], cwd=REPO,
                            capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    lines = result.stdout.splitlines()
    law, best = float(lines[0].split()[-1]), float(lines[-1].split()[-1])
    assert best >= law                      # the search keeps the best: never worse than W = 0


def test_episodes_are_logs_that_render_plot_and_verify(tmp_path):
    """An episode of the zero residual is `planquad run`'s log: replay --verify certifies every
    record; an agent's episode (cut short by a reset) fails verify naming the first step its
    commands differ from the law's; render and plot read both."""
    from conftest import planquad as command

    s = _scenario(tmp_path)
    env = planquad.gym.TrackEnv(s, residual=True, log_dir=tmp_path)
    env.reset()
    done = False
    while not done:
        *_, terminated, truncated, _ = env.step(np.zeros(2))
        done = terminated or truncated
    env.reset()
    for _ in range(50):
        env.step(np.array([0.4, -0.4]))
    env.close()
    law, agent = tmp_path / "episode-0000.mcap", tmp_path / "episode-0001.mcap"
    verified = command("replay", law, "--verify")
    assert verified.returncode == 0 and "every other record equal to the log this run writes" in verified.stdout
    refused = command("replay", agent, "--verify")
    assert refused.returncode == 1 and "step 0 (t = 0.0000 s)" in refused.stderr
    assert command("plot", law, agent, "-o", tmp_path / "figs").returncode == 0
    assert command("render", agent, "-o", tmp_path / "agent.mp4", "--width", "160", "--height", "120").returncode == 0


def test_reset_with_a_seed_draws_the_plant_and_the_disturbances(tmp_path):
    text = "disturbances: [{type: random_force, std: [0.02, 0.02], seed: 4}]\nsweep: {samples: 10, vary: {plant.mass: {uniform: [0.3, 1.2]}}}\n"
    env = planquad.gym.TrackEnv(_scenario(tmp_path, text), sample_plants=True)
    env.reset(seed=7)
    first = (env.scenario.plant.mass, env.scenario.disturbances.items[0].seed)
    env.reset(seed=7)
    assert (env.scenario.plant.mass, env.scenario.disturbances.items[0].seed) == first     # the seed decides
    env.reset(seed=8)
    assert env.scenario.plant.mass != first[0] and 0.3 <= env.scenario.plant.mass <= 1.2
    with pytest.raises(ValueError, match="sweep"):
        planquad.gym.TrackEnv(_scenario(tmp_path), sample_plants=True)


def test_the_vector_env_refuses_bad_actions_naming_the_env(tmp_path):
    envs = planquad.gym.TrackVectorEnv(_scenario(tmp_path), num_envs=3)
    envs.reset(seed=0)
    with pytest.raises(ValueError, match=r"shape \(3, 2\)"):
        envs.step(np.zeros((2, 2)))
    bad = np.zeros((3, 2))
    bad[2, 1] = np.inf
    with pytest.raises(ValueError, match=r"env 2 \(component 1\)"):
        envs.step(bad)


@pytest.mark.parametrize("scenario", [{"duration": 1.0}, 5, b"case_b.yaml"])
def test_a_scenario_that_is_none_of_the_documented_kinds_is_a_typeerror_naming_them(scenario):
    # a dict was "AttributeError: 'dict' object has no attribute 'with_overrides'"
    import planquad.gym

    with pytest.raises(TypeError, match="must be a Scenario"):
        planquad.gym.TrackEnv(scenario)
    with pytest.raises(TypeError, match="must be a Scenario"):
        planquad.gym.TrackVectorEnv(scenario, num_envs=2)


def test_bounds_of_the_envs_arguments_are_one_line_errors_naming_them(monkeypatch):
    """num_envs=10**6 built without bound (0.7 GB after 100 s); action_repeat=10**20 and a complex
    action were accepted (the action cast to its real part); reset(seed=-1) raised Gymnasium's own
    error. Each is now planquad's ValueError, saying what is accepted."""
    import planquad.gym as gym
    from planquad.gym.vector import MAX_ENVS

    with pytest.raises(ValueError, match=f"num_envs must be a whole number from 1 to {MAX_ENVS} .*2 kB"):
        gym.TrackVectorEnv(num_envs=10**6)
    monkeypatch.setenv("PLANQUAD_MAX_ENVS", "3")
    with pytest.raises(ValueError, match="from 1 to 3"):
        gym.TrackVectorEnv(num_envs=4)
    with pytest.raises(ValueError, match="action_repeat must be a whole number from 1 to the episode's"):
        gym.TrackEnv(action_repeat=10**20)
    with pytest.raises(ValueError, match="holds an action longer than the episode"):
        gym.TrackEnv(control_rate=1e-320)
    env = gym.TrackEnv()
    with pytest.raises(ValueError, match=r"reset\(seed=\) takes None .* or a whole number >= 0, got -1"):
        env.reset(seed=-1)
    with pytest.raises(ValueError, match="got 1.5"):
        env.reset(seed=1.5)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="expected real-valued actions, got an array of complex128"):
        env.step(np.array([0.1 + 1j, 0.0]))
    env.step(np.array([0.1, 0.0]))
    vec = gym.TrackVectorEnv(num_envs=2)
    with pytest.raises(ValueError, match="TrackVectorEnv: reset"):
        vec.reset(seed=-1)
