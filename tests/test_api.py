"""The public API and the controller seam, as a researcher uses them (only `import planquad`)."""

import re
import subprocess
import sys

import numpy as np
import pytest

import planquad
from conftest import REPO
from examples.cascaded import Cascaded
from examples.lqi import LQI

CASE_B = REPO / "scenarios" / "case_b.yaml"


@pytest.fixture(scope="module")
def short_b():
    return planquad.load_scenario(CASE_B).replace(duration=3.0)


def test_import_planquad_loads_nothing_heavy_and_no_user_code():
    code = ("import sys, planquad; heavy = [m for m in ('mujoco', 'numpy', 'scipy', 'yaml', 'examples') "
            "if m in sys.modules]; print(heavy); sys.exit(bool(heavy))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO)
    assert done.returncode == 0, done.stdout
    assert set(planquad.__all__) <= set(dir(planquad))
    for name in planquad.__all__:                 # every public name resolves
        assert getattr(planquad, name) is not None, name


def test_scenario_round_trip_and_overrides(short_b):
    again = planquad.parse_scenario(short_b.to_yaml(), base_dir=REPO / "scenarios")
    assert again == short_b
    v = short_b.with_overrides({"plant.mass": 0.6, "controller.Q[0]": 20})
    assert (v.plant.mass, v.weights.Q[0], v.weights.Q[1]) == (0.6, 20.0, 10.0)
    assert planquad.parse_scenario(v.to_yaml(), base_dir=REPO / "scenarios") == v != short_b
    with pytest.raises(planquad.ScenarioError, match="plant.mass: expected a number > 0"):
        short_b.with_overrides({"plant.mass": 0})


def test_fly_gives_every_logged_field_as_arrays_without_a_file(short_b, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)                  # nothing may be written here
    result = planquad.fly(short_b)
    assert result.log_path is None and not list(tmp_path.iterdir())
    assert result.steps.x.shape == (3000, 6) and result.steps.u.shape == (3000, 2)
    assert isinstance(result.summary, planquad.RunSummary) and result.summary.outcome == "completed"
    e = np.hypot(*(result.steps.x - result.steps.x_ref)[:, [0, 2]].T)
    assert result.summary.error.max_position_error == e.max()
    frame = result.to_frame()
    assert len(frame) == 3000 and {"t", "X", "Z_ref", "thrust_cmd1", "kappa_plus"} <= set(frame.columns)
    assert planquad.check(short_b).flyable


def test_a_logged_run_is_the_same_run_and_reads_back(short_b, tmp_path):
    kept = planquad.fly(short_b, log=tmp_path / "b.mcap")
    log = planquad.read_log(tmp_path / "b.mcap")
    np.testing.assert_array_equal(log.steps.x, kept.steps.x)
    assert planquad.replay(tmp_path / "b.mcap").verified is True


def test_a_users_nonlinear_controller_flies_logs_its_signals_and_replays_bit_for_bit(short_b, tmp_path):
    result = planquad.fly(short_b, Cascaded(short_b), log=tmp_path / "c.mcap")
    assert result.summary.outcome == "completed" and result.summary.law == "python"
    assert result.summary.error.max_position_error < 0.2
    ident = result.summary.controller
    assert ident["factory"] == "examples.cascaded:Cascaded" and ident["params"]["kp"] == 4.0
    assert len(ident["source_sha256"]) == 64
    log = planquad.read_log(tmp_path / "c.mcap")
    assert log.signal_names == ("theta_desired", "thrust_total")
    np.testing.assert_array_equal(log.signal("thrust_total"), result.signal("thrust_total"))
    with pytest.raises(planquad.UntrustedCode, match="names code: module 'examples.cascaded'"):
        planquad.replay(tmp_path / "c.mcap")          # the log names the module: replay asks consent
    report = planquad.replay(tmp_path / "c.mcap", trust="examples.cascaded")
    assert report.verified is True, report.message


def test_a_controllers_own_states_are_integrated_by_mujoco(short_b):
    """LQI's integrals are MuJoCo states: their logged values are the integrals of the logged
    errors (trapezoid rule against RK4, to the step's second order)."""
    result = planquad.fly(short_b, LQI(short_b))
    steps = result.steps
    integral = np.concatenate([[0.0], np.cumsum(0.5 * (steps.x[1:, 0] - steps.x_ref[1:, 0]
                                                         + steps.x[:-1, 0] - steps.x_ref[:-1, 0]) * 1e-3)])
    np.testing.assert_allclose(result.signal("integral_e_x"), integral, rtol=0, atol=1e-7)


def test_compare_puts_a_users_controller_beside_the_presets(short_b, tmp_path):
    comparison = planquad.compare(short_b, {"paper": "paper", "integral": "integral",
                                            "cascaded": "examples.cascaded:make", "lqi": LQI(short_b)},
                                  out_dir=tmp_path)
    assert list(comparison.results) == ["paper", "integral", "cascaded", "lqi"]
    assert "lqi" in comparison.table() and len(comparison.to_frame()) == 4
    for name in comparison.results:
        report = planquad.replay(tmp_path / f"{short_b.name}-{name}.mcap", trust="examples")
        assert report.verified is True, name


def test_a_vectorised_user_controller_sweeps_and_its_rows_match_single_runs(short_b):
    spec = {"samples": 6, "seed": 1, "vary": {"plant.mass": {"uniform": [0.4, 0.7]}}}
    swept = planquad.sweep(short_b, spec, controller=LQI(short_b))
    frame = swept.to_frame()
    assert (frame["status"] == "ok").all()
    for k in (0, 5):
        alone = short_b.with_overrides({"plant.mass": float(frame["plant.mass"][k]),
                                        "controller.sampling": "step"})
        single = planquad.fly(alone, LQI(alone))
        # A user's numpy code is not held to the last bit across batch sizes: (S, 6) @ (6, 2)
        # and (1, 6) @ (6, 2) take different BLAS kernels (docs/api.md, "What is bit for bit").
        assert single.summary.error.rms_position_error == pytest.approx(frame["rms_position_error"][k],
                                                                       rel=1e-12)


def test_sweeps_vary_the_reference_the_start_and_the_weights(short_b):
    spec = {"grid": {"trajectory.period": [10.0, 14.0], "initial_state[0]": [1.0, 1.05]}}
    s = short_b.with_overrides({"initial_state": [1.0, 0.0, 0.0, 0.5, 0.0, 0.0]})
    table = planquad.sweep(s, spec).columns
    assert list(table["trajectory.period"]) == [10.0, 10.0, 14.0, 14.0]
    assert len(set(table["rms_position_error"].tolist())) == 4      # four different flights
    weights = planquad.sweep(short_b, {"grid": {"controller.Q[0]": [1.0, 100.0]}}).columns
    assert weights["rms_X"][1] < weights["rms_X"][0]                 # a heavier X weight tracks X better


class _Broken:
    def __init__(self, fault):
        self.fault, self.calls = fault, 0

    def __call__(self, t, x, z, reference):
        self.calls += 1
        if t < 0.5:
            return np.full((len(x), 2), 0.5 * reference.u_ff[0])
        if self.fault == "shape":
            return np.zeros((len(x), 3))
        if self.fault == "nan":
            return np.full((len(x), 2), np.nan)
        raise RuntimeError("sensor timeout")


@pytest.mark.parametrize("fault, message", [
    ("shape", r"returned thrust of shape \(1, 3\), expected \(1, 2\)"),
    ("nan", "returned a non-finite thrust"),
    ("raise", "raised RuntimeError: sensor timeout"),
])
def test_a_failing_controller_is_one_line_naming_it_the_time_and_the_step(short_b, tmp_path, fault, message):
    result = planquad.fly(short_b, _Broken(fault), log=tmp_path / "x.mcap")
    assert result.outcome.status == "failed" and re.search(message, result.outcome.reason)
    assert "_Broken at t = 0.5" in result.outcome.reason and "(step 500)" in result.outcome.reason
    with pytest.raises(planquad.ControllerError, match=message) as error:
        result.raise_for_outcome()
    assert str(tmp_path / "x.mcap") in str(error.value) and error.value.exit_code == 1
    # The log is finished: every step before the failure, and a summary saying where and why.
    log = planquad.read_log(tmp_path / "x.mcap")
    assert len(log.steps) == result.outcome.steps == 499 and len(result.steps) == 499
    assert log.summary["outcome"] == "failed" and log.summary["reason"] == result.outcome.reason
    assert log.summary["steps"] == 499


def _planquad(*args, cwd=REPO):
    return subprocess.run([sys.executable, "-m", "planquad.cli", *map(str, args)], cwd=cwd,
                          capture_output=True, text=True, timeout=300)


def test_yaml_names_a_controller_by_factory_and_replay_needs_its_module(tmp_path):
    scenario = tmp_path / "c.yaml"
    scenario.write_text("duration: 1.0\nplant: {mass: 0.5}\n"
                        "controller: {type: python, factory: 'examples.lqi:make', params: {q_integral: 200}}\n")
    run = _planquad("run", scenario, "--log", tmp_path / "c.mcap", "--trust", "examples.lqi")
    assert run.returncode == 0, run.stderr
    assert _planquad("replay", tmp_path / "c.mcap", "--verify", "--trust", "examples").returncode == 0
    # From a folder where `examples` is not importable: one line, exit 2.
    elsewhere = _planquad("replay", tmp_path / "c.mcap", "--verify", "--trust-code", cwd=tmp_path)
    assert elsewhere.returncode == 2 and "Traceback" not in elsewhere.stderr
    (line,) = elsewhere.stderr.strip().splitlines()
    assert "controller.factory: cannot import 'examples.lqi'" in line and "make it importable" in line


@pytest.mark.parametrize("factory, message", [
    ("no_such_package.laws:make", "cannot import 'no_such_package.laws'"),
    ("examples.lqi:nothing", "'examples.lqi' has no 'nothing'"),
    ("not a path", "expected a factory 'package.module:name'"),
])
def test_a_bad_factory_is_one_line_and_exit_2(tmp_path, factory, message):
    scenario = tmp_path / "c.yaml"
    scenario.write_text(f"duration: 1.0\ncontroller: {{type: python, factory: '{factory}'}}\n")
    run = _planquad("run", scenario, "--log", tmp_path / "c.mcap", "--trust-code")
    assert run.returncode == 2 and "Traceback" not in run.stderr, run.stderr
    (line,) = run.stderr.strip().splitlines()
    assert message in line


def test_a_trajectory_by_factory_flies_through_check_run_and_replay(tmp_path):
    (tmp_path / "my_refs.py").write_text(
        "import numpy as np\n"
        "import planquad\n"
        "class Line:\n"
        "    smoothness = float('inf')\n"
        "    def __init__(self, speed):\n"
        "        self.speed = speed\n"
        "    def __eq__(self, other):\n"
        "        return isinstance(other, Line) and other.speed == self.speed\n"
        "    def flat(self, t, order=4):\n"
        "        t = np.asarray(t, dtype=float)\n"
        "        out = np.zeros(t.shape + (2, order + 1))\n"
        "        out[..., 0, 0] = self.speed * t\n"
        "        if order >= 1:\n"
        "            out[..., 0, 1] = self.speed\n"
        "        return out\n"
        "@planquad.factory\n"
        "def make(speed=0.5):\n"
        "    return Line(speed)\n")
    scenario = tmp_path / "line.yaml"
    scenario.write_text("duration: 1.0\ntrajectory: {type: python, factory: 'my_refs:make', params: {speed: 0.3}}\n")
    assert _planquad("check", scenario, "--trust", "my_refs", cwd=tmp_path).returncode == 0
    assert _planquad("run", scenario, "--log", "line.mcap", "--trust", "my_refs",
                     cwd=tmp_path).returncode == 0
    assert _planquad("replay", "line.mcap", "--verify", "--trust", "my_refs", cwd=tmp_path).returncode == 0
    log = planquad.read_log(tmp_path / "line.mcap")
    np.testing.assert_allclose(log.steps.x_ref[:, 0], 0.3 * log.steps.t, rtol=0, atol=1e-15)


def test_the_compare_command_flies_a_factory_beside_the_presets_and_its_logs_verify(tmp_path):
    scenario = tmp_path / "b.yaml"
    scenario.write_text((CASE_B).read_text().replace("duration: 20.0", "duration: 2.0"))
    done = _planquad("compare", scenario, "-o", tmp_path / "cmp", "--controllers",
                     "paper,integral,examples.cascaded:make")
    assert done.returncode == 0, done.stderr
    assert "examples.cascaded:make" in done.stdout
    for name in ("paper", "integral", "examples.cascaded-make"):
        done = _planquad("replay", tmp_path / "cmp" / f"case_b-{name}.mcap", "--verify",
                         "--trust", "examples.cascaded")
        assert done.returncode == 0, done.stderr


def test_a_scenario_changed_behind_its_texts_back_is_refused_not_misdescribed(short_b):
    import dataclasses

    changed = dataclasses.replace(short_b, duration=1.0)      # the text still says 3.0 s
    with pytest.raises(planquad.ScenarioError, match="no longer match its text.*scenario.replace"):
        planquad.fly(changed)
    assert planquad.fly(short_b.replace(duration=1.0)).steps.t.shape == (1000,)


def test_compare_refuses_controller_names_that_would_name_a_log_outside_its_folder(tmp_path):
    # {name: choice}: the log was out_dir / f"{scenario}-{name}.mcap", so 'x/../../y' reached outside
    import planquad

    scenario = planquad.parse_scenario("name: s\nduration: 0.01\ntrajectory: {type: circle}\n")
    for name in ("x/../../escaped", "..", "a\\b", "n\0ul"):
        with pytest.raises(planquad.errors.ScenarioError, match="expected a plain name"):
            planquad.compare(scenario, {name: "paper"}, out_dir=tmp_path / "inner")
    assert not list(tmp_path.rglob("*.mcap"))
