"""Scenario files: defaults, fallbacks, and one-line errors that point at the right line."""

import dataclasses
import os
import pathlib
import subprocess
import sys

import pytest

from planquad.errors import ScenarioError
from planquad.controllers.weights import LqrWeights
from planquad.vehicle.params import Actuator, Vehicle
from planquad.scenario.loader import MAX_STEPS, load_scenario, parse_scenario
from planquad.reference.shapes import Circle, FigureEight, Hover

# Distinct values, so that a field taken from the wrong fallback shows.
MJCF = Vehicle(mass=0.7, gravity=9.81, inertia=0.03, arm=0.2)
REPO = pathlib.Path(__file__).resolve().parents[2]


def parse(text: str, source: str = "x.yaml"):
    return parse_scenario(text, source=source, defaults=MJCF)


def error(text: str, source: str = "x.yaml") -> str:
    """The message parse refuses `text` with; it must be a single line."""
    with pytest.raises(ScenarioError) as caught:
        parse(text, source)
    message = str(caught.value)
    assert "\n" not in message
    assert caught.value.exit_code == 2
    return message


# --- defaults and fallbacks

def test_empty_mapping_gets_every_default():
    s = parse("{}")
    assert s.name == "scenario" and s.description == ""
    assert (s.duration, s.timestep, s.integrator) == (20.0, 0.001, "RK4")
    assert s.n_steps == 20000
    assert s.trajectory == Circle()
    assert s.model == MJCF and s.plant == MJCF and s.actuator is None
    assert s.feedback == "lqr"
    # Bryson's weights for the vehicle on the 2 m circle: e_p = 0.1 m, e_θ = 0.2 rad, F_max = m g,
    # M_max = ℓ m g / 2 (planquad.controllers.bryson)
    hover = MJCF.mass * MJCF.gravity
    assert s.weights.Q == pytest.approx((100.0, 0.0, 100.0, 0.0, 25.0, 0.0), rel=1e-5)
    assert s.weights.R == pytest.approx((1 / hover**2, 1 / (MJCF.arm * hover / 2) ** 2))
    assert s.derived_weights.softened == 0
    assert s.gain_spacing == 0.1
    assert s.initial_state is None
    assert s.abort_position_error == 10.0
    assert s.log == pathlib.Path("logs/scenario.mcap")
    assert s.source == "x.yaml"


def test_file_name_gives_default_name_and_log(tmp_path):
    path = tmp_path / "gusty_day.yaml"
    path.write_text("trajectory: {type: hover}\n")
    s = load_scenario(path, defaults=MJCF)
    assert s.name == "gusty_day"
    assert s.log == pathlib.Path("logs/gusty_day.mcap")
    assert s.source == str(path)


@pytest.mark.parametrize("tag, cls", [("hover", Hover), ("circle", Circle),
                                      ("figure_eight", FigureEight)])
def test_trajectory_defaults_are_the_dataclass_defaults(tag, cls):
    assert parse(f"trajectory: {{type: {tag}}}").trajectory == cls()


def test_trajectory_fields_override_defaults():
    s = parse("trajectory: {type: circle, radius: 2, center: [1, -0.5], phase: 0.25}")
    assert s.trajectory == Circle(radius=2.0, center=(1.0, -0.5), phase=0.25)
    assert type(s.trajectory.radius) is float and type(s.trajectory.center) is tuple
    s = parse("trajectory: {type: figure_eight, height: 3}")
    assert s.trajectory == FigureEight(height=3.0)
    assert parse("trajectory: {type: hover, position: [1, 2]}").trajectory == Hover((1.0, 2.0))


def test_model_falls_back_to_mjcf_and_plant_to_model_field_by_field():
    s = parse("model: {mass: 1.5, arm: 0.3}\nplant: {mass: 2.0, inertia: 0.05}\n")
    assert s.model == Vehicle(mass=1.5, gravity=MJCF.gravity, inertia=MJCF.inertia, arm=0.3)
    assert s.plant == Vehicle(mass=2.0, gravity=MJCF.gravity, inertia=0.05, arm=0.3)


def test_actuator_block_and_its_absence():
    s = parse("plant:\n  actuator: {time_constant: 0.001, gain: 0.995}\n")
    assert s.actuator == Actuator(time_constant=0.001, gain=0.995)
    assert parse("plant:\n  actuator: null\n").actuator is None
    assert parse("plant: {actuator: {time_constant: 0.02}}").actuator.gain == 1.0


