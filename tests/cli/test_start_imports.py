"""`planquad run` imports only what the scenario flies (issue 25, item 3: start-up): the
waypoint, re-timing and CSV references' module (numpy.polynomial with it), a user's law and
the aerodynamics load with the scenarios that use them, not at every run's start; those
scenarios still get them."""

import subprocess
import sys

import numpy as np

from conftest import REPO

# Modules a circle without aerodynamics, flown by the built-in law, never needs.
LAZY = ("planquad.reference.retime", "planquad.reference.waypoints", "numpy.polynomial",
        "planquad.sim.sampled", "planquad.avionics.flight_computer", "planquad.scenario.sweep_spec",
        "planquad.controllers.mpc_options",
        "planquad.controllers.python_law", "planquad.sim.air", "planquad.sim.aero",
        "planquad.scenario.wind_sources", "planquad.sim.gusts", "mcap.records",
        "planquad.sim.turbulence", "scipy.signal")


def _loaded_after_run(tmp_path, scenario: str) -> set[str]:
    """Which of LAZY a `planquad run` of `scenario` (through console(), as the script runs it)
    had imported when it ended (an atexit handler: it runs before console()'s os._exit);
    --force: flown whatever its margins (the modules are the question here)."""
    (tmp_path / "s.yaml").write_text(scenario)
    code = ("import atexit, sys\n"
            f"atexit.register(lambda: print('LOADED', sorted(m for m in {LAZY!r} if m in sys.modules)))\n"
            f"sys.argv = ['planquad', 'run', {str(tmp_path / 's.yaml')!r}, '--log', {str(tmp_path / 's.mcap')!r},"
            " '--force']\n"
            "from planquad.cli.app import console\nconsole()\n")
    result = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    line = next(x for x in result.stdout.splitlines() if x.startswith("LOADED "))
    return set(eval(line.removeprefix("LOADED ")))   # a list of str literals printed above


def test_a_circle_run_loads_none_of_the_modules_it_does_not_fly(tmp_path):
    assert _loaded_after_run(tmp_path, "name: c\nduration: 0.2\ntrajectory: {type: circle}\n") == set()


def test_a_waypoint_run_with_aerodynamics_loads_what_it_flies(tmp_path):
    loaded = _loaded_after_run(tmp_path, (
        "name: w\nduration: 0.2\n"
        "trajectory: {type: waypoints, points: [[0, 0], [1, 0.5]], times: [0, 20], hold_end: true}\n"
        "aerodynamics: {preset: half_kg}\nwind: {mean: [1.0, 0.0]}\n"))
    assert {"planquad.reference.waypoints", "planquad.sim.air", "planquad.sim.aero",
            "planquad.scenario.wind_sources"} <= loaded


def test_a_sampled_run_with_a_flight_computer_and_a_sweep_block_loads_what_it_flies(tmp_path):
    loaded = _loaded_after_run(tmp_path, (
        "name: s\nduration: 0.2\ntrajectory: {type: circle}\n"
        "controller: {sampling: step, rate: 100}\n"
        "sweep: {samples: 2, vary: {plant.mass: {uniform: [0.9, 1.1]}}}\n"))
    assert {"planquad.sim.sampled", "planquad.avionics.flight_computer", "planquad.scenario.sweep_spec"} <= loaded


def test_a_run_with_dryden_turbulence_loads_it_and_flies_it_as_a_force(tmp_path):
    loaded = _loaded_after_run(tmp_path, "name: d\nduration: 0.2\ntrajectory: {type: circle}\n"
                                         "disturbances: [{type: dryden, intensity: [0.2, 0.1], seed: 1}]\n")
    assert "planquad.sim.turbulence" in loaded
    from planquad.scenario.loader import load_resolved
    from planquad.sim import disturbances
    from planquad.sim.turbulence import Dryden

    assert disturbances.FORCES == (disturbances.Wind, disturbances.Gust, disturbances.RandomForce,
                                   disturbances.WhiteForce, Dryden)
    scenario = load_resolved(tmp_path / "s.yaml")      # the file the run flew
    dryden, = scenario.disturbances.items
    assert isinstance(dryden, Dryden) and scenario.disturbances.has_force
    t = np.linspace(0.0, 0.2, 9)
    assert np.array_equal(scenario.disturbances.force(t), dryden.at(t)) and np.any(dryden.at(t) != 0)


def test_a_turbulent_run_filters_its_gusts_without_scipy_signal(tmp_path):
    """The turbulence filters' lfilter runs in C (planquad/sim/native/iir.c): a run with von Kármán
    wind and a Dryden force no longer imports scipy.signal (0.6-1.7 s of its first block here)."""
    import pytest

    from planquad.sim.native import iir

    if iir.not_native_because() is not None:
        pytest.skip(f"no native IIR (turbulence filters on scipy.signal): {iir.not_native_because()}")
    loaded = _loaded_after_run(tmp_path, (
        "name: t\nduration: 0.2\ntrajectory: {type: circle}\naerodynamics: {preset: half_kg}\n"
        "wind: {turbulence: {model: von_karman, severity: light, altitude: 2.0, airspeed: 5.0, seed: 3}}\n"
        "disturbances: [{type: dryden, intensity: [0.2, 0.1], seed: 1}]\n"))
    assert "planquad.sim.turbulence" in loaded and "scipy.signal" not in loaded


def test_an_mpc_run_loads_its_options_and_logs_its_summary_section(tmp_path):
    loaded = _loaded_after_run(tmp_path, "name: m\nduration: 0.2\ntrajectory: {type: circle}\n"
                                         "controller: {feedback: mpc, horizon: 10, rate: 100}\n")
    assert "planquad.controllers.mpc_options" in loaded
    from planquad.logs.reader import read_log

    summary = read_log(tmp_path / "s.mcap").summary
    assert summary["mpc"]["horizon"] == 10 and summary["mpc"]["solves"] == 20


def test_a_loaded_scenario_is_held_to_its_text_without_reading_it_again(monkeypatch):
    """require_described (every run) takes the document the loader just read from the same text;
    another text is read anew, and a scenario changed behind its text is still refused."""
    import dataclasses

    import pytest

    from planquad.errors import ScenarioError
    from planquad.scenario import loader, overrides, yaml_lines

    reads = []
    real = yaml_lines._load_yaml
    monkeypatch.setattr(yaml_lines, "_load_yaml", lambda text, source: reads.append(text) or real(text, source))
    monkeypatch.setattr(loader, "_load_yaml", yaml_lines._load_yaml)
    overrides._document.cache_clear()
    scenario = loader.load_resolved(REPO / "scenarios/case_b.yaml")
    overrides.require_described(scenario)
    assert len(reads) == 1
    other = loader.load_resolved(REPO / "scenarios/case_a.yaml")
    assert yaml_lines.shared_read(scenario.text) == yaml_lines.read_yaml(scenario.text)
    assert yaml_lines.shared_read(other.text) is overrides._document(other.text)
    assert len(reads) == 4            # case_a's load; case_b's text read twice above, fresh each time
    with pytest.raises(ScenarioError, match="no longer match its text"):
        overrides.require_described(dataclasses.replace(scenario, duration=5.0))
