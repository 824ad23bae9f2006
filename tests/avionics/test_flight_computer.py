"""The flight computer: control rate (ZOH), latency, what the law sees, logged and replayed."""

import numpy as np
import pytest

from planquad.errors import ScenarioError
from planquad.experiments.assemble import initial_state, law_for, plant_for
from planquad.experiments.replay import verify
from planquad.experiments.run import run_loaded
from planquad.logs.reader import open_log, read_log
from planquad.scenario.loader import parse_scenario
from planquad.sim.plant import default_vehicle
from planquad.sim.records import StepBlock
from planquad.sim.sampled import simulate_sampled

LAW_TOLERANCE = 1e-12      # the hand recursion sums K·e in another order than law_step


def scenario(text: str, tmp_path=None):
    s = parse_scenario(text, source="s.yaml", defaults=default_vehicle())
    return s.with_overrides({"log": str(tmp_path / "s.mcap")}) if tmp_path is not None else s


def _fly(s) -> StepBlock:
    blocks = []
    law = law_for(s)
    outcome = simulate_sampled(plant_for(s, law), law, n_steps=s.n_steps, x0=initial_state(s),
                               max_position_error=10.0, sink=blocks.append)
    assert outcome.status == "completed"
    return StepBlock.concat(blocks)


def test_a_command_is_computed_every_period_and_lands_a_delay_later(tmp_path):
    """The hand recursion: the command acting at step s was computed at the last update k with
    k + d <= s, from the state at k, the reference at k and the feedforward at k + d."""
    s = scenario("duration: 0.5\ntrajectory: {type: figure_eight}\ncontroller: {rate: 100, delay: 0.013}\n",
                 tmp_path)
    assert s.controller.sampling == "step" and s.flight_computer.divisor == 10
    run_loaded(s)
    log = read_log(s.log)
    steps, law = log.steps, law_for(s).inner
    computed = log.signal("command_computed")
    np.testing.assert_array_equal(np.flatnonzero(computed), np.arange(0, 500, 10))
    d, h = 13, s.timestep
    for step in range(len(steps)):
        k = (step - d) // 10 * 10
        if k < 0:      # before the first command lands: the rotors' initial command
            assert log.signal("command_time")[step] == -1.0
            np.testing.assert_array_equal(steps.thrust_cmd[step], law.initial_command(steps.x[0]))
            continue
        assert log.signal("command_time")[step] == pytest.approx(k * h, abs=1e-15)
        t = np.array([k * h])
        _, x_ref, _ = law.reference(t)
        _, _, u_ff = law.reference(t + d * h)
        u = u_ff[0] - law._gains(t)[0] @ (steps.x[k] - x_ref[0])
        np.testing.assert_allclose(steps.u[step], u, rtol=0, atol=LAW_TOLERANCE)
    assert verify(s.log, open_log(s.log)).startswith(f"{s.log}: verified")


def test_at_the_physics_rate_with_no_delay_it_is_the_sampled_law_bit_for_bit():
    plain = scenario("duration: 0.3\ncontroller: {sampling: step}\n")
    board = scenario("duration: 0.3\ncontroller: {rate: 1000}\n")
    assert plain.flight_computer is None and board.flight_computer is not None
    a, b = _fly(plain), _fly(board)
    np.testing.assert_array_equal(a.x, b.x)
    np.testing.assert_array_equal(a.thrust_cmd, b.thrust_cmd)


def test_without_an_estimator_the_law_sees_the_measurements(tmp_path):
    """Positions as last measured, their velocities by differences, attitude and rate measured."""
    s = scenario("duration: 0.2\ncontroller: {rate: 100}\n"
                 "sensors: {position: {rate: 100, std: [0.01, 0.01]}, attitude: {std: 0.001}}\n", tmp_path)
    run_loaded(s)
    log = read_log(s.log)
    law = law_for(s).inner
    X, Z = log.signal("measured_X"), log.signal("measured_Z")
    assert np.all(np.diff(X[:10]) == 0) and X[10] != X[9]            # held between measurements
    assert np.std(X - log.steps.x[:, 0]) == pytest.approx(0.01, rel=0.5)
    for k in (20, 50, 100):
        seen = np.array([X[k], (X[k] - X[k - 10]) / 0.01, Z[k], (Z[k] - Z[k - 10]) / 0.01,
                         log.signal("measured_theta")[k], log.steps.x[k, 5]])    # θ̇ unmeasured: true
        t = np.array([k * s.timestep])
        _, x_ref, u_ff = law.reference(t)
        np.testing.assert_allclose(log.steps.u[k], u_ff[0] - law._gains(t)[0] @ (seen - x_ref[0]),
                                   rtol=0, atol=1e-9)


@pytest.mark.parametrize("text, field, words", [
    ("controller: {rate: 300}", "controller.rate", "divides by"),
    ("controller: {rate: 2000}", "controller.rate", "at most the physics rate"),
    ("controller: {delay: 0.0015}", "controller.delay", "whole physics steps"),
    ("controller: {rate: 100, sampling: continuous}", "controller.sampling", "set sampling: step"),
    ("estimator: {type: kalman}", "estimator", "needs sensors"),
    ("sensors: {position: {rate: 70, std: [0.1, 0.1]}}", "sensors.position.rate", "divides by"),
    ("sensors: {position: {std: 0.1}}", "sensors.position.std", "expected"),
    ("controller: {gain: discrete, integral: true}", "controller.integral", "not with gain: discrete"),
])
def test_flight_computer_fields_that_cannot_fly_are_one_line(text, field, words):
    with pytest.raises(ScenarioError) as error:
        scenario("duration: 1.0\n" + text + "\n")
    assert field in str(error.value) and words in str(error.value) and "\n" not in str(error.value)


ALL_ON = """
duration: 1.0
trajectory: {type: figure_eight}
controller: {rate: 250, delay: 0.008, gain: discrete}
sensors:
  position: {rate: 100, std: [0.002, 0.003], bias: [0.001, 0.0], seed: 3}
  attitude: {rate: 500, std: 0.002, bias_walk: 0.001, seed: 4}
  rate: {std: 0.01, bias: 0.002, seed: 5}
estimator: {type: kalman}
disturbances:
  - {type: dryden, intensity: [0.3, 0.2], scale_lengths: [5.0, 2.0], airspeed: 3.0, seed: 6}
  - {type: white_force, std: [0.02, 0.02], seed: 7}
"""


def test_a_run_with_everything_on_replays_bit_for_bit_and_its_sweep_row_is_the_run(tmp_path):
    s = scenario(ALL_ON, tmp_path)
    result = run_loaded(s)
    assert result.outcome.status == "completed"
    assert verify(s.log, open_log(s.log)).endswith("every other record equal to the log this run writes")
    # The same scenario in a sweep of three seeds: sample 0's row is this run's numbers.
    from planquad.experiments.sweep import run_shard

    sweep = s.with_overrides({"sweep": {"grid": {"disturbances.seed": [6, 8, 9]}}})
    columns = run_shard(sweep, ["disturbances.seed"], np.array([[6.0], [8.0], [9.0]]), 0)
    single = s.with_overrides({f"sensors.{c}.seed": 6 for c in ("position", "attitude", "rate")}
                              | {"disturbances[1].seed": 6, "log": str(tmp_path / "six.mcap")})
    alone = run_loaded(single).summary
    assert columns["rms_position_error"][0] == alone.error.rms_position_error
    assert columns["max_position_error"][0] == alone.error.max_position_error
    assert len(set(columns["rms_position_error"].tolist())) == 3      # the seeds draw other sensors and gusts
