"""Disturbances in the physics (issue 6): reproducible, and with the effect the gains imply."""

import dataclasses

import numpy as np
import pytest

from planquad.sim.disturbances import RandomForce, SensorNoise
from planquad.vehicle.dynamics import jacobians
from planquad.controllers.riccati import lqr_gains
from planquad.sim.plant import default_vehicle
from planquad.logs.reader import read_log
from planquad.sim.records import StepBlock
from planquad.experiments.assemble import initial_state, law_for, plant_for
from planquad.experiments.run import run_loaded
from planquad.scenario.loader import parse_scenario
from planquad.sim.continuous import simulate

ALL = """\
duration: 6.0
plant: {mass: 0.5, gravity: 1.05, inertia: 1.7, arm: 1.01, actuator: {time_constant: 0.001, gain: 0.995}}
controller: {Q: [10, 10, 10, 10, 10, 10], R: [1, 1]}
disturbances:
  - {type: wind, force: [0.05, 0.0]}
  - {type: gust, force: [0.0, -0.1], start: 1.0, duration: 0.5}
  - {type: random_force, std: [0.02, 0.02], bandwidth: 2.0, seed: 3}
  - {type: sensor_noise, std: [0.001, 0.001, 0.001, 0.001, 0.001, 0.001], seed: SEED}
  - {type: rotor_loss, rotor: 1, fraction: 0.2, at: 3.0}
"""
WIND_STEADY_TOL = 1e-3   # m: the linear prediction against the nonlinear simulation, 0.02 N of wind


def scenario(text):
    return parse_scenario(text, source="s.yaml", defaults=default_vehicle())


def _steps(s, block_steps=2000):
    blocks = []
    simulate(plant_for(s), law_for(s), n_steps=s.n_steps, x0=initial_state(s), max_position_error=10.0,
             sink=blocks.append, block_steps=block_steps, disturbances=s.disturbances)
    return StepBlock.concat(blocks)


def test_same_seed_same_log_whatever_the_blocks(tmp_path):
    s = scenario(ALL.replace("SEED", "4"))
    a, b = _steps(s), _steps(s, block_steps=333)
    for field in dataclasses.fields(StepBlock):
        np.testing.assert_array_equal(getattr(a, field.name), getattr(b, field.name))
    other = _steps(scenario(ALL.replace("SEED", "5")))
    assert not np.array_equal(a.x, other.x)
    run_loaded(s, log_path=tmp_path / "a.mcap")
    run_loaded(s, log_path=tmp_path / "b.mcap")
    np.testing.assert_array_equal(read_log(tmp_path / "a.mcap").steps.x, read_log(tmp_path / "b.mcap").steps.x)


def test_rotor_loss_scales_rotor_1_from_its_time():
    s = scenario(ALL.replace("SEED", "4"))
    steps = _steps(s)
    plant = plant_for(s)
    assert plant.model.actuator_gainprm[0, 0] == 0.995      # the model is left as it was
    after = steps.t >= 3.0
    # With the lag, thrust = gain · act; the gain drops 20 % at t = 3 s exactly.
    i = int(np.argmax(after))
    jump = steps.thrust[i, 0] / steps.thrust[i - 1, 0]
    assert 0.79 < jump < 0.81 and 0.99 < steps.thrust[i, 1] / steps.thrust[i - 1, 1] < 1.01


def test_sensor_noise_and_random_force_are_counter_based():
    noise = SensorNoise(std=(1.0,) * 6, seed=7)
    whole = noise.at_grid(0, 100)
    np.testing.assert_array_equal(whole[37:81], noise.at_grid(37, 44))
    assert abs(whole.std() - 1.0) < 0.15 and abs(whole.mean()) < 0.15
    force = RandomForce(std=(0.5, 0.2), bandwidth=1.0, seed=2)
    t = np.linspace(0, 500, 200_001)
    sample = force.at(t)
    np.testing.assert_allclose(sample.std(axis=0), [0.5, 0.2], rtol=0.1)
    np.testing.assert_array_equal(sample[1000:1010], force.at(t[1000:1010]))


@pytest.mark.parametrize("integral", [False, True])
def test_constant_wind_on_hover_shifts_the_paper_law_as_its_gain_implies(integral):
    wind = np.array([0.02, -0.01])    # N, world X and Z
    s = scenario(f"duration: 40.0\ntrajectory: {{type: hover, position: [0, 0]}}\n"
                 f"controller: {{integral: {str(integral).lower()}, Q: [10, 10, 10, 10, 10, 10], R: [1, 1]}}\n"
                 f"disturbances: [{{type: wind, force: [{wind[0]}, {wind[1]}]}}]\n")
    final = _steps(s)
    error = (final.x - final.x_ref)[-1]
    if integral:
        assert np.abs(error[[0, 2]]).max() < 1e-6      # integral action removes the offset
        return
    # Linear steady state of Δẋ = (A − BK) Δx + d, d the wind's acceleration: Δx = −(A − BK)⁻¹ d.
    m = s.model
    A, B = jacobians(np.zeros((1, 6)), np.array([[m.mass * m.gravity, 0.0]]), m)
    K = lqr_gains(A, B, s.weights.Q_matrix, s.weights.R_matrix)
    d = np.array([0.0, wind[0] / m.mass, 0.0, wind[1] / m.mass, 0.0, 0.0])
    expected = -np.linalg.solve((A - B @ K)[0], d)
    np.testing.assert_allclose(error, expected, atol=WIND_STEADY_TOL)
    assert abs(expected[0]) > 50 * WIND_STEADY_TOL     # a shift worth testing (0.062 m in X)
