"""Weights that fit the vehicle: Bryson's rule, softened below the rotors, invariant to units."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from conftest import REPO
from planquad.controllers.bryson import derived_weights, fastest_pole
from planquad.controllers.riccati import gain_from_riccati, solve_care
from planquad.experiments.assemble import law_for
from planquad.reference.shapes import FigureEight
from planquad.scenario.loader import load_resolved, parse_scenario
from planquad.sim.plant import default_vehicle
from planquad.vehicle.dynamics import jacobians
from planquad.vehicle.params import Vehicle

CRAZYFLIE = Vehicle(mass=0.03, gravity=9.81, inertia=1.4e-5, arm=0.046)


def _closed_loop(vehicle, weights) -> np.ndarray:
    A, B = jacobians(np.zeros((1, 6)), np.array([[vehicle.mass * vehicle.gravity, 0.0]]), vehicle)
    K = gain_from_riccati(B, solve_care(A, B, weights.Q_matrix, weights.R_matrix), weights.R_matrix)
    return np.sort_complex(np.linalg.eigvals(A[0] - B[0] @ K[0]))


def test_the_rule_on_the_crazyflie():
    d = derived_weights(FigureEight(width=2.0, height=1.0, period=10.0), CRAZYFLIE, duration=20.0,
                        timestep=0.001, thrust_max=0.3, lag=0.02)
    assert d.size == pytest.approx(2.0, rel=1e-4) and d.position_error == pytest.approx(0.1, rel=1e-4)
    assert d.thrust_margin == pytest.approx(0.6 - 0.03 * 9.81)
    assert d.torque_margin == pytest.approx(0.046 * (0.3 - 0.03 * 9.81 / 2))
    assert d.softened > 0 and d.bandwidth <= 0.5 / 0.02          # softened below half the rotors' bandwidth
    assert fastest_pole(CRAZYFLIE, d.weights.Q_matrix, d.weights.R_matrix / 4) > 0.5 / 0.02   # one less is not


@settings(max_examples=25, deadline=None)
@given(scale=st.sampled_from([0.01, 0.1, 100.0, 1000.0]) | st.floats(0.05, 20.0))
def test_the_derived_weights_give_the_same_closed_loop_in_any_unit_of_length(scale):
    """Lengths × c (metres to centimetres: c = 100): m the same, g × c, J × c², ℓ × c, thrust
    limits × c. The closed-loop poles (1/s) do not change."""
    reference = FigureEight(width=2.0, height=1.0, period=10.0)
    scaled = FigureEight(width=2.0 * scale, height=1.0 * scale, period=10.0)
    vehicle = Vehicle(mass=CRAZYFLIE.mass, gravity=CRAZYFLIE.gravity * scale,
                      inertia=CRAZYFLIE.inertia * scale**2, arm=CRAZYFLIE.arm * scale)
    a = derived_weights(reference, CRAZYFLIE, duration=20.0, timestep=0.001, thrust_max=0.3, lag=0.02)
    b = derived_weights(scaled, vehicle, duration=20.0, timestep=0.001, thrust_max=0.3 * scale, lag=0.02)
    assert a.softened == b.softened
    np.testing.assert_allclose(_closed_loop(vehicle, b.weights), _closed_loop(CRAZYFLIE, a.weights),
                               rtol=1e-6)


def test_given_weights_are_kept_and_derived_ones_recorded():
    given = parse_scenario("controller: {Q: [1, 2, 3, 4, 5, 6], R: [7, 8]}\n", source="s.yaml",
                           defaults=default_vehicle())
    assert given.weights.Q == (1, 2, 3, 4, 5, 6) and given.derived_weights is None
    case_b = load_resolved(REPO / "scenarios" / "case_b.yaml")
    assert case_b.weights.Q == (10.0,) * 6 and case_b.weights.R == (1.0, 1.0)
    half = parse_scenario("controller: {Q: [1, 2, 3, 4, 5, 6]}\n", source="s.yaml", defaults=default_vehicle())
    assert half.weights.Q == (1, 2, 3, 4, 5, 6) and half.derived_weights.softened == 0   # R derived alone
    cf = load_resolved(REPO / "scenarios" / "crazyflie.yaml")
    assert cf.derived_weights is not None and law_for(cf).gains is not None
