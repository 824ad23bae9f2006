"""The MJCF plant against the paper's equations: signs, rotor positions, lag, read-outs."""

import mujoco
import numpy as np
import pytest

from conftest import NOMINAL, PAPER_LAG, TABLE1_REAL
from planquad.vehicle.params import Actuator, Vehicle
from planquad.sim.plant import build_plant, default_vehicle
from planquad.sim.hooks import control_callback

QACC_TOL = 1e-10


def test_default_vehicle_is_the_papers_nominal_model():
    assert default_vehicle() == NOMINAL


def test_spec_edits_reach_the_compiled_model():
    plant = build_plant(TABLE1_REAL, PAPER_LAG, timestep=0.002, integrator="Euler")
    m = plant.model
    assert m.body("vehicle").mass[0] == 0.5
    assert m.body("vehicle").inertia[1] == 1.7
    np.testing.assert_array_equal(m.site("rotor1").pos, [-1.01, 0, 0])
    np.testing.assert_array_equal(m.site("rotor2").pos, [1.01, 0, 0])
    assert m.opt.gravity[2] == -1.05 and m.opt.timestep == 0.002
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_EULER
    np.testing.assert_array_equal(m.actuator_dynprm[:, 0], 0.001)
    np.testing.assert_array_equal(m.actuator_gainprm[:, 0], 0.995)
    # The attached XML compiles back to the same parameters.
    again = mujoco.MjModel.from_xml_string(plant.xml)
    np.testing.assert_array_equal(again.body_mass, m.body_mass)
    np.testing.assert_array_equal(again.site_pos, m.site_pos)


@pytest.mark.parametrize("vehicle", [NOMINAL, TABLE1_REAL, Vehicle(2.3, 9.81, 0.05, 0.2)])
def test_qacc_matches_equation_3(vehicle):
    """Pins the sign of theta, the rotor positions and eq. (1): MuJoCo == eq. (3)."""
    plant = build_plant(vehicle, None)
    data = mujoco.MjData(plant.model)
    rng = np.random.default_rng(3)
    for _ in range(50):
        x = rng.uniform(-2, 2, 6)
        thrust = rng.uniform(0, 3, 2)
        plant.set_state(data, x, thrust)
        data.ctrl[plant.index.actuators] = thrust
        mujoco.mj_forward(plant.model, data)
        Fz = thrust[0] + thrust[1]
        My = (thrust[0] - thrust[1]) * vehicle.arm
        expected = [np.sin(x[4]) * Fz / vehicle.mass, np.cos(x[4]) * Fz / vehicle.mass - vehicle.gravity,
                    My / vehicle.inertia]
        qacc = data.qacc[[plant.model.joint(n).dofadr[0] for n in ("x", "z", "theta")]]
        np.testing.assert_allclose(qacc, expected, rtol=0, atol=QACC_TOL)


def test_state_read_out_round_trips_and_is_a_copy():
    plant = build_plant(NOMINAL, None)
    data = mujoco.MjData(plant.model)
    x = np.arange(1.0, 7.0)
    plant.set_state(data, x, np.zeros(2))
    read = plant.state(data)
    np.testing.assert_array_equal(read, x)
    assert not np.may_share_memory(read, data.qpos) and not np.may_share_memory(read, data.qvel)


@pytest.mark.parametrize("actuator", [None, PAPER_LAG, Actuator(thrust_max=1.0),
                                      Actuator(time_constant=0.001, gain=0.995, thrust_min=0.1,
                                               thrust_max=1.0)])
def test_applied_thrust_equals_mujoco_actuator_force(actuator):
    plant = build_plant(TABLE1_REAL, actuator)
    data = mujoco.MjData(plant.model)
    rng = np.random.default_rng(0)
    for _ in range(20):
        ctrl, act = rng.uniform(-1, 3, 2), rng.uniform(0, 2, 2)
        plant.set_state(data, rng.uniform(-1, 1, 6), act)
        data.ctrl[:] = ctrl
        mujoco.mj_forward(plant.model, data)
        state_act = data.act.copy() if plant.lagged else act     # set_state clamps a limited filter
        np.testing.assert_array_equal(plant.applied_thrust(ctrl[None], state_act[None])[0],
                                      data.actuator_force[plant.index.actuators])


def _drive(plant, command, seconds):
    """Step with ctrl = command(stage time) on both rotors; force at each step start."""
    data = mujoco.MjData(plant.model)
    forces = []

    def callback(m, d):
        d.ctrl[:] = command(d.time)

    with control_callback(callback):
        for _ in range(int(round(seconds / plant.model.opt.timestep))):
            mujoco.mj_step(plant.model, data)
            forces.append(plant.applied_thrust(data.ctrl[None], data.act[None])[0, 0])
    t = np.arange(1, len(forces) + 1) * plant.model.opt.timestep
    return t, np.array(forces)


# Against the continuous response: RK4 on the filter state at h = T1 (the paper's
# case) is within 1 % of it; at h = T1/10 within 1e-6.
LAG_TOL = {0.001: 1e-2, 0.0001: 1e-6}


@pytest.mark.parametrize("h", sorted(LAG_TOL))
def test_lag_step_response_is_first_order(h):
    T1, T2 = PAPER_LAG.time_constant, PAPER_LAG.gain
    plant = build_plant(NOMINAL, PAPER_LAG, timestep=h)
    t, force = _drive(plant, lambda t: 1.0, 0.01)
    np.testing.assert_allclose(force, T2 * (1 - np.exp(-t / T1)), atol=LAG_TOL[h])
    # Exactly RK4's own recursion: a_k = 1 - R(z)^k with R(z) = 1 + z + z²/2 + z³/6 + z⁴/24.
    z = -h / T1
    R = 1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24
    np.testing.assert_allclose(force, T2 * (1 - R ** np.arange(1, len(t) + 1)), rtol=0, atol=1e-12)


@pytest.mark.parametrize("h", sorted(LAG_TOL))
def test_lag_sinusoid_response_matches_transfer_function(h):
    T1, T2 = 0.005, 0.9
    w = 2 * np.pi * 30.0           # near the corner frequency 1/T1 ≈ 32 Hz
    plant = build_plant(NOMINAL, Actuator(T1, T2), timestep=h)
    t, force = _drive(plant, lambda t: np.sin(w * t), 0.2)
    # Closed form of T1 a' + a = sin(w t), a(0) = 0, times the gain.
    wT = w * T1
    exact = T2 * (np.sin(w * t) - wT * np.cos(w * t) + wT * np.exp(-t / T1)) / (1 + wT**2)
    np.testing.assert_allclose(force, exact, atol=LAG_TOL[h])
    # Steady state: gain T2/sqrt(1+(wT1)^2) and phase -atan(wT1), read off the last period.
    tail = t > 0.1
    basis = np.stack([np.sin(w * t[tail]), np.cos(w * t[tail])], 1)
    a, b = np.linalg.lstsq(basis, force[tail], rcond=None)[0]
    assert abs(np.hypot(a, b) - T2 / np.hypot(1, wT)) < 50 * LAG_TOL[h]
    assert abs(np.arctan2(b, a) + np.arctan(wT)) < 50 * LAG_TOL[h]


def test_compiling_with_a_callback_installed_is_refused():
    with control_callback(lambda m, d: None):
        with pytest.raises(RuntimeError, match="callback"):
            build_plant(NOMINAL, None)
