"""stable-baselines3 (the `rl` extra): its env checker on TrackEnv, the VecEnv adapter's
conventions, PPO through it, and the shipped PPO example's smoke run (deterministic)."""

import json
import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

import planquad.gym  # noqa: E402
from conftest import REPO  # noqa: E402
from planquad.scenario.loader import parse_scenario  # noqa: E402
from planquad.sim.plant import default_vehicle  # noqa: E402

SHORT = (REPO / "scenarios" / "case_b.yaml").read_text().replace("duration: 20.0", "duration: 0.1")
SWEEP = "sweep: {samples: 10, vary: {plant.mass: {uniform: [0.4, 0.6]}}}\n"


def _scenario(extra=""):
    return parse_scenario(SHORT + extra, source="case_b.yaml", defaults=default_vehicle())


def test_sb3s_env_checker_passes_without_warnings():
    import warnings

    from stable_baselines3.common.env_checker import check_env

    with warnings.catch_warnings():
        warnings.simplefilter("error")               # float64 spaces, unbounded boxes: SB3 warns
        check_env(planquad.gym.TrackEnv(_scenario(), residual=True, control_rate=100), warn=True)


def test_the_vecenv_adapter_resets_in_the_step_and_keeps_the_terminal_observation():
    from planquad.gym.sb3 import TrackVecEnv

    venv = TrackVecEnv(planquad.gym.TrackVectorEnv(_scenario(SWEEP), num_envs=3, residual=True,
                                                   sample_plants=True, action_repeat=10))
    venv.seed(5)
    first = venv.reset()
    assert first.shape == (3, 16) and first.dtype == np.float32
    for k in range(10):                              # 100 physics steps: the episode's end at k = 9
        obs, reward, done, infos = venv.step(np.zeros((3, 2), dtype=np.float32))
        assert reward.dtype == np.float32 and (reward < 0).all()
        assert done.all() == (k == 9)
    assert all(info["TimeLimit.truncated"] and info["terminal_observation"].shape == (16,) for info in infos)
    assert not np.array_equal(infos[0]["terminal_observation"], obs[0])
    np.testing.assert_array_equal(obs[:, 14:], 0.0)         # a new episode: no previous action yet
    venv.seed(5)
    np.testing.assert_array_equal(venv.reset(), first)       # the seed decides the plants


PPO_FEW_STEPS = """
import planquad.gym, torch
from stable_baselines3 import PPO
from planquad.gym.sb3 import TrackVecEnv
from planquad.scenario.loader import parse_scenario
from planquad.sim.plant import default_vehicle
torch.set_num_threads(1)
s = parse_scenario(open("scenarios/case_b.yaml").read().replace("duration: 20.0", "duration: 0.1") + SWEEP,
                   source="case_b.yaml", defaults=default_vehicle())
venv = TrackVecEnv(planquad.gym.TrackVectorEnv(s, num_envs=2, residual=True, sample_plants=True, control_rate=100))
model = PPO("MlpPolicy", venv, n_steps=32, batch_size=32, n_epochs=1, seed=0, device="cpu")
before = [p.detach().clone() for p in model.policy.parameters()]
model.learn(total_timesteps=64)
changed = any(not torch.equal(a, b) for a, b in zip(before, model.policy.parameters()))
print(model.num_timesteps, changed)
"""


def test_ppo_learns_through_the_adapter_for_a_few_steps():
    """In a process of its own: torch's sympy imports `colorsys`, which tests/test_trust.py
    checks no test imports."""
    code = f"SWEEP = {SWEEP!r}\n" + PPO_FEW_STEPS
    result = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    assert result.stdout.split() == ["64", "True"]          # 64 steps, and the policy's weights moved


def test_the_ppo_example_smoke_runs_and_is_repeatable(tmp_path):
    """--smoke: a few thousand steps; the return is finite and the trained policy evaluated twice
    gives the same returns bit for bit; two runs from the same seed train the same policy."""
    runs = []
    for _ in range(2):
        result = subprocess.run([sys.executable, "examples/ppo_track.py", "--smoke"], cwd=REPO,
                                capture_output=True, text=True, timeout=300)
        assert result.returncode == 0, result.stderr
        runs.append(json.loads(result.stdout.splitlines()[-1]))
    summary = runs[0]
    assert summary["finite"] and summary["repeatable"] and summary["timesteps"] >= 1024
    assert summary["returns_policy"] == runs[1]["returns_policy"]
    assert summary["returns_law"] == runs[1]["returns_law"] and summary["returns_policy"] != summary["returns_law"]
