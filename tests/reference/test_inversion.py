"""Paper §3: the inversion against an independent integrator and the singular cases."""

import math

import numpy as np
import pytest

from conftest import NOMINAL, TABLE1_REAL
from planquad.vehicle.dynamics import state_derivative
from planquad.reference.feasibility import first_violation
from planquad.reference.inversion import input_from_flat, integrate_inverse_system, reference_from_flat, state_from_flat
from planquad.reference.shapes import Circle, FigureEight, Hover

ROUND_TRIP_TOL = 1e-8   # solve_ivp at rtol = atol = 1e-12 over 20 s
REFERENCES = [Circle(), FigureEight(), Circle(radius=0.5, period=6.0, phase=1.0)]  # r w² = 0.55 < g


@pytest.mark.parametrize("trajectory", REFERENCES, ids=repr)
@pytest.mark.parametrize("vehicle", [NOMINAL, TABLE1_REAL], ids=["nominal", "table1"])
def test_feedforward_flies_the_reference_in_an_independent_integrator(trajectory, vehicle):
    """Integrate eq. (5) driven by u_ff(t) with scipy and recover the flat outputs."""
    from scipy.integrate import solve_ivp

    def rhs(t, x):
        return state_derivative(x, input_from_flat(trajectory.flat(t, 4), vehicle), vehicle)

    t = np.linspace(0, 20, 401)
    x_ref = state_from_flat(trajectory.flat(t, 4), vehicle)
    sol = solve_ivp(rhs, (0, 20), x_ref[0], method="DOP853", t_eval=t, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(sol.y.T, x_ref, rtol=0, atol=ROUND_TRIP_TOL)


@pytest.mark.parametrize("trajectory", REFERENCES, ids=repr)
def test_inverse_system_18_reproduces_equation_20(trajectory):
    t = np.linspace(0, 20, 201)
    integrated = integrate_inverse_system(trajectory, TABLE1_REAL, t)
    np.testing.assert_allclose(integrated, state_from_flat(trajectory.flat(t, 4), TABLE1_REAL),
                               rtol=0, atol=ROUND_TRIP_TOL)


def test_hover_needs_weight_and_no_torque():
    x, u = reference_from_flat(Hover((1.0, 2.0)).flat(np.zeros(3), 4), TABLE1_REAL)
    np.testing.assert_allclose(u, [[0.5 * 1.05, 0.0]] * 3, atol=1e-15)
    np.testing.assert_allclose(x, [[1, 0, 2, 0, 0, 0]] * 3, atol=1e-15)


def test_theta_tilts_thrust_toward_the_acceleration():
    # A circle at t = 0 accelerates toward -X (the center), so theta_ref < 0.
    x = state_from_flat(Circle().flat(0.0, 4), NOMINAL)
    assert x[4] == pytest.approx(math.atan2(-0.25, 1.0), abs=1e-15)


def test_free_fall_is_refused_with_time_and_value():
    # Zddot = -r w^2 sin(w t): with r w^2 = 2 > g = 1 the lift crosses zero near w t = asin(1/2).
    fast = Circle(radius=2.0, period=2 * math.pi)
    t = np.arange(0, 100_001) * 1e-4
    violation = first_violation(t, fast.flat(t, 4), NOMINAL)
    assert "free fall" in violation.what and violation.singular
    assert 0 <= violation.time - math.asin(0.5) <= 1e-4 and violation.value <= 0
    assert f"t = {violation.time:.4f} s" in violation.message()


def test_negative_rotor_thrust_is_refused():
    # A small fast figure-eight needs large torques: u2/(2l) exceeds u1/2 somewhere.
    twitchy = FigureEight(width=2.0, height=0.1, period=2.0)
    t = np.arange(0, 4, 1e-3)
    violation = first_violation(t, twitchy.flat(t, 4), NOMINAL)
    assert violation is not None and "rotor" in violation.what and violation.value < 0
    x, u = reference_from_flat(twitchy.flat(violation.time, 4), NOMINAL)
    thrusts = [u[0] / 2 + u[1] / 2, u[0] / 2 - u[1] / 2]
    assert min(thrusts) < 0
    earlier = t[t < violation.time]
    _, u_before = reference_from_flat(twitchy.flat(earlier, 4), NOMINAL)
    assert (np.abs(u_before[:, 1]) <= u_before[:, 0]).all()


def test_flyable_reference_passes():
    t = np.arange(0, 40_001) * 5e-4
    assert first_violation(t, Circle().flat(t, 4), NOMINAL) is None
