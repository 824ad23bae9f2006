"""A compiled controller runs from C in both engines and gives the Python engines' run, bit for bit.

The same NativeController flown by the native paths (user.c: the kernel inside MuJoCo's
control callback, and between Batch.step calls) and by the Python paths (PythonLaw.step
calling the same kernel from Python), with every disturbance on, its own MuJoCo-integrated
state, signals and saturating rotors: every record, verdict and metric must agree. A
non-finite answer is the same one-line ControllerError on both paths, after the same steps.
"""

import dataclasses
import math

import numpy as np
import pytest
from twins import assert_same_steps, assert_same_verdicts, continuous_runs, sampled_runs
from twins import bits as _bits

from examples.cascaded_native import CascadedNative
from planquad.controllers.compiled import NativeController
from planquad.errors import ControllerError
from planquad.experiments.assemble import initial_state, law_for, plant_for
from planquad.scenario.loader import parse_scenario
from planquad.sim.continuous import simulate
from planquad.sim.plant import default_vehicle
from planquad.sim.sampled import SampledLoop

pytest.importorskip("numba")

EVERYTHING = """
duration: 2.0
plant: {mass: 0.5, gravity: 1.05, inertia: 1.7, arm: 1.01,
        actuator: {time_constant: 0.001, gain: 0.995, thrust_max: 0.5}}
disturbances:
  - {type: wind, force: [0.05, -0.03]}
  - {type: gust, force: [0.3, 0.1], start: 1.0, duration: 0.2}
  - {type: random_force, std: [0.05, 0.05], bandwidth: 2.0, seed: 4}
  - {type: sensor_noise, std: [0.001, 0.002, 0.001, 0.002, 0.001, 0.003], seed: 9}
  - {type: rotor_loss, rotor: 2, fraction: 0.1, at: 1.5}
"""


def pid(t, x, z, flat, x_ref, u_ff, c, thrust, zdot, signals):
    """Feedforward, a PID on Z (its integral z[0]) and a PD on X through the tilt."""
    mass, arm, kp, kd, ki = c[0], c[1], c[2], c[3], c[4]
    e_z = x[2] - x_ref[2]
    force = u_ff[0] - mass * (kp * e_z + kd * (x[3] - x_ref[3]) + ki * z[0])
    tilt = x_ref[4] + 0.3 * (flat[0, 0] - x[0]) + 0.4 * (flat[0, 1] - x[1])
    torque = u_ff[1] - 30.0 * (x[4] - tilt) - 8.0 * (x[5] - x_ref[5])
    thrust[0] = force / 2 + torque / (2 * arm)
    thrust[1] = force / 2 - torque / (2 * arm)
    zdot[0] = e_z
    signals[0] = e_z
    signals[1] = math.hypot(x[0] - x_ref[0], e_z)


class CompiledPID(NativeController):
    states = ("integral_e_z",)
    signals = ("e_z", "position_error")
    kernel = pid

    def __init__(self, scenario, *, kp=6.0, kd=4.0, ki=1.0):
        self.params = {"kp": kp, "kd": kd, "ki": ki}
        self.constants = [scenario.model.mass, scenario.model.arm, kp, kd, ki]

    def initial_states(self, x0):
        return np.array([0.01])


def failing(t, x, z, flat, x_ref, u_ff, c, thrust, zdot, signals):
    """Hover thrust, then a NaN state rate from t = c[0] on."""
    thrust[0] = u_ff[0] / 2
    thrust[1] = u_ff[0] / 2
    zdot[0] = math.nan if t >= c[0] else 0.0


class Failing(NativeController):
    states = ("z",)
    kernel = failing

    def __init__(self, at):
        self.constants = [at]


def raising(t, x, z, flat, x_ref, u_ff, c, thrust, zdot, signals):
    """Hover thrust that it writes, then raises from t = c[0] on (what it wrote must not fly)."""
    thrust[0] = u_ff[0] / 2
    thrust[1] = u_ff[0] / 2
    if t >= c[0]:
        raise ValueError("gain table exhausted")


class Raising(NativeController):
    kernel = raising

    def __init__(self, at):
        self.constants = [at]


def _scenario(text=EVERYTHING):
    return parse_scenario(text, source="everything.yaml", defaults=default_vehicle())




@pytest.mark.parametrize("make", [CompiledPID, CascadedNative])
def test_continuous_native_and_python_paths_agree_with_every_disturbance_on(make):
    s = _scenario()
    law = law_for(s, make(s))
    plant = plant_for(s, law)
    runs = continuous_runs(s, law, plant, block_steps=700)
    (native, steps_n), (python, steps_p) = runs[True], runs[False]
    assert (native.law, python.law) == ("native", "python")
    assert native.status == python.status == "completed" and native.steps == s.n_steps
    assert steps_n.saturated.any()                    # the rotor limit was met
    assert_same_steps(steps_n, steps_p, ("signals",))
    assert steps_n.signals.shape == (s.n_steps, 2) and np.abs(steps_n.signals).max() > 0
    m = len(make.states)
    if m:        # its own states, recorded at each step's start by C as by Python
        assert steps_n.states.shape == (s.n_steps, m) and np.abs(steps_n.states).max() > 0
        np.testing.assert_array_equal(_bits(steps_n.states), _bits(steps_p.states))
    else:
        assert steps_n.states is None and steps_p.states is None