def test_controller_and_initial_state_and_abort():
    s = parse("controller:\n  feedback: none\n  Q: [1, 2, 3, 4, 5, 0]\n  R: [0.5, 2]\n"
              "  gain_spacing: 0.1\ninitial_state: [0, 0.1, 1, 0, 0.05, 0]\n"
              "abort: {position_error: 0.5}\nlog: out/run.mcap\nname: mine\n")
    assert s.feedback == "none"   # YAML reads `none` as text, not null
    assert s.weights == LqrWeights(Q=(1.0, 2.0, 3.0, 4.0, 5.0, 0.0), R=(0.5, 2.0))
    assert s.gain_spacing == 0.1
    assert s.initial_state == (0.0, 0.1, 1.0, 0.0, 0.05, 0.0)
    assert s.abort_position_error == 0.5
    assert s.log == pathlib.Path("out/run.mcap") and s.name == "mine"
    assert parse("initial_state: reference").initial_state is None


def test_ints_are_floats_and_1e_minus_3_is_a_number():
    s = parse("duration: 2\ntimestep: 1e-3\nplant: {mass: 3}\n")
    assert s.duration == 2.0 and type(s.duration) is float
    assert s.timestep == 0.001 and s.n_steps == 2000
    assert type(s.plant.mass) is float


def test_scenario_is_frozen():
    s = parse("{}")
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.duration = 1.0


def test_text_is_the_input_exactly(tmp_path):
    raw = b"# comment\r\nname: crlf\r\nduration: 1.0   # s\r\n\r\ntrajectory: {type: hover}\r\n"
    path = tmp_path / "crlf.yaml"
    path.write_bytes(raw)
    assert load_scenario(path, defaults=MJCF).text == raw.decode()
    text = "# keep me\nduration: 4.0\n\n"
    assert parse(text).text == text


@pytest.mark.parametrize("path", sorted((REPO / "scenarios").glob("*.yaml")), ids=lambda p: p.name)
def test_shipped_scenarios_load(path):
    s = load_scenario(path, defaults=MJCF)
    assert s.name == path.stem   # each names itself after its file


# --- errors: unknown fields and wrong types, with line and field path

def test_unknown_top_level_field():
    assert error("name: a\n\nduraton: 3\n") == (
        "x.yaml:3: duraton: unknown field (expected one of: name, description, duration, "
        "timestep, integrator, trajectory, model, plant, controller, initial_state, abort, log, model_file, sweep, disturbances, sensors, estimator, aerodynamics, wind)")


def test_unknown_nested_field():
    assert error("duration: 4.0\ncontroller:\n  feedback: lqr\n  feedbak: none\n") == (
        "x.yaml:4: controller.feedbak: unknown field "
        "(expected one of: feedback, feedforward, gain, Qf, lag_compensation, integral, adaptation, Q, R, gain_spacing, "
        "sampling, rate, delay, horizon, thrust_rate_limit, attitude_limit, solver, type, factory, params, class, class_sha256, "
        "description)")
    assert error("trajectory:\n  type: circle\n  centre: [1, 2]\n").startswith(
        "x.yaml:3: trajectory.centre: unknown field (expected one of: type, radius, period,")


def test_negative_mass_message_is_exactly_as_documented():
    text = "# a\n# b\nname: x\nduration: 1.0\nmodel: {mass: 1.0}\nplant:\n  mass: -0.5\n"
    assert error(text, "scenarios/x.yaml") == (
        "scenarios/x.yaml:7: plant.mass: expected a number > 0, got -0.5")


@pytest.mark.parametrize("value, shown", [("'1.0'", "'1.0'"), ('"2"', "'2'"), ("true", "true"),
                                          ("null", "null"), ("[1]", "[1]")])   # yes: below (YAML 1.1)
def test_a_number_is_refused_in_any_other_type(value, shown):
    assert error(f"model:\n  inertia: {value}\n") == (
        f"x.yaml:2: model.inertia: expected a number > 0, got {shown}")


@pytest.mark.parametrize("value", [".nan", ".inf", "-.inf", ".NaN"])
def test_non_finite_numbers_are_refused(value):
    assert error(f"duration: {value}") == f"x.yaml:1: duration: expected a number > 0, got {value.lower()}"
    assert error(f"trajectory: {{type: circle, phase: {value}}}").startswith(
        "x.yaml:1: trajectory.phase: expected a number, got ")


