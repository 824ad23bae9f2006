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
