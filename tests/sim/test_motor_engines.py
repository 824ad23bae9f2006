"""Motors with a speed in both engines: Python and native agree bit for bit (with a battery, the
speed and acceleration limits binding, integral action, a gust and a rotor loss), the logs replay
and verify, and a sweep varies motor parameters by path."""

import dataclasses

import numpy as np
import pytest
from twins import assert_same_steps, assert_same_verdicts, continuous_runs, sampled_runs

import planquad
from planquad.errors import NativeUnavailable
from planquad.experiments.assemble import law_for, plant_for
from planquad.scenario.loader import parse_scenario
from planquad.sim.plant import default_vehicle

MOTORS = """
duration: 3.0
trajectory: {type: figure_eight, width: 1.0, height: 0.5, period: 3.0, center: [0.0, 1.0]}
model: {mass: 0.03, gravity: 9.81, inertia: 1.43e-5, arm: 0.030406}
plant:
  mass: 0.032
  actuator: {model: motor, time_constant: 0.03, thrust_coefficient: 4.6e-8, torque_coefficient: 1.56e-9,
             speed_min: 600.0, speed_max: 2300.0, acceleration_max: 2.0e3,
             battery: {voltage: 4.2, voltage_empty: 3.0, capacity: 100.0, efficiency: 0.7}}
controller: {integral: true, lag_compensation: true}
disturbances:
  - {type: gust, force: [0.02, 0.01], start: 1.0, duration: 0.2}
  - {type: rotor_loss, rotor: 2, fraction: 0.05, at: 2.0}
"""


def _scenario(text=MOTORS):
    return parse_scenario(text, source="motors.yaml", defaults=default_vehicle())


def test_continuous_python_and_native_agree_with_motors():
    s = _scenario()
    law = law_for(s)
    plant = plant_for(s, law)
    runs = continuous_runs(s, law, plant, block_steps=700)
    (native, a), (python, b) = runs[True], runs[False]
    assert (native.law, python.law, native.status) == ("native", "python", "completed")
    assert a.saturated.any()                                    # the speed limit binds
    assert (np.abs(np.diff(a.motor[:, :2], axis=0)) > 0.999 * 2.0e3 * s.timestep).any()   # so does the rate limit
    assert a.motor[-1, 8] > 0 and a.motor[-1, 7] < 4.2          # charge drawn, voltage sagging
    assert_same_steps(a, b, ("motor",))


@pytest.mark.parametrize("record", [True, False])
def test_sampled_python_and_native_agree_with_motors(record):
    """S plants with their own motors (one diverges: too weak to fly), held over each step."""
    s = _scenario()
    law = law_for(s)
    tau = [0.03, 0.025, 0.035, 0.03]
    k_T = [4.6e-8, 4.8e-8, 4.7e-8, 1.0e-8]
    plants = [plant_for(dataclasses.replace(s, actuator=dataclasses.replace(s.actuator, time_constant=t,
                                                                           thrust_coefficient=k)),
                        law, artefacts=False) for t, k in zip(tau, k_T)]
    results = sampled_runs(s, law, plants, ("x", "u", "cmd", "thrust", "motor", "alive"), record=record,
                           block_steps=600)
    (loop_n, blocks_n), (loop_p, blocks_p) = results[True], results[False]
    assert_same_verdicts(loop_n, loop_p)
    assert (loop_n.diverged_step >= 0).tolist() == [False, False, False, True]
    assert loop_n.stats.saturated.max() > 0
    for a, b in zip(blocks_n, blocks_p):
        if a is not None:
            for x, y in zip(a, b):
                np.testing.assert_array_equal(x, y)


@pytest.mark.parametrize("sampling", ["continuous", "step"])
def test_motor_logs_are_the_same_in_both_paths_and_verify(tmp_path, monkeypatch, sampling):
    import planquad.sim.native as native_module

    scenario = _scenario().replace(controller={"integral": True, "lag_compensation": True, "sampling": sampling})
    logs = {}
    for native in (True, False):
        path = tmp_path / f"{sampling}_{native}.mcap"
        with monkeypatch.context() as patch:
            if not native:      # no compiler here: the engines fall back to the Python paths
                patch.setattr(native_module, "load", _unavailable)
            result = planquad.fly(scenario, log=path)
            assert result.summary.law == ("native" if native else "python")
            report = planquad.replay(path)
            assert report.verified, report.message
        logs[native] = path
    a, b = (planquad.read_log(logs[n]) for n in (True, False))
    assert a.motor_names == ("omega_1", "omega_2", "omega_cmd_1", "omega_cmd_2", "torque_1", "torque_2",
                             "yaw_torque", "voltage", "charge", "current")
    assert_same_steps(a.steps, b.steps, ("motor",))
    np.testing.assert_array_equal(a.motor("torque_1"), 1.56e-9 * (a.motor("omega_1") * a.motor("omega_1")))


def _unavailable():
    raise NativeUnavailable("no compiler (the test's)")


def test_a_sweep_varies_motor_parameters_by_path():
    s = _scenario().replace(duration=1.0, disturbances=[])
    spec = {"samples": 6, "seed": 3, "vary": {"plant.actuator.time_constant": {"uniform": [0.02, 0.06]},
                                               "plant.actuator.thrust_coefficient": {"uniform": [4.2e-8, 5.0e-8]}}}
    result = planquad.sweep(s, spec)
    taus = result.columns["plant.actuator.time_constant"]
    assert len(set(taus.tolist())) == 6 and result.ok.all()
    # Each sample equals its own scenario flown alone (sampled engine, held over each step).
    one = s.with_overrides({"plant.actuator.time_constant": float(taus[2]),
                            "plant.actuator.thrust_coefficient": float(result.columns["plant.actuator.thrust_coefficient"][2]),
                            "controller.sampling": "step"})
    alone = planquad.fly(one)
    assert alone.summary.error.max_position_error == result.columns["max_position_error"][2]
