"""Re-timing (planquad.reference.retime, planquad.retime, `planquad check --retime`): the time map
against scipy's B-splines, the composition against finite differences of the flown path and
against a shape's own period, uniform scaling's closed form, and the shipped references."""

import math

import numpy as np
import pytest

import planquad
from conftest import NOMINAL, REPO, planquad as command
from planquad.errors import InfeasibleReference, ScenarioError
from planquad.reference.feasibility import margin_series
from planquad.reference.inversion import reference_from_flat
from planquad.reference.retime import (DEGREE, Band, Retimed, TimeMap, half_step_grid, retime_uniform,
                                       retime_varying)
from planquad.reference.shapes import Circle, FigureEight
from planquad.vehicle.params import Actuator

FIGURE_EIGHT = FigureEight(width=3.0, height=1.0, period=13.0)     # scenarios/figure_eight_aggressive.yaml
MAP_TOLERANCE = 1e-12          # the time map against scipy's B-spline, relative
FD_THRUST_TOLERANCE = 1e-5     # N: the feedforward from the path's positions alone


def _random_map(seed: int, intervals: int = 9, duration: float = 30.0) -> TimeMap:
    rng = np.random.default_rng(seed)
    return TimeMap(duration, tuple(rng.uniform(0.3, 1.5, intervals + DEGREE)))


@pytest.mark.parametrize("seed", range(5))
def test_time_map_is_scipys_bspline_and_its_antiderivative(seed):
    from scipy.interpolate import BSpline

    time_map = _random_map(seed)
    n, T = time_map.intervals, time_map.duration
    knots = np.concatenate([np.zeros(DEGREE), np.linspace(0, T, n + 1), np.full(DEGREE, T)])
    rate = BSpline(knots, np.array(time_map.rates), DEGREE)
    s = rate.antiderivative()
    t = np.linspace(0, T, 2001)
    mine = time_map.derivatives(t, 5)
    scale = np.abs(mine).max(axis=0)
    np.testing.assert_allclose(mine[:, 0], s(t) - s(0), atol=MAP_TOLERANCE * scale[0])
    for k in range(1, 6):
        np.testing.assert_allclose(mine[:, k], rate.derivative(k - 1)(t) if k > 1 else rate(t),
                                   atol=1e-10 * scale[k], err_msg=f"derivative {k}")
    assert time_map.span == pytest.approx(s(T) - s(0), rel=MAP_TOLERANCE)
    assert (mine[:, 1] > 0).all()                 # positive coefficients: ds/dt > 0


@pytest.mark.parametrize("k", [0.7, 1.0, 1.7, 4.0])
def test_uniform_retiming_is_the_same_shape_with_a_longer_period(k):
    retimed = Retimed(FIGURE_EIGHT, TimeMap(26.0 * k, (1 / k,)))
    slower = FigureEight(width=3.0, height=1.0, period=13.0 * k)
    t = np.linspace(-0.1, 26.0 * k, 3001)
    np.testing.assert_allclose(retimed.flat(t, 5), slower.flat(t, 5), rtol=0, atol=1e-13)


def test_uniform_scaling_closed_form_thrust_and_torque():
    """s = t/k: F - m g -> m Z''(s) / k^2 and M -> J X''''(s) / (g k^4) as k grows (theta ~ X''/(g k^2))."""
    t_path = np.linspace(0, 26, 501)
    p = FIGURE_EIGHT.flat(t_path, 4)
    for k in (30.0, 100.0):
        retimed = Retimed(FIGURE_EIGHT, TimeMap(26.0 * k, (1 / k,)))
        _, u = reference_from_flat(retimed.flat(t_path * k, 4), NOMINAL)
        lift_term = (u[:, 0] - NOMINAL.mass * NOMINAL.gravity) * k**2
        torque_term = u[:, 1] * k**4
        np.testing.assert_allclose(lift_term, NOMINAL.mass * p[:, 1, 2], atol=3 / k**2)
        np.testing.assert_allclose(torque_term, NOMINAL.inertia * p[:, 0, 4] / NOMINAL.gravity, atol=3 / k**2)


def _derivatives_from_positions(trajectory, t, h=0.1, half=6):
    """Derivatives 0..4 of the positions alone, by a degree-10 least-squares polynomial over
    t +- half h at each t: an estimate independent of the chain rule. Shape (n, 2, 5)."""
    offsets = np.arange(-half, half + 1) * h
    positions = trajectory.flat(t[:, None] + offsets, 0)[..., 0]       # (n, 2h+1, 2)
    vander = np.vander(offsets / h, 11, increasing=True)
    coeffs = np.linalg.lstsq(vander, positions.transpose(1, 0, 2).reshape(len(offsets), -1), rcond=None)[0]
    coeffs = coeffs.reshape(11, len(t), 2)
    out = np.empty((len(t), 2, 5))
    for k in range(5):
        out[:, :, k] = coeffs[k] * math.factorial(k) / h**k
    return out


