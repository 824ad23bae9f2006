"""What a first-time user met (issue 25's new-user pass): messages that name the field and the fix."""

import pytest

from planquad.cli import text
from planquad.errors import ScenarioError
from planquad.scenario.loader import parse_scenario as _parse
from planquad.vehicle.params import Vehicle


def parse_scenario(text: str):
    return _parse(text, source="x.yaml", defaults=Vehicle(mass=0.7, gravity=9.81, inertia=0.03, arm=0.2))


@pytest.mark.parametrize("word, field", [("mpc", "feedback"), ("lqr", "feedback"), ("finite_horizon", "gain"),
                                         ("drag_aware", "feedforward")])
def test_a_word_where_the_controller_block_goes_names_the_field_it_fits(word, field):
    with pytest.raises(ScenarioError) as error:
        parse_scenario(f"controller: {word}\n")
    message = str(error.value)
    assert "\n" not in message and message.startswith("x.yaml:1: controller: expected a mapping of: ")
    assert message.endswith(f"(a block, not a value: to set its field {field}, write controller: {{{field}: {word}}})")


def test_the_fix_it_names_is_a_scenario_that_loads():
    scenario = parse_scenario("controller: {feedback: mpc, rate: 100}\n")
    assert scenario.controller.mpc is not None and scenario.controller.rate == 100


@pytest.mark.parametrize("value", ["lqrr", "5", "[1, 2]"])
def test_a_value_no_field_takes_gets_no_hint(value):
    with pytest.raises(ScenarioError) as error:
        parse_scenario(f"controller: {value}\n")
    assert "a block, not a value" not in str(error.value)


class _Result:
    def __init__(self, summary):
        self.summary = summary


def _summary(saturated, kappa):
    error = {"X": {"rms": 0.1, "max_abs": 0.2}, "Z": {"rms": 0.3, "max_abs": 0.4}, "max_position_error": 9.9985,
             "peak_thrust": 2.9, "saturated_steps": saturated}
    return {"error": error, "lyapunov_margin": {"kappa_plus_min": kappa, "at": 1.0}, "outcome": "completed"}


def test_compare_table_keeps_saturated_steps_and_the_margin_apart():
    """6388 saturated steps and kappa+ -6.86e-17 once printed as `6388-6.86e-17` (case_b_mpc-like run)."""
    table = text.format_table([("paper", _Result(_summary(6388, -6.86e-17))),
                               ("big", _Result(_summary(999999, -1.25e-3)))])
    header, paper, big = table.splitlines()[1:4]
    assert paper.split()[-3:] == ["6388", "0", "completed"]       # 0 to rounding, as `run` says it
    assert big.split()[-3:] == ["999999", "-0.00125", "completed"]
    for line in (paper, big):   # the columns line up under the header
        assert line.index("completed") == header.index("outcome")


@pytest.mark.parametrize("text, field, what", [
    ("trajectory: {type: csv, file: lap.csv}\n", "trajectory.file", "waypoint CSV file"),
    ("aerodynamics: {preset: half_kg}\nwind: {series: {file: lap.csv}}\n", "wind.series.file", "wind series file"),
    ("duration: 1.0\nmodel_file: lap.xml\n", "model_file", "model file"),
])
def test_a_missing_file_names_its_field_line_and_the_path_sought(tmp_path, capsys, text, field, what):
    """A typo in a file name once gave the reader's `[Errno 2] No such file or directory`, no field."""
    from planquad.cli.app import main

    scenario = tmp_path / "s.yaml"
    scenario.write_text(text)
    assert main(["run", str(scenario), "--log", str(tmp_path / "s.mcap")]) == 2
    err = capsys.readouterr().err.strip()
    line = text.count("\n", 0, text.index("file")) + 1
    name = "lap.xml" if what == "model file" else "lap.csv"
    assert err == (f"planquad: error: {scenario}:{line}: {field}: no such {what}: {tmp_path / name} "
                   f"(a scenario names its files relative to its own folder)")
    assert not (tmp_path / "s.mcap").exists()


def test_the_sweep_table_says_what_success_means():
    """It said `success: see summary.json`; the definition is one short sentence: print it."""
    meaning = "completed the scenario's duration without a non-finite state"
    table = text.format_sweep({"scenario": "s", "samples": 10, "flown": 10, "success_rate": 0.9,
                               "success": meaning}, 1.5, ["a.csv"])
    assert f"90.0% (9 of 10; success: {meaning})" in table
    assert "see summary.json" in text.format_sweep({"scenario": "s", "samples": 1, "success_rate": 1.0}, 1.0, [])


