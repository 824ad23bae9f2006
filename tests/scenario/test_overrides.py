"""The one scenario editor: field paths set in the document, validated as a file would be."""

import pytest

from planquad.errors import ScenarioError
from planquad.scenario.loader import parse_scenario
from planquad.scenario.overrides import parse_path, set_fields, with_overrides
from planquad.sim.plant import default_vehicle

BASE = """\
name: base
duration: 2.0
trajectory: {type: circle, period: 12.0}
plant: {mass: 0.5}
controller: {Q: [10, 10, 10, 10, 10, 10]}
disturbances:
  - {type: wind, force: [0.1, 0.0]}
  - {type: random_force, std: [0.1, 0.1], seed: 3}
"""


@pytest.fixture(scope="module")
def base():
    return parse_scenario(BASE, source="base.yaml", defaults=default_vehicle())


def test_paths_name_fields_as_the_file_nests_them():
    assert parse_path("plant.mass") == ["plant", "mass"]
    assert parse_path("controller.Q[0]") == ["controller", "Q", 0]
    assert parse_path("disturbances[1].seed") == ["disturbances", 1, "seed"]
    for bad in ("", ".mass", "plant..mass", "plant.mass[", "[0]", "plant.mass x"):
        with pytest.raises(ScenarioError, match="expected a field path"):
            parse_path(bad)


def test_an_index_of_thousands_of_digits_is_refused_as_a_path_not_a_valueerror():
    # int() of 4,301 digits or more raises ValueError (Python's integer string limit)
    for path in (f"controller.Q[{'9' * 5000}]", f"initial_state[{'1' * 10}]"):
        with pytest.raises(ScenarioError, match="expected a field path"):
            parse_path(path)
    assert parse_path("controller.Q[123456789]") == ["controller", "Q", 123456789]


def test_set_fields_copies_creates_mappings_and_refuses_missing_items():
    doc = {"plant": {"mass": 0.5}, "controller": {"Q": [1, 2]}}
    edited = set_fields(doc, {"plant.actuator.time_constant": 0.002, "controller.Q[1]": 5.0})
    assert edited == {"plant": {"mass": 0.5, "actuator": {"time_constant": 0.002}},
                      "controller": {"Q": [1, 5.0]}}
    assert doc == {"plant": {"mass": 0.5}, "controller": {"Q": [1, 2]}}     # the input is untouched
    with pytest.raises(ScenarioError, match=r"controller.Q\[2\]: no item 2 in controller.Q"):
        set_fields(doc, {"controller.Q[2]": 1.0})
    with pytest.raises(ScenarioError, match=r"controller.R\[0\]: the scenario gives no list controller.R"):
        set_fields(doc, {"controller.R[0]": 1.0})
    with pytest.raises(ScenarioError, match=r"plant.mass.x: plant.mass is not a mapping"):
        set_fields(doc, {"plant.mass.x": 1.0})


def test_the_variant_is_validated_and_its_text_describes_it(base):
    v = with_overrides(base, {"plant.mass": 0.8, "controller.Q[2]": 40, "disturbances[1].seed": 7,
                              "trajectory.period": 9.0, "name": "variant"})
    assert (v.name, v.plant.mass, v.weights.Q[2], v.trajectory.period) == ("variant", 0.8, 40.0, 9.0)
    assert v.disturbances.items[1].seed == 7 and v.disturbances.items[0] == base.disturbances.items[0]
    again = parse_scenario(v.text, source="again.yaml", defaults=default_vehicle())
    assert (again.plant, again.weights, again.trajectory, again.disturbances) == \
        (v.plant, v.weights, v.trajectory, v.disturbances)
    assert base.plant.mass == 0.5                                             # the base is untouched


def test_a_value_no_file_could_hold_is_refused_naming_the_field(base):
    with pytest.raises(ScenarioError, match=r"^sample 3: plant.mass: expected a number > 0, got -1"):
        with_overrides(base, {"plant.mass": -1.0}, source="sample 3")
    with pytest.raises(ScenarioError, match=r"controller.sampling: expected one of: continuous, step"):
        with_overrides(base, {"controller.sampling": "sometimes"})


def test_numpy_values_are_written_as_plain_numbers(base):
    import numpy as np

    v = with_overrides(base, {"plant.inertia": np.float64(2.5), "disturbances[1].seed": np.int64(11)})
    assert v.plant.inertia == 2.5 and v.disturbances.items[1].seed == 11
    assert "numpy" not in v.text and "!!" not in v.text


FLIGHT_COMPUTER = BASE.replace("disturbances:", """\
sensors: {position: {rate: 100, std: [0.002, 0.002]}}
estimator: {type: kalman}
disturbances:""")


def test_optional_blocks_are_taken_out_by_null_sensors_too():
    """`--set sensors=null --set estimator=null` flies the same file on the true state, as
    `estimator=null`, `aerodynamics=null` and `wind=null` did; `sensors: null` was refused
    ("expected a mapping of: position, attitude, rate, got null")."""
    scenario = parse_scenario(FLIGHT_COMPUTER, source="fc.yaml", defaults=default_vehicle())
    assert scenario.sensors and scenario.estimator is not None
    truth = with_overrides(scenario, {"sensors": None, "estimator": None})
    assert not truth.sensors and truth.estimator is None
    assert truth.controller.sampling == "continuous"        # no flight computer left
    assert parse_scenario(truth.text, source="again.yaml", defaults=default_vehicle()).sensors == truth.sensors
    with pytest.raises(ScenarioError, match="an estimator needs sensors"):
        with_overrides(scenario, {"sensors": None})

def test_values_given_in_python_are_bounded_as_a_file_is(base):
    # a 5,000-digit int: ValueError of the YAML dump; a list holding itself or JSON nested 900 deep:
    # RecursionError; a numpy array: ValueError of .item(); a key that is no text: TypeError
    import json

    import numpy as np

    looped = []
    looped.append(looped)
    for overrides, message in (({"duration": 10**5000}, "1024 bits"),
                               ({"initial_state": looped}, "holds itself"),
                               ({"initial_state": json.loads("[" * 900 + "]" * 900)}, "deeper than"),
                               ({"description": "x" * (2 << 20)}, "characters of text"),
                               ({1: 2}, "field paths"),
                               ({"plant": {1: 2}}, "field names")):
        with pytest.raises(ScenarioError, match=message):
            with_overrides(base, overrides)
    with pytest.raises(ScenarioError, match="a mapping of field paths"):
        with_overrides(base, [("plant.mass", 1.0)])
    assert with_overrides(base, {"initial_state": np.zeros(6)}).initial_state == (0.0,) * 6
