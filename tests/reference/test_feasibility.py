"""`planquad check`, rotor limits in the plant, and waypoint references in scenarios (issue 5)."""

import math
import subprocess
import sys

import numpy as np
import pytest

from conftest import NOMINAL, REPO
from planquad.vehicle.mixer import thrust_from_input
from planquad.errors import ScenarioError
from planquad.reference.inversion import reference_from_flat
from planquad.sim.plant import default_vehicle
from planquad.experiments.run import check
from planquad.logs.reader import read_log
from planquad.scenario.loader import load_scenario, parse_scenario

CASE_A_WAYPOINT_TOL = 1e-8   # m, a waypoint reference flown in Case A conditions


def planquad(*args):
    return subprocess.run([sys.executable, "-m", "planquad.cli", *map(str, args)], cwd=REPO,
                          capture_output=True, text=True, timeout=120)


def scenario(text, tmp_path=None):
    return parse_scenario(text, source="s.yaml", defaults=default_vehicle(),
                          path=None if tmp_path is None else tmp_path / "s.yaml")


def test_check_finds_the_free_fall_of_the_unflyable_scenario_at_the_right_time():
    report = check(load_scenario(REPO / "scenarios/unflyable.yaml", defaults=default_vehicle()))
    # Independently: Zddot = -r w^2 sin(w t) = -2 sin t, so 1 - 2 sin t <= 0 from asin(1/2);
    # the report's grid is the run's half step, 0.5 ms.
    first_grid_time = math.ceil(math.asin(0.5) / 5e-4) * 5e-4
    assert not report.flyable and "free fall" in report.violation.what
    assert report.violation.time == pytest.approx(first_grid_time, abs=1e-12)
    result = planquad("run", "scenarios/unflyable.yaml", "--log", "/dev/null/never.mcap")
    assert result.returncode == 1 and "t = 0.5240 s" in result.stderr and "free fall" in result.stderr


def test_check_extremes_match_a_brute_force_evaluation():
    s = load_scenario(REPO / "scenarios/case_b.yaml", defaults=default_vehicle())
    report = check(s)
    t = np.arange(0, 40_001) * 5e-4
    x, u = reference_from_flat(s.trajectory.flat(t, 4), NOMINAL)
    thrust = thrust_from_input(u, NOMINAL.arm)
    by_name = {e.name: e for e in report.extremes}
    expected = {"rotor 1 thrust": thrust[:, 0], "rotor 2 thrust": thrust[:, 1], "theta_ref": x[:, 4],
                "thetadot_ref": x[:, 5], "free-fall margin Zddot_d + g": s.trajectory.flat(t, 2)[:, 1, 2] + 1}
    for name, values in expected.items():
        e = by_name[name]
        assert e.low == pytest.approx(values.min(), abs=1e-12) and e.t_low == t[values.argmin()]
        assert e.high == pytest.approx(values.max(), abs=1e-12) and e.t_high == t[values.argmax()]
    # The thrust rate is a central difference: against the rotor thrust's analytic scale.
    rate = by_name["rotor 1 thrust rate"]
    assert abs(rate.high - np.gradient(thrust[:, 0], 5e-4).max()) < 1e-6
    assert report.flyable and math.isinf(report.smoothness)


def test_check_command_exit_codes_and_plot(tmp_path):
    good = planquad("check", "scenarios/case_b.yaml", "--plot", tmp_path / "m.png")
    assert good.returncode == 0 and "verdict: flyable" in good.stdout and (tmp_path / "m.png").stat().st_size
    bad = planquad("check", "scenarios/unflyable.yaml")
    assert bad.returncode == 1 and "NOT flyable" in bad.stdout
    again = planquad("check", "scenarios/case_b.yaml", "--plot", tmp_path / "m.png")
    assert again.returncode == 2 and "--force" in again.stderr


def test_thrust_above_the_rotor_limit_is_not_flyable():
    s = scenario("plant: {actuator: {thrust_max: 0.45}}\n")
    report = check(s)
    assert not report.flyable and "thrust_max" in report.violation.what and report.violation.value > 0.45


