"""Warnings before a pretty summary hides a bad run (planquad.experiments.advice)."""

import numpy as np

from conftest import REPO, planquad
from planquad.experiments.replay import verify
from planquad.experiments.run import run_loaded
from planquad.logs.reader import open_log, read_log
from planquad.scenario.loader import load_resolved, parse_scenario
from planquad.sim.plant import default_vehicle
from planquad.sim.watch import ReversalCounter

PAPER = "controller: {Q: [10, 10, 10, 10, 10, 10], R: [1, 1]}\n"


def _crazyflie(tmp_path, extra=""):
    text = (REPO / "scenarios" / "crazyflie.yaml").read_text() + extra
    s = parse_scenario(text, source="crazyflie.yaml", defaults=default_vehicle())
    return s.with_overrides({"log": str(tmp_path / "cf.mcap")})


def test_the_crazyflie_with_derived_weights_flies_cleanly(tmp_path):
    result = run_loaded(_crazyflie(tmp_path))
    summary = result.summary
    assert summary["outcome"] == "completed" and summary["warnings"] == []
    assert summary["error"]["saturated_steps"] == 0
    cmd = read_log(result.log_path).steps.thrust_cmd
    assert 0.0 < cmd.min() and cmd.max() < 0.3                     # inside the rotors' range throughout
    watch = ReversalCounter(0.0)                                   # even counting every turn
    watch.update(cmd)
    assert watch.per_second(0.001) < 2.0                           # a figure-eight's own turns, no chatter
    assert summary["error"]["max_position_error"] < 0.005


def test_the_crazyflie_with_the_papers_weights_warns(tmp_path):
    result = run_loaded(_crazyflie(tmp_path, PAPER))
    warnings = result.summary["warnings"]
    assert any("bandwidth" in w and "exceeds the rotors'" in w for w in warnings)
    assert any("chatter" in w for w in warnings) and any("saturated on" in w for w in warnings)
    assert verify(result.log_path, open_log(result.log_path)).startswith(f"{result.log_path}: verified")
    shown = planquad("run", str(REPO / "scenarios" / "crazyflie.yaml"), "--log", str(tmp_path / "x.mcap"))
    assert shown.returncode == 0 and "warning" not in shown.stdout


def test_normalised_units_beside_physical_limits_warn():
    s = parse_scenario("plant: {actuator: {thrust_max: 2.0}}\n", source="s.yaml", defaults=default_vehicle())
    from planquad.experiments.advice import design_warnings

    assert any("units look normalised" in w and "gravity: 9.81" in w for w in design_warnings(s))
    assert design_warnings(load_resolved(REPO / "scenarios" / "case_b.yaml")) == []


def test_reversals_count_only_turns_beyond_the_hysteresis_however_blocked():
    t = np.arange(10000) * 0.001
    chatter = np.stack([np.sign(np.sin(2 * np.pi * 50 * t)), np.sin(2 * np.pi * 0.5 * t)], axis=1)
    noise = 0.01 * np.random.default_rng(0).standard_normal((10000, 2))
    whole, cut = ReversalCounter(0.1), ReversalCounter(0.1)
    whole.update(chatter + noise)
    for i in range(0, 10000, 777):
        cut.update((chatter + noise)[i:i + 777])
    assert whole.count.tolist() == cut.count.tolist()
    assert whole.count[0] == 999 and whole.count[1] == 10       # 50 Hz square: 2 turns a period; 0.5 Hz: 10 in 10 s
