"""Rotor drag on the planar vehicle: closed forms, its Jacobians, and RotorPy's wrench."""

import numpy as np
import pytest

from planquad.vehicle.drag import (RotorDrag, drag_wrench, jacobians_with_drag, rotor_speeds,
                                   state_derivative_with_drag)
from planquad.vehicle.dynamics import jacobians, state_derivative
from planquad.vehicle.params import Vehicle

CRAZYFLIE = Vehicle(mass=0.03, gravity=9.81, inertia=1.4e-5, arm=0.046)
# RotorPy's Crazyflie per rotor (rotorpy/vehicles/crazyflie_params.py), doubled: a planar rotor is a pair.
DRAG = RotorDrag(k_d=2 * 10.2506e-07, k_z=2 * 7.553e-07, thrust_coefficient=2 * 2.3e-08)
JACOBIAN_TOL = 1e-12    # relative to the largest entry: the complex step is exact to rounding
FD_TOL = 1e-6           # central differences, h = 1e-6 relative


def _random(n=64, seed=3):
    rng = np.random.default_rng(seed)
    x = rng.normal(size=(n, 6)) * [1, 5, 1, 5, 0.5, 3]
    u = np.stack([rng.uniform(0.1, 0.5, n), rng.uniform(-1, 1, n) * 0.004], -1)   # both rotors > 0
    return x, u


def test_level_flight_with_equal_rotors_is_the_h_force_alone():
    """θ = 0, v = (V, 0), F1 = F2: H = (−k_d Ω V, 0), no moment; Ω = 2√(F/k_T)."""
    V, F = 4.0, 0.147
    x = np.array([0.0, V, 0.0, 0.0, 0.0, 0.0])
    u = np.array([2 * F, 0.0])
    omega = 2 * np.sqrt(F / DRAG.thrust_coefficient)
    np.testing.assert_allclose(drag_wrench(x, u, CRAZYFLIE, DRAG), [-DRAG.k_d * omega * V, 0.0, 0.0],
                               rtol=1e-15, atol=1e-18)


def test_a_pitch_rate_is_damped_by_the_rotors_inflow():
    """Hovering, θ̇ = q: each rotor sees a3_i = −r_i q, so M_H = −k_z ℓ² Ω q and no net force."""
    q, F = 2.0, 0.147
    x = np.array([0.0, 0.0, 0.0, 0.0, 0.0, q])
    omega = 2 * np.sqrt(F / DRAG.thrust_coefficient)
    np.testing.assert_allclose(drag_wrench(x, np.array([2 * F, 0.0]), CRAZYFLIE, DRAG),
                               [0.0, 0.0, -DRAG.k_z * CRAZYFLIE.arm**2 * omega * q], rtol=1e-14, atol=1e-20)


def test_climbing_with_a_thrust_difference_gives_the_moment_a3_times_the_speed_difference():
    """θ = 0, v = (0, W), F1 ≠ F2: force −k_z Ω W along Z, moment k_z ℓ W (ω2 − ω1)."""
    W = 3.0
    thrust = np.array([0.16, 0.13])
    u = np.array([thrust.sum(), (thrust[0] - thrust[1]) * CRAZYFLIE.arm])
    w = rotor_speeds(thrust, DRAG)
    x = np.array([0.0, 0.0, 0.0, W, 0.0, 0.0])
    np.testing.assert_allclose(drag_wrench(x, u, CRAZYFLIE, DRAG),
                               [0.0, -DRAG.k_z * w.sum() * W, DRAG.k_z * CRAZYFLIE.arm * W * (w[1] - w[0])],
                               rtol=1e-13, atol=1e-20)


def test_no_drag_is_equation_5():
    """f exactly; A, B to rounding (F cos θ / m is grouped differently there)."""
    x, u = _random()
    none = RotorDrag(0.0, 0.0, DRAG.thrust_coefficient)
    assert np.array_equal(state_derivative_with_drag(x, u, CRAZYFLIE, none), state_derivative(x, u, CRAZYFLIE))
    for ours, paper in zip(jacobians_with_drag(x, u, CRAZYFLIE, none), jacobians(x, u, CRAZYFLIE)):
        np.testing.assert_allclose(ours, paper, rtol=4e-16, atol=0)


