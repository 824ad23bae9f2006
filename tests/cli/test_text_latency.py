"""`planquad check` of a flight computer prints the phase its delay and hold cost at the design's
bandwidth: my 0.5 kg figure-eight on Bryson's weights (24.55 rad/s) at 100 Hz, 10 ms late, was
`flyable` to the check with nothing to judge the latency by, and diverged at 5.1 s without its
drag; the frozen design does not know the delay, the discrete one predicts it."""

import pytest

from planquad import parse_scenario
from planquad.cli.text import latency_line

VEHICLE = """\
duration: 2.0
trajectory: {type: figure_eight, width: 2.0, height: 1.0, period: 4.0, center: [0.0, 2.0]}
model: {mass: 0.5, gravity: 9.81, inertia: 0.0025, arm: 0.17}
plant: {actuator: {time_constant: 0.02, thrust_max: 6.0}}
"""


def scenario(controller: str):
    return parse_scenario(VEHICLE + f"controller: {controller}\n")


def test_the_frozen_design_on_a_late_computer_gets_the_phase_it_loses():
    line = latency_line(scenario("{rate: 100, delay: 0.01}"))
    assert line.startswith("  latency: the delay and the hold (15 ms with half a control period) cost 0.37 rad")
    assert "gain: discrete, which predicts the delay" in line
    assert " 0.61 rad " in latency_line(scenario("{rate: 100, delay: 0.02}"))     # the doc's diverging case


@pytest.mark.parametrize("controller", ["{rate: 100, delay: 0.01, gain: discrete}", "{feedback: lqr}",
                                        "{rate: 100, delay: 0.01, feedback: mpc}"])
def test_none_where_the_design_knows_the_delay_or_there_is_none(controller):
    assert latency_line(scenario(controller)) is None