@pytest.mark.parametrize("value", ["0", "0.0", "-0.001"])
def test_timestep_must_be_positive(value):
    assert error(f"timestep: {value}") == f"x.yaml:1: timestep: expected a number >= 1e-06 (s), got {value}"


def test_wrong_string_types_and_choices():
    assert error("description: 3") == "x.yaml:1: description: expected a string, got 3"
    assert error("integrator: rk4") == (
        "x.yaml:1: integrator: expected one of: RK4, Euler, implicit, implicitfast, got 'rk4'")
    assert error("controller: {feedback: off}") == (   # YAML 1.1: off is a bool
        "x.yaml:1: controller.feedback: off is a YAML 1.1 boolean (False), not the word: write true or false "
        "for a flag, or quote it ('off') for text")
    assert "name: expected a name" in error("name: a/b")


def test_list_lengths_and_entries():
    assert error("controller:\n  R: [1]\n") == (
        "x.yaml:2: controller.R: expected a list of 2 numbers > 0, got [1]")
    assert error("controller:\n  Q:\n    - 1\n    - -2\n" + "    - 1\n" * 4) == (
        "x.yaml:4: controller.Q[1]: expected a number >= 0, got -2")
    assert error("trajectory: {type: hover, position: [1, 2, 3]}") == (
        "x.yaml:1: trajectory.position: expected a list of 2 numbers, got [1, 2, 3]")


def test_initial_state_needs_six_numbers():
    assert error("duration: 1.0\ninitial_state: [0, 0, 0, 0, 0]\n") == (
        "x.yaml:2: initial_state: expected 'reference' or a list of 6 numbers, "
        "got [0, 0, 0, 0, 0]")
    assert error("initial_state: here") == (
        "x.yaml:1: initial_state: expected 'reference' or a list of 6 numbers, got 'here'")
    assert error("initial_state: [0, 0, 0, 0, 0, x]") == (
        "x.yaml:1: initial_state[5]: expected a number, got 'x'")


def test_unknown_or_missing_trajectory_type_names_the_known_ones():
    known = "expected one of: hover, circle, figure_eight, waypoints, rest_to_rest, csv, python, object, retimed"
    assert error("name: a\ntrajectory: {type: spiral, radius: 1}\n") == (
        f"x.yaml:2: trajectory.type: {known}, got 'spiral'")
    assert error("trajectory:\n  radius: 1\n") == f"x.yaml:1: trajectory.type: {known}, got nothing"
    assert error("trajectory: circle") == (
        "x.yaml:1: trajectory: expected a mapping with a type "
        "(one of: hover, circle, figure_eight, waypoints, rest_to_rest, csv, python, object, retimed), got 'circle'")


def test_missing_required_field_points_at_its_mapping():
    assert error("name: a\ntrajectory:\n  type: rest_to_rest\n  end: [1, 0]\n  duration: 5\n") == (
        "x.yaml:2: trajectory.start: required field is missing")


def test_first_error_in_the_file_is_reported_with_a_count_of_the_rest():
    # pydantic checks `duration` before `log`; the file has `log` first.
    assert error("log: 3\nduration: -1\nplant: {mass: 0}\n") == (
        "x.yaml:1: log: expected a file path, got 3 (and 2 more)")


def test_duplicate_and_non_text_keys():
    assert error("name: a\nduration: 1.0\nname: b\n") == (
        "x.yaml:3: name: duplicate field (first on line 1)")
    assert error("plant:\n  1: 2\n") == "x.yaml:2: plant: expected field names, got 1"


# --- errors: timing

def test_duration_must_be_a_whole_multiple_of_timestep():
    message = error("duration: 20.0005\ntimestep: 0.001\n")
    assert message.startswith("x.yaml:1: duration: expected duration a whole multiple of timestep")
    assert "20.0005" in message and "0.001" in message
    # Only the timestep given: the error points at it.
    assert error("\ntimestep: 0.3\n").startswith("x.yaml:2: timestep: expected duration a whole")


def test_float_rounding_is_not_mistaken_for_a_fraction():
    assert 0.3 / 0.1 != 3   # 2.9999999999999996
    assert parse("duration: 0.3\ntimestep: 0.1\n").n_steps == 3


def test_timestep_longer_than_duration_is_refused():
    assert error("duration: 0.5\ntimestep: 1.0\n") == (
        "x.yaml:1: duration: expected timestep <= duration, got timestep 1.0 > duration 0.5")


