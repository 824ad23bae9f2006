"""Plant sampling by seed (grid and random) in both environments, episode logs of the vector
environment, log_dir's errors and reuse, the packaged default scenario."""

import subprocess
import sys

import numpy as np
import pytest

import planquad.gym
from conftest import REPO
from conftest import planquad as command
from planquad.scenario.loader import parse_scenario
from planquad.sim.plant import default_vehicle

SHORT = (REPO / "scenarios" / "case_b.yaml").read_text().replace("duration: 20.0", "duration: 0.05")
GRID = "sweep: {grid: {plant.mass: [0.4, 0.5, 0.6], plant.inertia: [1.5, 1.9]}}\n"
RANDOM = "sweep: {samples: 10, vary: {plant.mass: {uniform: [0.3, 1.2]}, plant.actuator.time_constant: {loguniform: [0.0005, 0.005]}}}\n"


def _scenario(extra=""):
    return parse_scenario(SHORT + extra, source="case_b.yaml", defaults=default_vehicle())


def _plant(scenario):
    return scenario.plant.mass, scenario.plant.inertia


def test_grid_sampling_covers_every_cell_and_the_seed_decides():
    """Regression: a grid sweep always gave its first cell."""
    env = planquad.gym.TrackEnv(_scenario(GRID), sample_plants=True)
    seen = []
    for seed in range(40):
        env.reset(seed=seed)
        seen.append(_plant(env.scenario))
    cells = {(m, j) for m in (0.4, 0.5, 0.6) for j in (1.5, 1.9)}
    assert set(seen) == cells
    env.reset(seed=3)
    assert _plant(env.scenario) == seen[3]
    # and the plant flown is the one drawn: its MuJoCo mass
    assert env.core.plants[0].model.body("vehicle").mass[0] == pytest.approx(seen[3][0])


def test_random_sampling_draws_within_the_distributions_by_seed():
    env = planquad.gym.TrackEnv(_scenario(RANDOM), sample_plants=True)
    draws = []
    for seed in range(8):
        env.reset(seed=seed)
        draws.append((env.scenario.plant.mass, env.scenario.actuator.time_constant))
    masses, lags = np.array(draws).T
    assert len(set(masses)) == 8 and (0.3 <= masses).all() and (masses <= 1.2).all()
    assert (0.0005 <= lags).all() and (lags <= 0.005).all()
    env.reset(seed=5)
    assert (env.scenario.plant.mass, env.scenario.actuator.time_constant) == draws[5]


def test_the_vector_env_samples_a_plant_per_episode_and_flies_it():
    """Each env's plant is drawn at each of its episodes, from the env's seed; an env's run
    equals TrackEnv flying the same sampled scenario."""
    envs = planquad.gym.TrackVectorEnv(_scenario(GRID), num_envs=6, sample_plants=True)
    envs.reset(seed=11)
    first = [_plant(s) for s in envs.core.scenarios]
    assert len(set(first)) > 1
    again = planquad.gym.TrackVectorEnv(_scenario(GRID), num_envs=6, sample_plants=True)
    again.reset(seed=11)
    assert [_plant(s) for s in again.core.scenarios] == first
    single = planquad.gym.TrackEnv(envs.core.scenarios[4], residual=False)
    expected, _ = single.reset()
    rng = np.random.default_rng(0)
    for _ in range(envs.core.n_steps):
        actions = rng.uniform(-0.3, 0.3, (6, 2))
        obs, *_ = envs.step(actions)
        one, *_ = single.step(actions[4])
        np.testing.assert_array_equal(obs[4], one)
    obs, *_ = envs.step(np.zeros((6, 2)))         # the autoreset step: new plants
    assert [_plant(s) for s in envs.core.scenarios] != first or len(set(first)) == 1


