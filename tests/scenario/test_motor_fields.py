"""plant.actuator {model: motor, ...}: read, defaulted, and bad input refused in one line naming the field."""

import pytest

import planquad
from planquad.errors import ScenarioError
from planquad.vehicle.motor import Battery, Motor
from planquad.vehicle.params import Actuator
from tests.conftest import planquad as run_planquad

BASE = "duration: 1.0\nplant:\n  actuator: {model: motor, time_constant: 0.05, thrust_coefficient: 1.0e-6%s}\n"


def _parse(extra: str):
    return planquad.parse_scenario(BASE % extra, source="m.yaml")


def test_motor_block_is_read_with_its_defaults():
    s = _parse(", battery: {voltage: 12.0, voltage_empty: 10.0, capacity: 3600.0}")
    assert s.actuator == Motor(time_constant=0.05, thrust_coefficient=1e-6, torque_coefficient=0.0, speed_min=0.0,
                               speed_max=None, acceleration_max=None,
                               battery=Battery(voltage=12.0, voltage_empty=10.0, capacity=3600.0, efficiency=1.0))
    lag = planquad.parse_scenario("plant: {actuator: {time_constant: 0.02, thrust_max: 3.0}}", source="l.yaml")
    assert lag.actuator == Actuator(time_constant=0.02, thrust_max=3.0)        # model: lag, the default


@pytest.mark.parametrize("extra, message", [
    (", thrust_max: 3.0", "m.yaml:3: plant.actuator.thrust_max: unknown field (expected one of: model, time_constant,"),
    (", speed_min: 900.0, speed_max: 800.0", "m.yaml:3: plant.actuator.speed_min: expected 0 <= speed_min < speed_max = 800.0, got 900.0"),
    (", acceleration_max: -1", "m.yaml:3: plant.actuator.acceleration_max: expected a number > 0, got -1"),
    (", battery: {voltage: 3.0, voltage_empty: 3.5, capacity: 1.0}",
     "m.yaml:3: plant.actuator.battery.voltage_empty: expected 0 <= voltage_empty < voltage = 3.0, got 3.5"),
])
def test_bad_motor_fields_are_one_line(extra, message):
    with pytest.raises(ScenarioError) as raised:
        _parse(extra)
    assert str(raised.value).startswith(message), str(raised.value)


def test_unknown_model_and_missing_coefficient(tmp_path):
    with pytest.raises(ScenarioError, match=r"plant.actuator.model: expected one of: lag, motor, got 'motr'"):
        planquad.parse_scenario("plant: {actuator: {model: motr}}", source="m.yaml")
    with pytest.raises(ScenarioError, match=r"plant.actuator.thrust_coefficient: required field is missing"):
        planquad.parse_scenario("plant: {actuator: {model: motor, time_constant: 0.05}}", source="m.yaml")
    (tmp_path / "m.yaml").write_text("plant: {actuator: {model: motor, time_constant: 0}}\n")
    result = run_planquad("check", tmp_path / "m.yaml")
    assert result.returncode == 2 and len(result.stderr.strip().splitlines()) == 1, result.stderr
    assert "plant.actuator.time_constant: expected a number > 0, got 0" in result.stderr