def test_too_many_steps_are_refused_by_count():
    message = error("duration: 200000.0\ntimestep: 0.001\n")
    assert message.startswith(f"x.yaml:1: duration: expected at most {MAX_STEPS} steps, "
                              f"got 200000000 ")
    assert parse("duration: 100000.0\ntimestep: 0.001\n").n_steps == MAX_STEPS
    # 5e-324 s would make the half step 0 (the pre-flight check divided by it): a microsecond at least
    assert "timestep: expected a number >= 1e-06 (s), got 5.0e-324" in error("duration: 1.0\ntimestep: 5e-324\n")


# --- errors: reading the file and the YAML

def test_missing_file(tmp_path):
    path = tmp_path / "nope.yaml"
    with pytest.raises(ScenarioError) as caught:
        load_scenario(path, defaults=MJCF)
    assert str(caught.value) == f"{path}: no such scenario file"


def test_directory_and_non_utf8(tmp_path):
    with pytest.raises(ScenarioError) as caught:
        load_scenario(tmp_path, defaults=MJCF)
    assert str(caught.value) == f"{tmp_path}: is a directory, expected a scenario file"
    path = tmp_path / "latin1.yaml"
    path.write_bytes(b"name: a\ndescription: caf\xe9\n")
    with pytest.raises(ScenarioError) as caught:
        load_scenario(path, defaults=MJCF)
    assert str(caught.value) == f"{path}:2: not UTF-8 text (byte 0xe9 at offset 24)"


@pytest.mark.skipif(os.name != "posix" or os.geteuid() == 0, reason="root reads anything")
def test_unreadable_file(tmp_path):
    path = tmp_path / "secret.yaml"
    path.write_text("{}")
    path.chmod(0)
    with pytest.raises(ScenarioError, match="permission denied"):
        load_scenario(path, defaults=MJCF)


def test_yaml_syntax_error_has_its_line():
    message = error("name: a\nduration: 1.0\ntrajectory: {type: circle\n")
    assert message.startswith("x.yaml:4: not valid YAML: expected ',' or '}'")
    assert error("name: a\n\tduration: 1\n").startswith("x.yaml:2: not valid YAML: ")
    assert error("a: 1\n---\nb: 2\n").startswith("x.yaml:2: not valid YAML: ")
    assert error("name: a\nx: \x00\n").startswith("x.yaml:2: not valid YAML: unacceptable character")
    assert error("name: a\nduration: !!float fast\n") == (
        "x.yaml:2: not valid YAML: cannot read 'fast' as tag:yaml.org,2002:float")


def test_only_safe_yaml_is_read(tmp_path):
    marker = tmp_path / "ran"
    text = f"name: !!python/object/apply:os.system ['touch {marker}']\n"
    assert "not valid YAML: could not determine a constructor" in error(text)
    assert not marker.exists()


@pytest.mark.parametrize("text, got", [("- 1\n- 2\n", "got [1, 2]"), ("just text", "got 'just text'"),
                                       ("", "got an empty file"), ("# nothing\n", "got an empty file")])
def test_top_level_must_be_a_mapping(text, got):
    message = error(text)
    assert message.startswith("x.yaml:1: expected a mapping") and message.endswith(got)


def test_nested_block_must_be_a_mapping():
    assert error("name: a\nplant: 3\n") == (
        "x.yaml:2: plant: expected a mapping of: mass, gravity, inertia, arm, actuator, got 3")


