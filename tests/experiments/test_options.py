"""Controller options beyond the paper (issue 6): lag compensation, finite horizon, hover
baseline, the Lyapunov margin in the summary, and `planquad compare`."""

import subprocess
import sys

import numpy as np
import pytest

from conftest import NOMINAL, PAPER_WEIGHTS, REPO
from planquad.experiments.compare import CONTROLLERS, compare, variant
from planquad.controllers.schedule import ConstantGain
from planquad.reference.inversion import input_rate_from_flat
from planquad.controllers.finite_horizon import FiniteHorizonGains
from planquad.reference.inversion import reference_from_flat
from planquad.sim.plant import default_vehicle
from planquad.logs.reader import read_log
from planquad.experiments.assemble import law_for
from planquad.experiments.run import run_loaded
from planquad.scenario.loader import parse_scenario
from planquad.reference.shapes import Circle, FigureEight
from planquad.reference.waypoints import RestToRest

LAG_COMPENSATED_TOL = 1e-6   # m over 20 s, lag present, no other uncertainty, feedforward only


def scenario(text):
    return parse_scenario(text, source="s.yaml", defaults=default_vehicle())


@pytest.mark.parametrize("trajectory", [Circle(), FigureEight(), RestToRest((0, 0), (1, 0.5), 6.0)],
                         ids=repr)
def test_complex_step_feedforward_rate_matches_central_differences(trajectory):
    t, h = np.linspace(0.25, 9.25, 19), 1e-5   # off the rest-to-rest end, where derivative 6 jumps
    rate = input_rate_from_flat(trajectory.flat(t, 5), NOMINAL)
    fd = (reference_from_flat(trajectory.flat(t + h, 4), NOMINAL)[1]
          - reference_from_flat(trajectory.flat(t - h, 4), NOMINAL)[1]) / (2 * h)
    assert np.abs(rate - fd).max() < 1e-8 * max(1.0, np.abs(rate).max())


def _lag_run(tmp_path, compensate: bool):
    s = scenario(f"duration: 20.0\nplant: {{actuator: {{time_constant: 0.001, gain: 0.995}}}}\n"
                 f"controller: {{feedback: none, lag_compensation: {str(compensate).lower()}}}\n"
                 f"abort: {{position_error: 1000}}\n")
    return run_loaded(s, log_path=tmp_path / f"lag-{compensate}.mcap").summary["error"]["max_position_error"]


def test_lag_compensation_restores_perfect_tracking(tmp_path):
    with_compensation = _lag_run(tmp_path, True)
    without = _lag_run(tmp_path, False)
    assert with_compensation <= LAG_COMPENSATED_TOL
    assert without > 0.5          # measured 0.98 m: the 0.5 % DC-gain loss integrates up


def test_lag_compensation_needs_a_lag_to_invert():
    with pytest.raises(Exception, match="lag_compensation"):
        scenario("controller: {lag_compensation: true}\n")


def test_finite_horizon_and_hover_gains_are_wired():
    fh = law_for(scenario("duration: 4.0\nplant: {mass: 0.5}\ncontroller: {gain: finite_horizon, Qf: are}\n"))
    assert isinstance(fh.gains, FiniteHorizonGains) and fh.gains.tf == 4.0
    hover = law_for(scenario("controller: {feedforward: hover, gain: hover, Q: [10, 10, 10, 10, 10, 10], R: [1, 1]}\n"))
    import control

    A = np.zeros((6, 6))
    A[0, 1] = A[2, 3] = A[4, 5] = 1.0
    A[1, 4] = 1.0                       # d Xddot / d theta = F/m at hover = g
    B = np.zeros((6, 2))
    B[3, 0] = B[5, 1] = 1.0
    K, _, _ = control.lqr(A, B, PAPER_WEIGHTS.Q_matrix, PAPER_WEIGHTS.R_matrix)
    assert isinstance(hover.gains, ConstantGain)
    np.testing.assert_allclose(hover.gains.K, K, atol=1e-9)
    _, x_ref, u_ff = hover.reference(np.array([1.0, 2.0]))
    assert (x_ref[:, 4:] == 0).all() and (u_ff == [[1.0, 0.0]] * 2).all()


def test_summary_reports_the_lyapunov_margin_minimum(tmp_path):
    from planquad.controllers.margin import kappa_along

    s = scenario("duration: 2.0\nplant: {mass: 0.5, inertia: 1.7}\n")
    summary = run_loaded(s, log_path=tmp_path / "m.mcap").summary
    t = np.arange(0.0, 2.0 + 1e-12, 0.1)
    kappa = kappa_along(s.trajectory, s.model, s.weights, t)
    assert summary["lyapunov_margin"]["kappa_plus_min"] == pytest.approx(kappa.min(), rel=1e-12)
    assert summary["lyapunov_margin"]["at"] == pytest.approx(t[kappa.argmin()])