@pytest.mark.parametrize("words", [["--set", "plant.mass", "1.2"], ["--set", "plant.mass", "--force"]])
def test_set_with_its_value_as_a_separate_word_names_the_fix(tmp_path, capsys, words):
    """`--set plant.mass 1.2` once gave argparse's `unrecognized arguments: 1.2`, no fix."""
    from planquad.cli.app import main

    assert main(["run", "scenarios/case_b.yaml", "--log", str(tmp_path / "x.mcap"), *words]) == 2
    err = capsys.readouterr().err.strip()
    assert err == ("planquad: error: --set 'plant.mass': expected PATH=VALUE in one word, "
                   "e.g. --set plant.mass=1.2")
    assert not (tmp_path / "x.mcap").exists()


def test_check_names_the_units_of_the_nominal_model(tmp_path):
    """`nominal model m = 1, g = 1, J = 1, l = 1` gave four numbers without units."""
    import planquad

    scenario = parse_scenario("duration: 2.0\nmodel: {mass: 0.5, gravity: 9.81, inertia: 0.01, arm: 0.2}\n")
    first = text.format_report(scenario, planquad.check(scenario)).splitlines()[0]
    assert first.endswith("(2 s, nominal model m = 0.5 kg, g = 9.81 m/s^2, J = 0.01 kg m^2, l = 0.2 m)")


def test_an_mpc_run_says_why_it_counts_no_saturated_step():
    """The MPC at its rotor limit for seconds printed `steps with a saturated rotor: 0` and nothing more."""
    from planquad.cli.text import format_summary as format_run

    def line(feedback, saturated):
        summary = _summary(saturated, 0.5) | {"scenario": "s", "steps": 10, "simulated_time": 0.01,
                                              "timestep": 0.001, "integrator": "RK4", "feedback": feedback,
                                              "wall_time": 0.1, "real_time_factor": 0.1}
        for axis in ("X", "Z", "theta"):
            summary["error"].setdefault(axis, {}).update({"unit": "m", "final": 0.0})
        summary["error"]["theta"].update({"rms": 0.0, "max_abs": 0.0})
        run = type("Run", (), {"summary": summary, "log_path": "x.mcap"})()
        return next(row for row in format_run(run).splitlines() if "saturated rotor" in row)

    assert line("mpc", 0).endswith("steps with a saturated rotor: 0 (the MPC never commands past the rotor "
                                   "limits, it rides them, so none count; docs/controllers.md, \"MPC\")")
    assert line("lqr", 0).endswith("steps with a saturated rotor: 0")


@pytest.mark.parametrize("rate", [300, 333.333, 70])
def test_the_rates_a_refused_rate_suggests_are_rates_it_takes(rate):
    """`rate: 300` suggested `333.333 Hz`, which the same check refused."""
    with pytest.raises(ScenarioError) as error:
        parse_scenario(f"controller: {{rate: {rate}}}\n")
    message = str(error.value)
    suggested = message.split("(e.g. ")[1].split(" Hz)")[0].split(" or ")
    assert suggested and all(parse_scenario(f"controller: {{rate: {r}}}\n").controller.rate == float(r)
                             for r in suggested)


@pytest.mark.parametrize("duration, timestep, said", [(10.0005, 0.001, "10.0 or 10.001"), (7.3333, 0.001, "7.333 or 7.334"),
                                                      (1.0, 0.0003, "0.9999 or 1.0002")])
def test_a_duration_off_the_step_grid_suggests_durations_on_it(duration, timestep, said):
    """`duration: 10.0005` said only that 10000.5 steps are not whole; the two nearest that are, each accepted."""
    with pytest.raises(ScenarioError) as error:
        parse_scenario(f"duration: {duration}\ntimestep: {timestep}\n")
    assert str(error.value).endswith(f"steps; e.g. duration {said}")
    for near in said.split(" or "):
        assert parse_scenario(f"duration: {near}\ntimestep: {timestep}\n").duration == float(near)


@pytest.mark.parametrize("text, said", [
    ("trajectory: {type: waypoints, points: [[0, 0], [1, 1]], times: [0, 5, 6]}\n",
     "x.yaml:1: trajectory.times: expected shape (2,), one per point, got shape (3,)"),
    ("trajectory:\n  type: waypoints\n  points: [[0, 0], [1, 1], [2, 1]]\n  times: [0, 5, 4]\n",
     "x.yaml:4: trajectory.times[2]: times must increase strictly (4.0 after 5.0)"),
    ("trajectory: {type: waypoints, points: [[0, 0], [1, 1]], times: [0, 5], max_speed: 1}\n",
     "x.yaml:1: trajectory: give either times, or both max_speed and max_acceleration"),
])
def test_a_waypoint_field_refused_is_named_as_a_scenario_path(text, said):
    """It read `trajectory: times: expected …`: the reference's own field name after the block's."""
    with pytest.raises(ScenarioError) as error:
        parse_scenario(text)
    assert str(error.value) == said