def test_composition_matches_finite_differences_of_the_flown_path():
    retimed = Retimed(FIGURE_EIGHT, _random_map(7, duration=40.0))
    t = np.linspace(1.0, 39.0, 97)
    chain = retimed.flat(t, 4)
    estimate = _derivatives_from_positions(retimed, t)
    for k in range(5):
        np.testing.assert_allclose(estimate[..., k], chain[..., k], atol=1e-5 * np.abs(chain[..., k]).max(),
                                   err_msg=f"derivative {k}")
    thrust = {key: margin_series(t, flat, NOMINAL) for key, flat in (("chain", chain), ("fd", estimate))}
    for rotor in ("F1", "F2"):
        np.testing.assert_allclose(thrust["fd"][rotor], thrust["chain"][rotor], atol=FD_THRUST_TOLERANCE)


def test_order_5_composition_matches_the_derivative_of_order_4():
    retimed = Retimed(FIGURE_EIGHT, _random_map(3, duration=40.0))
    t, h = np.linspace(1.0, 39.0, 301), 1e-4
    fd = (retimed.flat(t + h, 4)[..., 4] - retimed.flat(t - h, 4)[..., 4]) / (2 * h)
    np.testing.assert_allclose(retimed.flat(t, 5)[..., 5], fd, atol=1e-6)


@pytest.fixture(scope="module")
def figure_eight_060():
    """figure_eight_aggressive with rotors limited to 0.6 N: re-timed, margin 0.1."""
    scenario = planquad.load_scenario(REPO / "scenarios/figure_eight_aggressive.yaml").with_overrides(
        {"plant.actuator.thrust_max": 0.6})
    return scenario, planquad.retime(scenario, margin=0.1)


def _independent_margin(scenario):
    """The re-timed scenario's rotor thrusts from finite differences of its flown positions, at
    every sample of its check grid: the fraction of the range to the nearer limit."""
    t = half_step_grid(scenario.duration, scenario.timestep)
    thrust = margin_series(t, _derivatives_from_positions(scenario.trajectory, t), scenario.model)
    rng = scenario.actuator.thrust_max - scenario.actuator.thrust_min
    return np.minimum.reduce([np.minimum(thrust[r] - scenario.actuator.thrust_min,
                                         scenario.actuator.thrust_max - thrust[r]) / rng for r in ("F1", "F2")])


def test_the_aggressive_figure_eight_becomes_flyable(figure_eight_060, tmp_path):
    scenario, report = figure_eight_060
    assert not planquad.check(scenario).flyable
    assert report.needed and report.uniform.before.rotor < -0.25
    for timing in (report.uniform, report.varying):
        assert timing.after.rotor >= 0.1
    assert report.varying.kind == "varying" and report.varying.ratio < 0.85 * report.uniform.ratio
    assert planquad.check(report.scenario).flyable
    assert (_independent_margin(report.scenario) >= 0.1 - 1e-6).all()
    written = report.write(tmp_path / "retimed.yaml")
    again = planquad.load_scenario(written)
    assert again == report.scenario and again.trajectory.smoothness == DEGREE


def test_the_uniform_slowdown_is_the_smallest_by_the_shapes_own_period(figure_eight_060):
    """An independent search: FigureEight(period 13 k) checked on its own half-step grid."""
    scenario, report = figure_eight_060
    k = report.uniform.ratio

    def worst(k):
        t = half_step_grid(26.0 * k, scenario.timestep)
        series = margin_series(t, FigureEight(width=3.0, height=1.0, period=13.0 * k).flat(t, 4), NOMINAL)
        return min(np.min(np.minimum(series[r], 0.6 - series[r])) for r in ("F1", "F2")) / 0.6

    assert worst(k) >= 0.1 and worst(k * (1 - 2e-4)) < 0.1
    assert report.uniform.duration == pytest.approx(26.0 * k) and report.uniform.time_map.rates == (26.0 / report.uniform.duration,)


def test_no_retiming_below_hover_thrust():
    """At 0.45 N the nominal feedforward's hover (m g / 2 = 0.5 N a rotor) is above the limit:
    slowing down cannot help, and the message says what would."""
    scenario = planquad.load_scenario(REPO / "scenarios/figure_eight_aggressive.yaml").with_overrides(
        {"plant.actuator.thrust_max": 0.45})
    with pytest.raises(InfeasibleReference, match=r"m g / 2 = 0.5 N .* raise thrust_max to above 0.5556 N"):
        planquad.retime(scenario)