def test_jacobians_match_the_complex_step():
    x, u = _random()
    A, B = jacobians_with_drag(x, u, CRAZYFLIE, DRAG)
    h = 1e-30
    A_cs = np.stack([state_derivative_with_drag(x + 1j * h * np.eye(6)[j], u, CRAZYFLIE, DRAG).imag / h
                     for j in range(6)], -1)
    B_cs = np.stack([state_derivative_with_drag(x, u + 1j * h * np.eye(2)[j], CRAZYFLIE, DRAG).imag / h
                     for j in range(2)], -1)
    assert np.max(np.abs(A - A_cs)) <= JACOBIAN_TOL * np.max(np.abs(A_cs))
    assert np.max(np.abs(B - B_cs)) <= JACOBIAN_TOL * np.max(np.abs(B_cs))


def test_jacobians_match_central_differences():
    x, u = _random(16, seed=8)
    A, B = jacobians_with_drag(x, u, CRAZYFLIE, DRAG)
    for j in range(6):
        h = 1e-6 * max(1.0, np.max(np.abs(x[:, j])))
        e = h * np.eye(6)[j]
        column = (state_derivative_with_drag(x + e, u, CRAZYFLIE, DRAG)
                  - state_derivative_with_drag(x - e, u, CRAZYFLIE, DRAG)) / (2 * h)
        np.testing.assert_allclose(A[..., j], column, rtol=FD_TOL, atol=FD_TOL * np.max(np.abs(A)))
    for j, scale in enumerate((0.3, 0.004)):
        e = 1e-6 * scale * np.eye(2)[j]
        column = (state_derivative_with_drag(x, u + e, CRAZYFLIE, DRAG)
                  - state_derivative_with_drag(x, u - e, CRAZYFLIE, DRAG)) / (2e-6 * scale)
        np.testing.assert_allclose(B[..., j], column, rtol=FD_TOL, atol=FD_TOL * np.max(np.abs(B[..., j])))


def test_bad_coefficients_are_refused_by_name():
    with pytest.raises(ValueError, match="rotor_drag.k_d"):
        RotorDrag(-1.0, 0.0, 1e-8)
    with pytest.raises(ValueError, match="thrust_coefficient"):
        RotorDrag(1e-6, 1e-6, 0.0)


def test_rotorpy_h_force_on_planar_states_agrees():
    """RotorPy 3.0.0's compute_body_wrench, rotors at (∓ℓ, ±y0, 0) in pairs (a planar rotor is a
    pair at one speed), planar motion in its x-z plane, only rotor drag on (its Crazyflie: c_D,
    k_h, k_flap are 0): its force beyond the thrust, and its pitch moment beyond the thrusts',
    equal ours to 1e-9 relative."""
    multirotor = pytest.importorskip("rotorpy.vehicles.multirotor")
    from rotorpy.vehicles.crazyflie_params import quad_params
    from scipy.spatial.transform import Rotation

    arm, y0 = CRAZYFLIE.arm, 0.03
    params = dict(quad_params, rotor_pos={"r1": np.array([-arm, y0, 0.0]), "r2": np.array([-arm, -y0, 0.0]),
                                          "r3": np.array([arm, y0, 0.0]), "r4": np.array([arm, -y0, 0.0])},
                  rotor_directions=np.array([1, -1, -1, 1]))
    vehicle = multirotor.Multirotor(params, aero=True)
    k_eta = params["k_eta"]
    assert (2 * params["k_d"], 2 * params["k_z"], 2 * k_eta) == (DRAG.k_d, DRAG.k_z, DRAG.thrust_coefficient)
    x, u = _random(32, seed=11)
    for state, command in zip(x, u):
        thrust = np.array([0.5 * command[0] + 0.5 / arm * command[1], 0.5 * command[0] - 0.5 / arm * command[1]])
        w = np.sqrt(thrust / DRAG.thrust_coefficient)            # each rotor of pair i
        speeds = np.array([w[0], w[0], w[1], w[1]])
        R = Rotation.from_rotvec([0.0, state[4], 0.0]).as_matrix()
        air_body = R.T @ np.array([state[1], 0.0, state[3]])
        force, moment = vehicle.compute_body_wrench(np.array([0.0, state[5], 0.0]), speeds, air_body)
        rotor_thrust = k_eta * speeds**2
        h_world = R @ (force - np.array([0.0, 0.0, rotor_thrust.sum()]))
        m_h = moment[1] - arm * (rotor_thrust[0] + rotor_thrust[1] - rotor_thrust[2] - rotor_thrust[3])
        ours = drag_wrench(state, command, CRAZYFLIE, DRAG)
        scale = np.max(np.abs(ours[:2]))
        np.testing.assert_allclose(ours[:2], h_world[[0, 2]], rtol=0, atol=1e-9 * scale)
        assert abs(h_world[1]) <= 1e-15 * scale                  # nothing out of the plane
        np.testing.assert_allclose(ours[2], m_h, rtol=1e-9, atol=1e-9 * scale * arm)
