"""planquad's motors against RotorPy 3.0.0's (rotorpy/vehicles/multirotor.py), its Crazyflie parameters
(rotorpy/vehicles/crazyflie_params.py), for a command sequence: rotor speed dynamics, thrust and torque
coefficients agree to 1e-9 relative where the models coincide.

The planar embedding: each planquad rotor is the pair of Crazyflie rotors on one side of the pitch
axis (rotors 3, 4 at body x = −d/√2 are planquad's rotor 1; rotors 1, 2 at +d/√2 its rotor 2), so
k_T = 2 k_eta, k_Q = 2 k_m, l = d/√2. Where they differ on purpose: RotorPy's counter-rotating pair
cancels its yaw torque, planquad's two-rotor vehicle logs τ_1 − τ_2 (rotor 1 spins +, rotor 2 −);
RotorPy has no acceleration limit and clips the *integrated* speed to its limits after each step.
"""

import math

import numpy as np
import pytest

import planquad

rotorpy = pytest.importorskip("rotorpy", reason="rotorpy==3.0.0 is in the test extra")
from rotorpy.vehicles.crazyflie_params import quad_params  # noqa: E402
from rotorpy.vehicles.multirotor import Multirotor  # noqa: E402

K_ETA, K_M, TAU = quad_params["k_eta"], quad_params["k_m"], quad_params["tau_m"]
ARM = quad_params["rotor_pos"]["r1"][0]           # d/√2
H = 0.005                                          # s, the command's hold and planquad's step


def _commands(t: float) -> np.ndarray:
    """Per planquad rotor thrust commands (N), changing every 10 ms, some beyond the speed limit."""
    k = int(round(t / 0.01 + 1e-9))
    rng = np.random.default_rng(k)
    return rng.uniform(0.05, 0.32, 2) if k else np.array([0.147, 0.147])


def _rotorpy_speeds(n: int) -> np.ndarray:
    """RotorPy's rotor speeds at the step starts, its `step` holding each command over H (its
    solve_ivp run at rtol 1e-12). Shape (n, 4)."""
    vehicle = Multirotor(quad_params, control_abstraction="cmd_motor_thrusts", aero=False,
                         integrator_kwargs={"method": "DOP853", "rtol": 1e-12, "atol": 1e-9})
    w0 = math.sqrt(0.147 / (2 * K_ETA))
    state = {"x": np.zeros(3), "v": np.zeros(3), "q": np.array([0.0, 0.0, 0.0, 1.0]), "w": np.zeros(3),
             "wind": np.zeros(3), "rotor_speeds": np.full(4, w0)}
    speeds = []
    for i in range(n):
        speeds.append(state["rotor_speeds"].copy())
        pair = _commands(i * H) / 2                 # each rotor of a pair carries half
        control = {"cmd_motor_thrusts": np.array([pair[1], pair[1], pair[0], pair[0]])}
        state = vehicle.step(state, control, H)
    return np.array(speeds)


def test_rotor_speeds_against_rotorpy():
    """The sampled engine (ω̇ held over each step: exact for the held command) flies RotorPy's
    Crazyflie motors under the same command sequence: the speeds agree to 1e-9 relative."""
    class Commands:
        def __call__(self, t, x, z, reference):
            return _commands(t).reshape(1, 2)

    scenario = planquad.load_scenario("scenarios/motors_crazyflie.yaml").replace(
        duration=0.4, timestep=H, trajectory={"type": "hover", "position": [0.0, 1.0]},
        controller={"sampling": "step"}, abort={"position_error": 1e6})
    assert scenario.actuator.time_constant == TAU and scenario.actuator.thrust_coefficient == 2 * K_ETA
    assert scenario.actuator.speed_max == quad_params["rotor_speed_max"]
    steps = planquad.fly(scenario, Commands()).steps
    ours = steps.motor[:, :2]
    theirs = _rotorpy_speeds(len(steps))
    assert (steps.motor[:, 2:4] == quad_params["rotor_speed_max"]).any()     # the limit binds
    np.testing.assert_array_equal(theirs[:, 0], theirs[:, 1])
    np.testing.assert_array_equal(theirs[:, 2], theirs[:, 3])
    assert np.max(np.abs(ours[:, 0] - theirs[:, 2]) / theirs[:, 2]) < 1e-9      # rotor 1 = rotors 3, 4
    assert np.max(np.abs(ours[:, 1] - theirs[:, 0]) / theirs[:, 0]) < 1e-9      # rotor 2 = rotors 1, 2


def test_thrust_moment_and_torque_coefficients_against_rotorpy():
    vehicle = Multirotor(quad_params, aero=False)
    motor = planquad.load_scenario("scenarios/motors_crazyflie.yaml").actuator
    from planquad.vehicle.motor import MotorParams, motor_step

    rng = np.random.default_rng(5)
    for _ in range(50):
        w = rng.uniform(0, 2500, 2)                                       # planquad rotors 1, 2
        force, moment = vehicle.compute_body_wrench(np.zeros(3), np.array([w[1], w[1], w[0], w[0]]), np.zeros(3))
        _, _, thrust, torque, _ = motor_step(MotorParams.of(motor), np.zeros((2, 1)), w[:, None])
        F, M = thrust[:, 0].sum(), (thrust[0, 0] - thrust[1, 0]) * ARM     # eq. (1)
        assert abs(F - force[2]) <= 1e-12 * force[2]
        assert abs(M - moment[1]) <= 1e-9 * max(abs(moment[1]), 1e-300) + 1e-18
        # One Crazyflie rotor's reaction torque is k_m ω²; planquad's pair's unsigned sum is k_Q ω².
        single = vehicle.compute_body_wrench(np.zeros(3), np.array([0.0, 0.0, w[0], 0.0]), np.zeros(3))[1][2]
        assert abs(torque[0, 0] - 2 * single) <= 1e-12 * torque[0, 0]
        assert moment[2] == pytest.approx(0.0, abs=1e-20)                 # RotorPy's pairs cancel
