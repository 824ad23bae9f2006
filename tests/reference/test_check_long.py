"""The pre-flight check of long references (issue 25, item 3): a periodic one evaluated over one
period only where the rest is proven to repeat it, a late violation still found, Ctrl-C honoured."""

import os
import signal
import threading

import numpy as np
import pytest
from conftest import REPO

from planquad.cli.app import main
from planquad.experiments.run import check
from planquad.reference.inversion import reference_from_flat
from planquad.scenario.loader import load_scenario, parse_scenario
from planquad.sim.plant import default_vehicle
from planquad.vehicle.mixer import thrust_from_input

CASE_B = REPO / "scenarios/case_b.yaml"
PERIOD = 12.566370614359172       # Case B's circle


def scenario(text):
    return parse_scenario(text, source="s.yaml", defaults=default_vehicle())


def case_b(duration: float, actuator: str = "{time_constant: 0.001, gain: 0.995}"):
    text = CASE_B.read_text().replace("duration: 20.0", f"duration: {duration}")
    return scenario(text.replace("actuator: {time_constant: 0.001, gain: 0.995}", f"actuator: {actuator}"))


def brute_force(s):
    """Every grid point of the run's half-step grid at once: the rotor thrusts and the free-fall margin."""
    t = np.arange(int(round(s.duration / (s.timestep / 2))) + 1) * (s.timestep / 2)
    flat = s.trajectory.flat(t, 4)
    x, u = reference_from_flat(flat, s.model)
    return t, thrust_from_input(u, s.model.arm), x, flat[:, 1, 2] + s.model.gravity


def test_a_periodic_reference_is_checked_over_one_period_and_agrees_with_every_grid_point():
    s = case_b(300.0)
    report = check(s)
    assert report.flyable and report.period == PERIOD
    t, thrust, x, margin = brute_force(s)
    assert (thrust >= 0).all() and (margin > 0).all() and (np.abs(np.degrees(x[:, 4])) < 90).all()
    by_name = {e.name: e for e in report.extremes}
    # The first period's extremes: within the proof's reach of the whole grid's (dt/2 times the rate).
    reach = 2 * 2.5e-4 * max(abs(by_name["rotor 1 thrust rate"].low), abs(by_name["rotor 1 thrust rate"].high))
    assert abs(by_name["rotor 1 thrust"].low - thrust[:, 0].min()) <= reach
    assert abs(by_name["rotor 1 thrust"].high - thrust[:, 0].max()) <= reach
    assert by_name["rotor 1 thrust"].t_high <= PERIOD + 1e-3
    # A run shorter than two periods is evaluated at every grid point, as before.
    assert check(case_b(20.0)).period is None


def test_a_periodic_reference_that_grazes_a_limit_late_is_checked_at_every_grid_point():
    # thrust_max just above the first period's largest rotor thrust: the grid points of later
    # periods fall at other phases of the circle, and one of them exceeds it.
    probe = {e.name: e for e in check(case_b(60.0)).extremes}
    first_max = max(probe["rotor 1 thrust"].high, probe["rotor 2 thrust"].high)
    s = case_b(60.0, f"{{time_constant: 0.001, gain: 0.995, thrust_max: {first_max + 1e-10!r}}}")
    t, thrust, _, _ = brute_force(s)
    over = (thrust > s.actuator.thrust_max).any(axis=1)
    assert over.any() and t[np.argmax(over)] > PERIOD      # the violation is past the first period
    report = check(s)
    assert report.period is None and not report.flyable
    assert report.violation.time == t[np.argmax(over)] and "above thrust_max" in report.violation.what


def test_a_violation_late_in_a_long_non_periodic_reference_is_found_at_its_grid_time():
    # A rest-to-rest climb over 600 s (not periodic): its braking in the second half outdoes gravity.
    s = scenario("duration: 600.0\ntrajectory: {type: rest_to_rest, start: [0, 0], end: [0, 2.0e6], "
                 "duration: 600.0}\n")
    t, _, _, margin = brute_force(s)
    report = check(s)
    assert report.period is None and not report.flyable and "free fall" in report.violation.what
    assert report.violation.time == t[np.argmax(margin <= 0)] and report.violation.time > 300


def test_check_command_is_interrupted_by_ctrl_c_with_130_and_one_line(tmp_path, capsys):
    if threading.current_thread() is not threading.main_thread():
        pytest.skip("signals reach the main thread only")
    path = tmp_path / "long.yaml"     # not periodic: every grid point of 20,000 s (tens of seconds)
    path.write_text("duration: 20000.0\ntrajectory: {type: waypoints, points: [[0, 0], [1, 0.5], [2, 0]],"
                    " times: [0, 10000, 20000]}\n")
    timer = threading.Timer(1.0, os.kill, (os.getpid(), signal.SIGINT))
    timer.start()
    try:
        code = main(["check", str(path)])
    finally:
        timer.cancel()
    err = capsys.readouterr().err
    assert code == 130 and err.strip() == "planquad: interrupted by SIGINT"


def test_every_periodic_shape_gives_the_verdict_of_every_grid_point():
    for trajectory in ("{type: hover}", "{type: figure_eight}", "{type: figure_eight, period: 30.0}",
                       "{type: circle, radius: 0.5, period: 5.0}", "{type: circle, radius: 3.0, period: 5.0}"):
        s = scenario(f"duration: 100.0\ntrajectory: {trajectory}\n")
        report = check(s)
        t, thrust, x, margin = brute_force(s)
        bad = (thrust < 0).any(axis=1) | (margin <= 0) | (np.abs(np.degrees(x[:, 4])) >= 90)
        assert report.flyable == (not bad.any()), trajectory
        if bad.any():     # found at its grid time, every grid point evaluated to find it
            assert report.violation.time == t[np.argmax(bad)] and report.period is None, trajectory
        else:
            assert report.period == s.trajectory.repeats_every(), trajectory
    assert load_scenario(CASE_B, defaults=default_vehicle()).trajectory.repeats_every() == PERIOD