@pytest.mark.parametrize("record", [True, False])
def test_sampled_native_and_python_steps_agree_with_every_disturbance_on(record):
    """S plants, some of which diverge (the verdict) and saturate (the metrics)."""
    s = _scenario()
    law = law_for(s, CompiledPID(s))
    masses = [0.5, 0.45, 0.55, 3.0, 0.05]       # the last two cannot be flown
    plants = [plant_for(dataclasses.replace(s, plant=dataclasses.replace(s.plant, mass=m)), law,
                        artefacts=False) for m in masses]
    results = sampled_runs(s, law, plants, ("x", "u", "cmd", "alive", "signals", "states"), record=record,
                           block_steps=600)
    (loop_n, blocks_n), (loop_p, blocks_p) = results[True], results[False]
    assert_same_verdicts(loop_n, loop_p)
    assert (loop_n.diverged_step >= 0).tolist() == [False, False, False, True, True]
    assert loop_n.stats.saturated.max() > 0
    if record:
        assert np.abs(blocks_n[0][5]).max() > 0         # its integrator moved, and was recorded
        for a, b in zip(blocks_n, blocks_p):
            for x, y in zip(a, b):
                np.testing.assert_array_equal(_bits(x), _bits(y))


def test_a_non_finite_answer_fails_both_continuous_paths_alike():
    s = _scenario("duration: 1.0\nplant: {mass: 0.5}\n")
    law = law_for(s, Failing(0.3))
    plant = plant_for(s, law)
    seen = {}
    for native in (True, False):
        blocks = []
        outcome = simulate(plant, law, n_steps=s.n_steps, x0=initial_state(s), max_position_error=10.0,
                           sink=blocks.append, native=native, block_steps=200)
        assert outcome.status == "failed"         # the run ends, its steps and summary logged
        seen[native] = outcome.reason, outcome.steps, sum(len(b) for b in blocks)
    assert seen[True] == seen[False], seen
    message, steps, kept = seen[True]
    assert "at t = 0.3000 s (step 300): returned a non-finite state_rates (nan at [0, 0])" in message
    assert 0 < kept == steps <= 300


def test_a_non_finite_answer_fails_both_sampled_paths_alike():
    s = _scenario("duration: 1.0\nplant: {mass: 0.5}\n")
    law = law_for(s, Failing(0.25))
    plants = [plant_for(s, law, artefacts=False) for _ in range(3)]
    seen = {}
    for native in (True, False):
        loop = SampledLoop(plants, law, initial_state(s), max_position_error=1.0,
                           disturbances=[s.disturbances] * 3, native=native)
        with pytest.raises(ControllerError) as error:
            loop.run(s.n_steps, lambda block: None, block_steps=100)
        seen[native] = str(error.value), len(loop.partial.x) if loop.partial is not None else 0
    assert seen[True] == seen[False], seen
    assert "at t = 0.2500 s (step 250): returned a non-finite state_rates (nan at [0, 0])" in seen[True][0]
    assert seen[True][1] == 50                 # the block from step 200: its 50 steps before the failure


def test_a_compiled_kernel_that_raises_fails_the_run_in_both_native_engines(capfd):
    """numba cannot carry the exception into C: its entry returns 1, and the run fails there
    with one line (not the hover thrust it had written, not numba's 'Exception ignored')."""
    s = _scenario("duration: 1.0\nplant: {mass: 0.5}\n")
    law = law_for(s, Raising(0.3))
    blocks = []
    outcome = simulate(law=law, plant=plant_for(s, law), n_steps=s.n_steps, x0=initial_state(s),
                       max_position_error=10.0, sink=blocks.append, native=True, block_steps=200)
    assert outcome.status == "failed" and outcome.law == "native"
    assert "at t = 0.3000 s (step 300): its compiled kernel raised an exception" in outcome.reason
    # The kernel raised at the last RK4 stage of step 299 (t = 0.3): its 299 steps before stand.
    assert outcome.steps == sum(len(b) for b in blocks) == 299
    plants = [plant_for(s, law, artefacts=False) for _ in range(2)]
    loop = SampledLoop(plants, law, initial_state(s), max_position_error=1.0, native=True,
                       disturbances=[s.disturbances] * 2)
    with pytest.raises(ControllerError, match=r"at t = 0.3000 s \(step 300\): its compiled kernel raised"):
        loop.run(s.n_steps, lambda block: None, block_steps=100)
    assert "Exception ignored" not in capfd.readouterr().err

