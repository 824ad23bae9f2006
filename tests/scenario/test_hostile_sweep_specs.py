"""Sweep specs from someone else's file: refused in one line, never a traceback."""

import pytest

from planquad.errors import ScenarioError
from planquad.scenario.sweep_spec import SweepSpec


@pytest.mark.parametrize("vary, message", [
    # numpy's uniform draws low + (high - low) u: OverflowError for a range beyond the floats
    (("plant.mass", "uniform", -1e308, 1e308), "float range"),
    # numpy's integers are 64-bit: ValueError "high is out of bounds for int64"
    (("disturbances.seed", "integers", 0, 1e300), "2\\^53"),
    (("wind.turbulence.seed", "integers", 0, 2**63), "2\\^53"),
    (("controller.params.k", "integers", -2**63 - 1, 0), "2\\^53"),
    # the sample table holds floats: 2^60 + 1 would be drawn and then flown as 2^60
    (("disturbances.seed", "integers", 2**60, 2**60 + 10), "2\\^53"),
])
def test_distributions_numpy_cannot_draw_are_refused_in_one_line(vary, message):
    with pytest.raises(ScenarioError, match=message):
        SweepSpec(samples=3, vary=(vary,))


def test_the_widest_distributions_numpy_can_draw_still_draw():
    spec = SweepSpec(samples=3, vary=(("plant.mass", "uniform", -8e307, 8e307),
                                      ("disturbances.seed", "integers", 0, 2**53)))
    assert spec.draw().shape == (3, 2)


def test_a_grid_of_seeds_beyond_2_53_is_refused_at_load():
    # float(2**60 + 1) == 2**60: the grid's seeds would fly as other seeds than the file gives
    from planquad.scenario.loader import parse_scenario
    from planquad.sim.plant import default_vehicle

    text = ("name: g\nduration: 0.1\ntrajectory: {type: circle}\n"
            "disturbances: [{type: random_force, std: [0.01, 0.01], seed: 1}]\n"
            f"sweep: {{grid: {{disturbances.seed: [1, {2**60 + 1}]}}}}\n")
    with pytest.raises(ScenarioError, match="seeds within 2\\^53"):
        parse_scenario(text, source="g.yaml", defaults=default_vehicle())
    parse_scenario(text.replace(str(2**60 + 1), "2"), source="g.yaml", defaults=default_vehicle())