def test_import_stays_light():
    code = ("import sys, planquad.scenario; "
            "print(sorted(m for m in ('mujoco', 'scipy') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, cwd=REPO)
    assert out.stdout.strip() == "[]"


# --- the in-house validator (planquad.scenario.schema): what pydantic did, and no pydantic

def test_loader_does_not_import_pydantic():
    code = "import sys, planquad.scenario.loader; print('pydantic' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, cwd=REPO)
    assert out.stdout.strip() == "False"


def test_problems_on_one_line_come_in_the_schemas_order_and_are_counted():
    # A flow mapping puts both on line 1: `duration` is declared before `timestep`.
    assert error("{timestep: -1, duration: -1}") == (
        "x.yaml:1: duration: expected a number > 0, got -1 (and 1 more)")
    # Each bad item of a list is a problem of its own.
    assert error("controller: {Q: [-1, -1, 0, -1, 0, 0]}") == (
        "x.yaml:1: controller.Q[0]: expected a number >= 0, got -1 (and 2 more)")
    # Missing fields are problems too, all at the mapping's line.
    assert error("trajectory:\n  type: rest_to_rest\n") == (
        "x.yaml:1: trajectory.start: required field is missing (and 2 more)")


def test_an_unknown_field_refuses_its_block_alone():
    # The block's other fields are not checked; its siblings are.
    assert error("plant: {x: 1, mass: -1}\nduration: -1\n") == (
        "x.yaml:1: plant.x: unknown field (expected one of: mass, gravity, inertia, arm, actuator) "
        "(and 1 more)")


def test_bool_is_never_a_number_and_lists_have_their_exact_length():
    assert error("controller: {R: [true, 1]}") == "x.yaml:1: controller.R[0]: expected a number > 0, got true"
    assert error("initial_state: null") == (
        "x.yaml:1: initial_state: expected 'reference' or a list of 6 numbers, got null")
    assert error("model: {mass: 1" + "0" * 400 + "}") == (
        "x.yaml:1: model.mass: expected a number > 0, got 1" + "0" * 56 + "...")


def test_merged_fields_report_the_line_of_their_mapping():
    text = "base: &b {mass: -1}\n"
    assert error(text + "plant:\n  <<: *b\n") == "x.yaml:1: base: unknown field (expected one of: " \
        "name, description, duration, timestep, integrator, trajectory, model, plant, controller, " \
        "initial_state, abort, log, model_file, sweep, disturbances, sensors, estimator, aerodynamics, wind)"
    assert error("plant: &p\n  arm: 1.0\nmodel:\n  <<: *p\n  inertia: 0\n") == (
        "x.yaml:5: model.inertia: expected a number > 0, got 0")
    assert error("model: {arm: 1.0}\nplant:\n  <<: {mass: -1}\n  arm: 2.0\n") == (
        "x.yaml:2: plant.mass: expected a number > 0, got -1")


def test_trajectory_union_edge_cases():
    known = "one of: hover, circle, figure_eight, waypoints, rest_to_rest, csv, python, object, retimed"
    assert error("trajectory: {type: [1]}") == f"x.yaml:1: trajectory.type: expected {known}, got [1]"
    assert error("trajectory: {type: null}") == f"x.yaml:1: trajectory.type: expected {known}, got null"
    assert error("trajectory: {radius: 1, bogus: 2}") == (   # the type first: it says which fields are known
        f"x.yaml:1: trajectory.type: expected {known}, got nothing")
    assert error("trajectory: null") == (
        f"x.yaml:1: trajectory: expected a mapping with a type ({known}), got null")
    assert error("trajectory:\n  type: waypoints\n  points: [[0, x], 3]\n  times: [0, 1]\n") == (
        "x.yaml:3: trajectory.points[0][1]: expected a number, got 'x' (and 1 more)")
    assert error("trajectory: {type: waypoints, times: [0, 1]}") == (
        "x.yaml:1: trajectory.points: required field is missing")
    assert error("trajectory: {type: csv, file: ''}") == "x.yaml:1: trajectory.file: expected a file path, got ''"


def test_switches_take_true_false_or_their_block():
    s = parse("controller: {integral: true, adaptation: true, lag_compensation: false}")
    assert s.controller.integral == (1000.0, 1000.0) and s.controller.adaptation.rates == (2.0, 0.3, 32.0)
    assert s.controller.lag_compensation is None
    s = parse("controller: {integral: {}, adaptation: {rates: [1, 2, 3]}, lag_compensation: {time_constant: 0.01}}")
    assert s.controller.integral == (1000.0, 1000.0) and s.controller.adaptation.rates == (1.0, 2.0, 3.0)
    assert s.controller.lag_compensation == Actuator(time_constant=0.01, gain=1.0)
    assert error("controller: {integral: 1}") == (
        "x.yaml:1: controller.integral: expected true, false or a mapping of weights, got 1")


def test_a_switchs_block_reports_its_own_fields():
    # pydantic reported these as `controller.integral.bool: Input should be a valid boolean, ...`.
    assert error("controller:\n  integral:\n    weights: [1, -2]\n") == (
        "x.yaml:3: controller.integral.weights[1]: expected a number > 0, got -2")
    assert error("controller:\n  lag_compensation: {}\n") == (
        "x.yaml:2: controller.lag_compensation.time_constant: required field is missing")
    assert error("controller:\n  adaptation: {rate: [1, 2, 3]}\n") == (
        "x.yaml:2: controller.adaptation.rate: unknown field (expected one of: rates, gravity_bound)")


def test_disturbances_are_built_with_their_defaults():
    s = parse("disturbances:\n  - {type: wind, force: [1, 0]}\n"
              "  - {type: random_force, std: [0.1, 0.2]}\n"
              "  - {type: sensor_noise, std: [0, 0, 0.1, 0, 0, 0], seed: 7}\n"
              "  - {type: rotor_loss, rotor: 2, fraction: 0.5, at: 3}\n")
    wind, force, noise, loss = s.disturbances.items
    assert type(wind).__name__ == "Wind" and wind.force == (1.0, 0.0)
    assert (force.std, force.bandwidth, force.seed) == ((0.1, 0.2), 1.0, 0)
    assert noise.seed == 7 and type(noise.seed) is int
    assert loss.rotor == 2 and type(loss.rotor) is int and loss.at == 3.0


def test_disturbance_union_names_the_disturbance_types():
    known = "one of: wind, gust, random_force, sensor_noise, rotor_loss, dryden, white_force"
    assert error("disturbances:\n  - {type: wind, force: [1, 0]}\n  - {type: breeze}\n") == (
        f"x.yaml:3: disturbances[1].type: expected {known}, got 'breeze'")
    assert error("disturbances: [{force: [1, 0]}]") == (
        f"x.yaml:1: disturbances[0].type: expected {known}, got nothing")
    assert error("disturbances: [3]") == (
        f"x.yaml:1: disturbances[0]: expected a mapping with a type ({known}), got 3")
    assert error("disturbances: {type: wind}") == (
        "x.yaml:1: disturbances: expected a list of disturbances (each a mapping with a type), got {type: wind}")


def test_disturbance_fields_have_paths_without_the_type():
    assert error("disturbances:\n  - type: gust\n    force: [1, 0]\n    start: 1\n") == (
        "x.yaml:2: disturbances[0].duration: required field is missing")
    assert error("disturbances:\n  - type: random_force\n    std: [1, -1]\n    seed: -1\n") == (
        "x.yaml:3: disturbances[0].std[1]: expected a number >= 0, got -1 (and 1 more)")
    assert error("disturbances: [{type: rotor_loss, rotor: 3, fraction: 0.5, at: 0}]") == (
        "x.yaml:1: disturbances[0].rotor: expected 1 or 2, got 3")
    assert error("disturbances: [{type: wind, force: [1, 0], std: [1, 1]}]") == (
        "x.yaml:1: disturbances[0].std: unknown field (expected one of: type, force)")


@pytest.mark.parametrize("seed, ok", [(0, True), (2**63 - 1, True), (2**63, False), (-1, False),
                                      ("true", False), ("1.0", False)])
def test_seeds_are_whole_numbers_below_2_to_the_63(seed, ok):
    text = f"disturbances: [{{type: sensor_noise, std: [0, 0, 0, 0, 0, 0], seed: {seed}}}]"
    if ok:
        assert parse(text).disturbances.items[0].seed == seed
    else:
        assert error(text).endswith(f"disturbances[0].seed: expected a whole number >= 0 (a seed), got {seed}")


def test_sweep_block_defaults_and_checks():
    s = parse("sweep: {vary: {plant.mass: {uniform: [1, 2]}, plant.arm: {normal: [0.2, 0.01]}}}")
    assert (s.sweep.samples, s.sweep.seed) == (100, 0)
    assert s.sweep.vary == (("plant.mass", "uniform", 1, 2), ("plant.arm", "normal", 0.2, 0.01))
    assert parse("sweep: {grid: {plant.arm: [0.1, 1]}}").sweep.grid == (("plant.arm", (0.1, 1.0)),)
    assert parse("{}").sweep is None
    assert error("sweep: {}") == ("x.yaml:1: sweep: nothing varies; give `vary:` (fields and their "
                                  "distributions) or `grid:` (fields and their values)")
    for samples in (0, 1_000_001, "true", 2.0):
        assert error(f"sweep: {{samples: {samples}}}") == (
            f"x.yaml:1: sweep.samples: expected a whole number from 1 to 1000000, got {samples}")
    assert error("sweep: {vary: 3}") == "x.yaml:1: sweep.vary: expected a mapping of fields, got 3"
    assert error("sweep:\n  grid:\n    plant.mass: []\n    plant.arm: [x]\n") == (
        "x.yaml:3: sweep.grid.plant.mass: expected a list of numbers, got [] (and 1 more)")
    # An int too large for a float is refused, not an OverflowError.
    assert error("sweep: {vary: {plant.mass: {uniform: [0, 1" + "0" * 400 + "]}}}").startswith(
        "x.yaml:1: sweep.vary.plant.mass: expected {uniform: [low, high]}, {normal: [mean, std]}")


def test_a_reference_starts_at_its_t0_as_docs_trajectories_says():
    # docs/trajectories.md gives rest_to_rest and the speed-limited waypoints a t0; the
    # schema once refused it ("unknown field").
    moved = parse("trajectory: {type: rest_to_rest, start: [0, 0], end: [2, 1], duration: 12.0, t0: 1.0}\n"
                  "duration: 13\n")
    assert moved.trajectory.t0 == 1.0 and moved.trajectory.t_end == 13.0
    limits = "trajectory: {type: waypoints, points: [[0, 0], [1, 0.5], [2, 0]], max_speed: 0.8, max_acceleration: 0.3"
    late, early = parse(limits + ", t0: 1.0, hold_end: true}\n"), parse(limits + ", hold_end: true}\n")
    assert late.trajectory.times[0] == 1.0
    assert late.trajectory.t_end - 1.0 == pytest.approx(early.trajectory.t_end, rel=1e-12)
    assert error("trajectory: {type: waypoints, points: [[0, 0], [1, 0]], times: [0, 1], t0: 1}\n") == (
        "x.yaml:1: trajectory: t0 is for max_speed and max_acceleration: with times, the first time is t0")


def test_mpc_without_a_rate_names_the_field_once():
    """The line read `controller.feedback: feedback: mpc solves ...`: the field named twice."""
    assert error("duration: 1.0\ncontroller: {feedback: mpc}\n") == (
        "x.yaml:2: controller.feedback: mpc solves at the flight computer's rate: give controller.rate (Hz), "
        "e.g. rate: 100")


@pytest.mark.parametrize("text, start", [
    ("duration: 1:30", "x.yaml:1: duration: 1:30 is a YAML 1.1 sexagesimal number (base 60: 90)"),
    ("plant: {mass: 1:30.5}", "x.yaml:1: plant.mass: 1:30.5 is a YAML 1.1 sexagesimal number (base 60: 90.5)"),
    ("name: no", "x.yaml:1: name: no is a YAML 1.1 boolean (False), not the word"),
    ("controller:\n  integral: yes", "x.yaml:2: controller.integral: yes is a YAML 1.1 boolean (True)"),
    ("trajectory: {type: hover, position: [0, On]}", "x.yaml:1: trajectory.position[1]: On is a YAML 1.1 boolean"),
    ("timestep: 010", "x.yaml:1: timestep: 010 is a YAML 1.1 octal number (8)"),
])
def test_yaml_1_1_surprises_are_refused_naming_the_field(text, start):
    """YAML 1.1 reads `1:30` as 90, `no` as false and `010` as 8, silently: refused, the field named."""
    assert error(text).startswith(start)


def test_quoted_or_plain_yaml_1_2_values_are_read_as_written():
    assert parse("name: 'no'\nduration: 1.5\ncontroller: {integral: true}\n").name == "no"


@pytest.mark.parametrize("text, start", [
    ("plant: {mass: 1e-300}", "x.yaml:1: plant.mass: expected mass above 1e-15"),
    ("plant:\n  inertia: 1.0e-20", "x.yaml:2: plant.inertia: expected inertia above 1e-15"),
    ("model: {mass: 1e-300}\ncontroller: {Q: [1, 1, 1, 1, 1, 1], R: [1, 1]}", "x.yaml:1: model.mass: expected mass"),
])
def test_a_mass_mujoco_cannot_simulate_names_the_scenario_field_not_the_package_mjcf(text, start):
    """plant.mass 1e-300 was MuJoCo's 'mass and inertia of moving bodies must be larger than mjMINVAL'
    at planquad/sim/planar_quad.xml:30: the user's field is named instead, at load."""
    import mujoco

    from planquad.scenario.loader import MIN_BODY_VALUE

    assert MIN_BODY_VALUE == mujoco.mjMINVAL
    message = error(text)
    assert message.startswith(start) and "planar_quad.xml" not in message