def test_saturating_rotors_never_exceed_their_limit_and_are_counted(tmp_path):
    path = tmp_path / "sat.yaml"
    path.write_text("duration: 10.0\nplant: {mass: 0.5, gravity: 1.05, inertia: 1.7, arm: 1.01, "
                    "actuator: {time_constant: 0.001, gain: 0.995, thrust_max: 0.45}}\n")
    refused = planquad("run", path, "--log", tmp_path / "sat.mcap")
    assert refused.returncode == 1 and "thrust_max" in refused.stderr
    result = planquad("run", path, "--log", tmp_path / "sat.mcap", "--force")
    assert result.returncode == 0, result.stderr
    log = read_log(tmp_path / "sat.mcap")
    assert log.steps.thrust.max() <= 0.995 * 0.45 + 1e-15
    assert log.steps.thrust_cmd.max() > 0.45
    saturated = (log.steps.thrust_cmd > 0.45) | (log.steps.thrust_cmd < 0.0)
    np.testing.assert_array_equal(log.steps.saturated, saturated.astype(float))
    assert log.summary["error"]["saturated_steps"] == int(saturated.any(axis=1).sum()) > 0
    assert f"saturated rotor: {log.summary['error']['saturated_steps']}" in result.stdout


def test_waypoint_reference_in_case_a_conditions_tracks_within_1e_8(tmp_path):
    path = tmp_path / "wp.yaml"
    path.write_text("duration: 16.0\ncontroller: {feedback: none}\ntrajectory: {type: waypoints, "
                    "points: [[0, 0], [1, 0.5], [2, 0], [1, -0.5], [0, 0]], times: [0, 4, 8, 12, 16]}\n")
    assert planquad("check", path).returncode == 0
    result = planquad("run", path, "--log", tmp_path / "wp.mcap")
    assert result.returncode == 0, result.stderr
    assert read_log(tmp_path / "wp.mcap").summary["error"]["max_position_error"] <= CASE_A_WAYPOINT_TOL


@pytest.mark.parametrize("block, message", [
    ("{type: waypoints, points: [[0, 0]], times: [0]}", "expected a list of at least 2 [X, Z] points"),
    ("{type: waypoints, points: [[0, 0], [1, 1]], times: [0, 0]}", "times must increase"),
    ("{type: waypoints, points: [[0, 0], [.nan, 1]], times: [0, 5]}", "expected a number"),
    ("{type: waypoints, points: [[0, 0], [1, 1]]}", "give either times, or both max_speed"),
    ("{type: waypoints, points: [[0, 0], [1, 1]], times: [0, 5]}", "ending at t = 5"),
    ("{type: rest_to_rest, start: [0, 0], end: [1, 0], duration: 3}", "set hold_end: true"),
])
def test_bad_waypoint_blocks_name_the_line_and_field(block, message):
    with pytest.raises(ScenarioError) as error:
        scenario(f"duration: 10.0\ntrajectory: {block}\n")
    assert str(error.value).startswith("s.yaml:2: trajectory") and message in str(error.value)


def test_csv_waypoints_with_a_missing_column_name_file_and_line(tmp_path):
    (tmp_path / "w.csv").write_text("t,X\n0,0\n5,1\n")
    with pytest.raises(ScenarioError, match=r"w.csv:1: missing column Z"):
        scenario("duration: 5.0\ntrajectory: {type: csv, file: w.csv}\n", tmp_path)
    (tmp_path / "w.csv").write_text("t,X,Z\n0,0,0\n5,1,1\n")
    assert scenario("duration: 5.0\ntrajectory: {type: csv, file: w.csv}\n", tmp_path).trajectory.t_end == 5.0


def test_gallery_scenarios_are_what_the_readme_says():
    for name in ("figure_eight_aggressive", "waypoint_course", "rest_to_rest"):
        assert check(load_scenario(REPO / f"scenarios/{name}.yaml", defaults=default_vehicle())).flyable