def test_compare_table_agrees_with_individual_runs(tmp_path):
    s = scenario("name: short\nduration: 2.0\nplant: {mass: 0.5, gravity: 1.05, inertia: 1.7, arm: 1.01, "
                 "actuator: {time_constant: 0.001, gain: 0.995}}\n")
    names = list(CONTROLLERS)
    results = compare(s, names, tmp_path / "cmp")
    for name, result in results:
        alone = run_loaded(variant(s, name), log_path=tmp_path / f"{name}.mcap").summary
        assert alone["error"] == result.summary["error"]
        assert read_log(result.log_path).summary["error"] == alone["error"]
    paper = dict(results)["paper"].summary["error"]["max_position_error"]
    hover = dict(results)["hover_lqr"].summary["error"]["max_position_error"]
    assert paper < hover


def test_compare_command_prints_one_table(tmp_path):
    (tmp_path / "s.yaml").write_text("name: short\nduration: 1.0\nplant: {mass: 0.5}\n")
    result = subprocess.run([sys.executable, "-m", "planquad.cli", "compare", str(tmp_path / "s.yaml"),
                             "--controllers", "paper,ff_only", "-o", str(tmp_path / "cmp")], cwd=REPO,
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert "paper" in result.stdout and "ff_only" in result.stdout and "min k+" in result.stdout
    assert (tmp_path / "cmp" / "figures" / "fig5_tracking_error.png").exists()
    bad = subprocess.run([sys.executable, "-m", "planquad.cli", "compare", str(tmp_path / "s.yaml"),
                          "--controllers", "paper,magic", "-o", str(tmp_path / "cmp2")], cwd=REPO,
                         capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and "magic" in bad.stderr and "Traceback" not in bad.stderr


def test_compare_says_when_the_reference_fails_the_pre_flight_check(tmp_path):
    """compare flies every controller past the check (run needs --force for that): its table
    now says so, where before it read like a flyable reference's. `mpc` is in --help's list."""
    (tmp_path / "s.yaml").write_text("name: limited\nduration: 0.2\nplant: {mass: 0.5, actuator: {thrust_max: 0.3}}\n")
    result = subprocess.run([sys.executable, "-m", "planquad.cli", "compare", str(tmp_path / "s.yaml"),
                             "--controllers", "paper,mpc", "-o", str(tmp_path / "cmp")], cwd=REPO,
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert ("warning: every controller flew past the pre-flight check, which refuses this reference: reference "
            "not flyable at t = 0.0000 s: rotor 1 feedforward thrust in N (above thrust_max = 0.3)") in result.stdout
    flyable = subprocess.run([sys.executable, "-m", "planquad.cli", "compare", str(tmp_path / "s.yaml"),
                              "--set", "plant.actuator.thrust_max=2", "--controllers", "paper",
                              "-o", str(tmp_path / "cmp2")], cwd=REPO, capture_output=True, text=True, timeout=120)
    assert flyable.returncode == 0 and "pre-flight" not in flyable.stdout
    usage = subprocess.run([sys.executable, "-m", "planquad.cli", "compare", "--help"], cwd=REPO,
                           capture_output=True, text=True, timeout=60)
    assert "adaptive, mpc;" in " ".join(usage.stdout.split())


INTEGRAL_IMPROVEMENT = 10.0   # integral action's RMS over the last half, against the paper's law


def _rms_last_half(path):
    steps = read_log(path).steps
    e = (steps.x - steps.x_ref)[len(steps) // 2:][:, [0, 2]]
    return float(np.sqrt((e ** 2).sum(axis=1).mean()))


def test_integral_action_cuts_case_b_error_tenfold(tmp_path):
    case_b = (REPO / "scenarios" / "case_b.yaml").read_text()
    paper = run_loaded(parse_scenario(case_b, source="b", defaults=default_vehicle()),
                       log_path=tmp_path / "paper.mcap")
    lqi = run_loaded(parse_scenario(case_b.replace("  feedback: lqr", "  feedback: lqr\n  integral: true"),
                                    source="b", defaults=default_vehicle()), log_path=tmp_path / "lqi.mcap")
    assert paper.outcome.status == lqi.outcome.status == "completed"
    rms_paper, rms_lqi = _rms_last_half(tmp_path / "paper.mcap"), _rms_last_half(tmp_path / "lqi.mcap")
    assert 0.13 < rms_paper < 0.17          # the paper's standing error, ~0.15 m
    assert rms_lqi * INTEGRAL_IMPROVEMENT < rms_paper


def test_integral_action_native_equals_python_and_stays_bounded_when_saturating(tmp_path):
    from planquad.experiments.assemble import plant_for
    from planquad.sim.continuous import simulate
    from planquad.sim.records import StepBlock

    s = scenario("duration: 3.0\nplant: {mass: 0.5, gravity: 1.05, inertia: 1.7, arm: 1.01, actuator: "
                 "{time_constant: 0.001, gain: 0.995, thrust_max: 0.45}}\ncontroller: {integral: true}\n")
    plant, law = plant_for(s), law_for(s)
    assert len(plant.index.controller) == 2 and law.gains(np.array([0.0])).shape == (1, 2, 8)
    x0 = law.reference(np.array([0.0]))[1][0]
    runs = {}
    for native in (True, False):
        blocks = []
        outcome = simulate(plant, law, n_steps=s.n_steps, x0=x0, max_position_error=10.0,
                           sink=blocks.append, native=native)
        runs[native] = (outcome, StepBlock.concat(blocks))
    (out_n, native), (out_p, python) = runs[True], runs[False]
    assert out_n.status == out_p.status == "completed" and (out_n.law, out_p.law) == ("native", "python")
    np.testing.assert_array_equal(native.x, python.x)      # one law, two languages: bit for bit
    np.testing.assert_array_equal(native.thrust_cmd, python.thrust_cmd)
    assert native.saturated.any() and native.thrust.max() <= 0.995 * 0.45 + 1e-15
    assert np.hypot(*(native.x - native.x_ref)[:, [0, 2]].T).max() < 1.0


def test_kappa_plus_is_logged_per_step_and_matches_the_direct_computation(tmp_path):
    from planquad.controllers.margin import kappa_along, met_perturbation

    s = scenario("duration: 2.0\nplant: {mass: 0.5, gravity: 1.05, inertia: 1.7, arm: 1.01}\n"
                 "controller: {Q: [10, 10, 10, 10, 10, 10], R: [1, 1]}\n")
    run_loaded(s, log_path=tmp_path / "k.mcap")
    steps = read_log(tmp_path / "k.mcap").steps
    knots = np.arange(0, 2000, 100)            # every gain knot (0.1 s) is a step
    np.testing.assert_allclose(steps.kappa_plus[knots],
                               kappa_along(s.trajectory, s.model, s.weights, steps.t[knots]), rtol=1e-12)
    # The run meets far more than the bound certifies: eq. (40) says nothing for Case B.
    met = met_perturbation(steps.t, steps.x, steps.x_ref, steps.u, steps.u_ff, s.model)
    assert np.nanmedian(met[500:]) > 10 * steps.kappa_plus.max()
    ff = scenario("duration: 1.0\ncontroller: {feedback: none}\n")
    run_loaded(ff, log_path=tmp_path / "ff.mcap")
    assert np.isnan(read_log(tmp_path / "ff.mcap").steps.kappa_plus).all()


def test_adaptation_native_equals_python_and_cuts_the_error(tmp_path):
    from planquad.sim.records import StepBlock
    from planquad.experiments.assemble import plant_for
    from planquad.sim.continuous import simulate

    case_b = (REPO / "scenarios" / "case_b.yaml").read_text()
    s = parse_scenario(case_b.replace("  feedback: lqr", "  feedback: lqr\n  adaptation: true")
                       .replace("duration: 20.0", "duration: 4.0"), source="b", defaults=default_vehicle())
    plant, law = plant_for(s), law_for(s)
    assert law.state_names == ("adapt_rho", "adapt_dg", "adapt_sigma") and len(plant.index.controller) == 3
    x0 = law.reference(np.array([0.0]))[1][0]
    runs = {}
    for native in (True, False):
        blocks = []
        simulate(plant, law, n_steps=s.n_steps, x0=x0, max_position_error=10.0, sink=blocks.append,
                 native=native)
        runs[native] = StepBlock.concat(blocks)
    np.testing.assert_array_equal(runs[True].x, runs[False].x)
    full = parse_scenario(case_b.replace("  feedback: lqr", "  feedback: lqr\n  adaptation: true"),
                          source="b", defaults=default_vehicle())
    run_loaded(full, log_path=tmp_path / "a.mcap")
    assert _rms_last_half(tmp_path / "a.mcap") < 0.01   # measured 0.0040 m against the paper's 0.151 m


ADAPTIVE_TOL = 1e-3   # m, RMS position error over the last half of Case B with adaptation


@pytest.mark.parametrize("thrust_max", [None, 0.45])
def test_adaptation_tuned_for_case_b_tracks_within_1e_3_and_stays_bounded_saturating(tmp_path, thrust_max):
    text = (REPO / "scenarios" / "case_b_adaptive.yaml").read_text()
    if thrust_max:
        text = text.replace("gain: 0.995}", f"gain: 0.995, thrust_max: {thrust_max}}}")
    s = parse_scenario(text, source="b", defaults=default_vehicle())
    result = run_loaded(s, log_path=tmp_path / "a.mcap", fly_unflyable=True)
    assert result.outcome.status == "completed"
    assert _rms_last_half(tmp_path / "a.mcap") <= ADAPTIVE_TOL       # measured 6.4e-4 / 6.5e-4 m
    if thrust_max:
        assert result.summary["error"]["saturated_steps"] > 0
