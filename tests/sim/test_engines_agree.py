"""Each engine's Python and native paths give the same run, bit for bit, with everything on.

Every disturbance (wind, gust, random force, sensor noise, rotor loss), integral
action, adaptation and saturating rotors at once: the continuous stage callbacks
(Python and C) and the sampled batch steps (Python and C, including the C twins
of the verdict and the metrics) must agree exactly.
"""

import dataclasses

import numpy as np
import pytest
from twins import assert_same_steps, assert_same_verdicts, continuous_runs, sampled_runs

from planquad.experiments.assemble import law_for, plant_for
from planquad.scenario.loader import parse_scenario
from planquad.sim.plant import default_vehicle

EVERYTHING = """
duration: 3.0
plant: {mass: 0.5, gravity: 1.05, inertia: 1.7, arm: 1.01,
        actuator: {time_constant: 0.001, gain: 0.995, thrust_max: 0.5}}
controller: {integral: true, adaptation: true}
disturbances:
  - {type: wind, force: [0.05, -0.03]}
  - {type: gust, force: [0.3, 0.1], start: 1.0, duration: 0.2}
  - {type: random_force, std: [0.05, 0.05], bandwidth: 2.0, seed: 4}
  - {type: sensor_noise, std: [0.001, 0.002, 0.001, 0.002, 0.001, 0.003], seed: 9}
  - {type: rotor_loss, rotor: 2, fraction: 0.1, at: 2.0}
"""


def _scenario(text=EVERYTHING):
    return parse_scenario(text, source="everything.yaml", defaults=default_vehicle())


def test_continuous_python_and_native_callbacks_agree_with_every_disturbance_on():
    s = _scenario()
    law = law_for(s)
    plant = plant_for(s, law)
    runs = continuous_runs(s, law, plant, block_steps=700)
    (native, steps_n), (python, steps_p) = runs[True], runs[False]
    assert (native.law, python.law) == ("native", "python")
    assert native.status == python.status == "completed" and native.steps == s.n_steps
    assert steps_n.saturated.any()            # the anti-windup and clamping ran
    assert_same_steps(steps_n, steps_p)


@pytest.mark.parametrize("record", [True, False])
def test_sampled_python_and_native_steps_agree_with_every_disturbance_on(record):
    """S plants, some of which diverge (the verdict) and saturate (the metrics)."""
    s = _scenario()
    law = law_for(s)
    masses = [0.5, 0.45, 0.55, 3.0, 0.05]       # the last two cannot be flown

    plants = [plant_for(dataclasses.replace(s, plant=dataclasses.replace(s.plant, mass=m)), law,
                        artefacts=False) for m in masses]
    results = sampled_runs(s, law, plants, ("x", "u", "cmd", "alive"), record=record, block_steps=600)
    (loop_n, blocks_n), (loop_p, blocks_p) = results[True], results[False]
    assert_same_verdicts(loop_n, loop_p)
    assert (loop_n.diverged_step >= 0).tolist() == [False, False, False, True, True]
    assert loop_n.stats.saturated.max() > 0
    if record:
        for a, b in zip(blocks_n, blocks_p):
            for x, y in zip(a, b):
                np.testing.assert_array_equal(x, y)
