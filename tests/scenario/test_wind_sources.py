"""The `wind:` block's turbulence and gust entries, parsed from plain data."""

import pytest

from planquad.errors import ScenarioError
from planquad.scenario.wind_sources import gust_from_spec, turbulence_from_spec
from planquad.sim.gusts import CosineGust
from planquad.sim.turbulence import Dryden, VonKarman


def test_turbulence_and_gusts_from_data():
    d = turbulence_from_spec({"severity": "moderate", "seed": 4}, span=0.2)
    assert d == Dryden(severity="moderate", seed=4, span=0.2)
    v = turbulence_from_spec({"model": "von_karman", "intensity": [1, 0.5], "span": 0.3})
    assert v == VonKarman(intensity=(1.0, 0.5), span=0.3)
    g = gust_from_spec({"amplitude": [3, 0], "start": 2, "length": 12, "airspeed": 6, "shape": "pulse"})
    assert g == CosineGust(amplitude=(3.0, 0.0), start=2.0, length=12.0, airspeed=6.0, shape="pulse")


@pytest.mark.parametrize("spec, expected", [
    ({"airspeed": -1}, "s.yaml:7: wind.turbulence.airspeed: expected a number > 0, got -1"),
    ({"modle": "dryden"}, "s.yaml:7: wind.turbulence.modle: unknown field"),
    ({"model": "kolmogorov"}, "s.yaml:7: wind.turbulence.model: expected one of: dryden, von_karman"),
    ({"airspeed": 1e9, "sample_time": 1}, "s.yaml:7: wind.turbulence: Dryden: airspeed x sample_time"),
    ({"model": "von_karman", "span": 1e-12}, "s.yaml:7: wind.turbulence: VonKarman: sample_time x airspeed"),
    ("light", "s.yaml:7: wind.turbulence: expected a mapping of: model, severity"),
])
def test_turbulence_errors_are_one_line_naming_the_field(spec, expected):
    with pytest.raises(ScenarioError) as error:
        turbulence_from_spec(spec, span=0.2, source="s.yaml", lines={("wind", "turbulence"): 7})
    assert str(error.value).startswith(expected) and "\n" not in str(error.value)


def test_span_is_needed_and_gust_errors():
    with pytest.raises(ScenarioError, match=r"wind.turbulence.span: required field is missing"):
        turbulence_from_spec({})
    with pytest.raises(ScenarioError, match=r"s.yaml:9: wind.gusts\[1\]: CosineGust: give either length"):
        gust_from_spec({"amplitude": [1, 0]}, ("wind", "gusts", 1), source="s.yaml", lines={("wind", "gusts", 1): 9})
    with pytest.raises(ScenarioError, match=r"wind.gusts\[0\].amplitude: required field is missing"):
        gust_from_spec({"duration": 1})