def test_vector_env_episodes_are_logs_that_verify(tmp_path):
    """Every episode of every env is a log; the zero residual's replay --verify certifies it."""
    envs = planquad.gym.TrackVectorEnv(_scenario(GRID), num_envs=3, residual=True, sample_plants=True,
                                       log_dir=tmp_path, action_repeat=10)
    envs.reset(seed=0)
    drawn = [s.plant.mass for s in envs.core.scenarios]
    for _ in range(6):                      # 5 steps an episode, then the autoreset step
        envs.step(np.zeros((3, 2)))
    envs.close()
    logs = sorted(tmp_path.glob("episode-*.mcap"))
    assert [p.name for p in logs] == [f"episode-{i:04d}.mcap" for i in range(6)]    # 3 ended, 3 cut short
    for path in logs[:3]:
        verified = command("replay", path, "--verify")
        assert verified.returncode == 0, verified.stderr
        assert "every other record equal to the log this run writes" in verified.stdout
    from planquad.logs.reader import read_log
    import yaml
    logged = [yaml.safe_load(read_log(p).attachments["scenario.yaml"])["plant"]["mass"] for p in logs[:3]]
    assert logged == drawn                   # each episode's log holds the plant it flew


def test_a_missing_log_dir_is_one_clear_error(tmp_path):
    for make in (lambda d: planquad.gym.TrackEnv(_scenario(), log_dir=d),
                 lambda d: planquad.gym.TrackVectorEnv(_scenario(), num_envs=2, log_dir=d)):
        with pytest.raises(ValueError, match=r"log_dir .*missing.* does not exist; create it first"):
            make(tmp_path / "missing")
    (tmp_path / "file").write_text("")
    with pytest.raises(ValueError, match="is not a folder"):
        planquad.gym.TrackEnv(_scenario(), log_dir=tmp_path / "file")


def test_a_reused_log_dir_numbers_on(tmp_path):
    """Regression: a second run in the same log_dir died at its first reset."""
    for run in range(2):
        env = planquad.gym.TrackEnv(_scenario(), residual=True, log_dir=tmp_path)
        for _ in range(2):
            env.reset()
            done = False
            while not done:
                *_, terminated, truncated, _ = env.step(np.zeros(2))
                done = terminated or truncated
        env.close()
    assert sorted(p.name for p in tmp_path.glob("*.mcap")) == [f"episode-{i:04d}.mcap" for i in range(4)]


def test_a_log_dir_someone_else_prepared_is_one_clear_error_and_nothing_is_written_through(tmp_path):
    """A planted episode-<240 digits>.mcap does not make the next name too long; a link planted
    at the next name after the env was made is refused in one line, its target untouched."""
    (tmp_path / ("episode-" + "9" * 240 + ".mcap")).write_text("")
    env = planquad.gym.TrackEnv(_scenario(), log_dir=tmp_path)
    victim = tmp_path / "victim.txt"
    victim.write_text("victim")
    (tmp_path / "episode-0000.mcap").symlink_to(victim)
    with pytest.raises(planquad.errors.OutputError, match=r"cannot write the episode log .*episode-0000.mcap"):
        env.reset(seed=0)
    assert victim.read_text() == "victim"
    (tmp_path / "episode-999999999.mcap").write_text("")
    with pytest.raises(ValueError, match="holds episode numbers up to 999999999"):
        planquad.gym.TrackEnv(_scenario(), log_dir=tmp_path)


def test_the_default_scenario_is_packaged_and_works_from_another_folder(tmp_path):
    """Regression: gym.make("planquad/Track-v0") looked for scenarios/case_b.yaml in the current folder."""
    packaged = REPO / "planquad" / "gym" / "scenarios" / "case_b.yaml"
    assert packaged.read_bytes() == (REPO / "scenarios" / "case_b.yaml").read_bytes()    # one source, checked
    code = ("import planquad.gym, gymnasium, numpy as np\n"
            "env = gymnasium.make('planquad/Track-v0', residual=True, control_rate=100)\n"
            "obs, _ = env.reset(seed=0)\n"
            "obs, r, *_ = env.step(np.zeros(2, dtype=np.float32))\n"
            "print(env.unwrapped.scenario.name, obs.shape, obs.dtype, r < 0)\n")
    result = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert result.stdout.split() == ["case_b", "(16,)", "float32", "True"]