def test_unflyable_is_a_free_fall_problem_that_retiming_fixes():
    """scenarios/unflyable.yaml: 2 m/s^2 centripetal against g = 1 (free fall at the top); s = t/k
    makes it 2/k^2, so the free-fall margin 0.1 g alone needs k >= sqrt(2 / 0.9)."""
    report = planquad.retime(REPO / "scenarios/unflyable.yaml", margin=0.1)
    assert report.uniform.before.lift < 0
    assert report.uniform.ratio >= math.sqrt(2 / 0.9)
    assert report.chosen.after.rotor >= 0.1 and report.chosen.after.lift >= 0.1
    assert planquad.check(report.scenario).flyable


def test_band_and_margin_out_of_range():
    with pytest.raises(ValueError, match="margin"):
        Band.of(NOMINAL, Actuator(thrust_max=1.0), 0.5)
    with pytest.raises(ScenarioError, match="margin"):
        planquad.retime(REPO / "scenarios/case_b.yaml", margin=-0.1)


def test_already_flyable_is_left_alone():
    report = planquad.retime(REPO / "scenarios/case_b.yaml")
    assert not report.needed and report.scenario is report.original and report.varying is None


def test_varying_never_longer_than_uniform():
    circle = Circle(radius=2.0, period=2 * math.pi)
    uniform = retime_uniform(circle, NOMINAL, None, span=10.0, timestep=0.001, margin=0.1)
    varying = retime_varying(circle, NOMINAL, None, span=10.0, timestep=0.001, margin=0.1, start=uniform)
    assert varying.duration <= uniform.duration


@pytest.mark.parametrize("block, message", [
    ("{type: retimed, reference: {type: circle}, duration: 10, rates: [1, 2, 3]}", "trajectory.rates: expected"),
    ("{type: retimed, reference: {type: circle}, duration: 10, rates: [1, 1, 1, 1, 1, -1]}", "trajectory.rates[5]"),
    ("{type: retimed, reference: {type: circle}, duration: 5, rates: [1]}", "trajectory.duration: expected at least"),
    ("{type: retimed, reference: {type: python, factory: 'm:f'}, duration: 10, rates: [1]}",
     "trajectory.reference.type"),
    ("{type: retimed, reference: {type: retimed, reference: {type: circle}, duration: 10, rates: [1]}, "
     "duration: 10, rates: [1]}", "trajectory.reference.type"),
])
def test_bad_retimed_blocks_are_one_line(block, message):
    with pytest.raises(ScenarioError, match=message.replace("[", r"\[")) as error:
        planquad.parse_scenario(f"duration: 10\ntrajectory: {block}\n")
    assert "\n" not in str(error.value)


def test_check_retime_writes_a_scenario_that_flies_and_verifies(tmp_path):
    out, log = tmp_path / "unflyable_retimed.yaml", tmp_path / "retimed.mcap"
    result = command("check", "scenarios/unflyable.yaml", "--retime", "-o", out)
    assert result.returncode == 0, result.stderr
    assert "uniform: 1.94" in result.stdout and "varying: " in result.stdout and str(out) in result.stdout
    assert command("check", out).returncode == 0
    flown = command("run", out, "--log", log)
    assert flown.returncode == 0, flown.stderr
    verified = command("replay", log, "--verify")
    assert verified.returncode == 0, verified.stderr + verified.stdout
    again = command("check", "scenarios/unflyable.yaml", "--retime", "uniform", "-o", out)
    assert again.returncode == 2 and "exists" in again.stderr
    assert command("check", "scenarios/unflyable.yaml", "-o", out).returncode == 2


def test_drag_aware_scenario_retimes_uniformly_to_a_file_its_own_check_passes(tmp_path):
    """The time-varying map is C^5, the drag-aware feedforward needs C^6: only the uniform slow-down
    is tried, and the result is held to the drag-aware check `planquad check` runs on the file."""
    scenario = planquad.load_scenario(REPO / "scenarios/figure_eight_drag.yaml").with_overrides(
        {"trajectory.period": 6.0, "duration": 6.0})
    report = planquad.retime(scenario)
    assert report.needed and report.varying is None and report.chosen.kind == "uniform"
    path = report.write(tmp_path / "retimed.yaml")
    assert planquad.check(planquad.load_scenario(path)).flyable


def test_check_retime_never_writes_through_a_link(tmp_path):
    """-o at a (dangling) symbolic link: refused, nothing written where it points (path.write_text
    followed it, dangling or not, without --force), as for every other output."""
    out, victim = tmp_path / "retimed.yaml", tmp_path / "elsewhere" / "victim.yaml"
    victim.parent.mkdir()
    out.symlink_to(victim)
    for force in ((), ("--force",)):
        result = command("check", "scenarios/unflyable.yaml", "--retime", "uniform", "-o", out, *force)
        assert result.returncode == 2 and "Traceback" not in result.stderr, result.stderr
        assert not victim.exists() and out.is_symlink()
