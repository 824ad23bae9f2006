"""controller.sampling: step — the law held over each step, in a mujoco Batch of one."""

import mujoco
import numpy as np
import pytest

from conftest import REPO
from planquad.errors import ScenarioError
from planquad.sim.plant import default_vehicle
from planquad.logs.reader import read_log
from planquad.sim.records import StepBlock
from planquad.experiments.replay import verify
from planquad.logs.reader import open_log
from planquad.experiments.assemble import initial_state, law_for, plant_for
from planquad.experiments.run import run_loaded
from planquad.scenario.loader import load_resolved
from planquad.sim.sampled import SampledLoop, simulate_sampled
from planquad.scenario.loader import parse_scenario

CASE_B = REPO / "scenarios" / "case_b.yaml"
ZOH_TOLERANCE = 0.01    # relative: holding the law over 1 ms moves Case B's error by well under 1 %


def scenario(text: str):
    return parse_scenario(text, source="s.yaml", defaults=default_vehicle())


def test_step_sampling_is_the_zero_order_hold_of_the_law():
    """Each step's command is the law at the step's start, and the states are what MuJoCo makes
    of holding it: re-stepping a plain MjData with the logged commands gives the same states."""
    s = scenario("duration: 0.5\nplant: {mass: 0.5, gravity: 1.05, inertia: 1.7, arm: 1.01, "
                 "actuator: {time_constant: 0.001, gain: 0.995}}\n")
    blocks = []
    outcome = simulate_sampled(plant_for(s), law_for(s), n_steps=s.n_steps, x0=initial_state(s),
                               max_position_error=10.0, sink=blocks.append)
    steps = StepBlock.concat(blocks)
    assert outcome.status == "completed" and outcome.law == "native" and len(steps) == 500
    law = law_for(s)
    np.testing.assert_allclose(steps.u, law.evaluate(steps.t, steps.x)[0], rtol=0, atol=1e-12)
    plant = plant_for(s)
    data = mujoco.MjData(plant.model)
    plant.set_state(data, initial_state(s), law.initial_command(initial_state(s)))
    for k in range(len(steps)):
        np.testing.assert_array_equal(plant.state(data), steps.x[k])
        data.ctrl[plant.index.actuators] = steps.thrust_cmd[k]
        mujoco.mj_step(plant.model, data)


def test_case_b_in_step_sampling_is_close_to_the_continuous_law(tmp_path):
    base = load_resolved(CASE_B)

    step = base.with_overrides({"controller.sampling": "step"})
    continuous = run_loaded(base, log_path=tmp_path / "c.mcap")
    sampled = run_loaded(step, log_path=tmp_path / "s.mcap")
    a, b = (r.summary["error"]["max_position_error"] for r in (continuous, sampled))
    assert sampled.summary["law"] == "native" and sampled.summary["controller"]["sampling"] == "step" and sampled.outcome.status == "completed"
    assert abs(a - b) < ZOH_TOLERANCE * a
    assert 0.18 < b < 0.19      # the paper's Case B figure, 0.1865 m continuous


def test_a_step_sampled_log_replays_bit_for_bit(tmp_path):
    s = scenario("duration: 1.0\ncontroller: {sampling: step, integral: true}\n"
                 "plant: {mass: 0.5, gravity: 1.05, inertia: 1.7, arm: 1.01, "
                 "actuator: {time_constant: 0.001, gain: 0.995}}\n"
                 "disturbances:\n  - {type: random_force, std: [0.05, 0.05], seed: 3}\n"
                 "  - {type: sensor_noise, std: [0.001, 0.001, 0.001, 0.001, 0.001, 0.001]}\n"
                 "  - {type: rotor_loss, rotor: 1, fraction: 0.2, at: 0.4}\n")
    result = run_loaded(s, log_path=tmp_path / "r.mcap")
    assert result.outcome.status == "completed"
    assert "verified: all 1000 logged steps" in verify(result.log_path, open_log(result.log_path))


def test_a_diverging_step_run_keeps_the_steps_before_it(tmp_path):
    s = scenario("duration: 2.0\ncontroller: {sampling: step}\nabort: {position_error: 0.5}\n"
                 "plant: {mass: 0.5, gravity: 1.05, inertia: 0.001, arm: 1.01, "
                 "actuator: {time_constant: 0.001, gain: 0.995}}\n")
    result = run_loaded(s, log_path=tmp_path / "d.mcap")
    assert result.outcome.status == "diverged" and "mjWARN_BADQACC" in result.outcome.reason
    log = read_log(tmp_path / "d.mcap")
    assert len(log.steps) == result.outcome.steps > 0 and np.isfinite(log.steps.x).all()


def test_a_samples_numbers_do_not_depend_on_its_batch_mates():
    """The loop's arithmetic is elementwise: sample 1 alone equals sample 1 among others."""
    s = scenario("duration: 0.3\nplant: {mass: 0.5, gravity: 1.05, inertia: 1.7, arm: 1.01}\n")
    import dataclasses

    plants = [plant_for(dataclasses.replace(s, plant=dataclasses.replace(s.plant, mass=m)))
              for m in (0.4, 0.7, 1.3)]
    law, x0 = law_for(s), initial_state(s)

    def states(group):
        loop = SampledLoop(group, law, x0, max_position_error=10.0, disturbances=[s.disturbances] * len(group))
        blocks = []
        loop.run(s.n_steps, blocks.append)
        return np.concatenate([b.x for b in blocks])

    together, alone = states(plants), states(plants[1:2])
    np.testing.assert_array_equal(together[:, 1], alone[:, 0])


def test_the_adaptive_law_in_step_sampling_is_close_to_the_continuous_one(tmp_path):

    base = load_resolved(REPO / "scenarios" / "case_b_adaptive.yaml").replace(duration=4.0)
    step = base.with_overrides({"controller.sampling": "step"})
    a, b = (run_loaded(s, log_path=tmp_path / f"{s.controller.sampling}.mcap").summary["error"]
            for s in (base, step))
    assert abs(a["max_position_error"] - b["max_position_error"]) < ZOH_TOLERANCE * a["max_position_error"]
    assert abs(a["rms_position_error"] - b["rms_position_error"]) < ZOH_TOLERANCE * a["rms_position_error"]


def test_an_unknown_sampling_is_refused():
    with pytest.raises(ScenarioError, match="controller.sampling: expected one of"):
        scenario("controller: {sampling: sometimes}\n")


@pytest.mark.parametrize("law", ["integral: true", "adaptation: true"])
def test_native_step_law_equals_the_numpy_loop_bit_for_bit(law):
    """Integral action or adaptation, saturating rotors, forces, sensor noise, a rotor loss and a
    diverging sample: the C law (planquad/native_law.c) and the numpy loop agree on every bit."""
    pytest.importorskip("cffi")
    from planquad.errors import NativeUnavailable

    s = scenario(f"duration: 1.0\ncontroller: {{{law}}}\nabort: {{position_error: 0.3}}\n"
                 "plant: {mass: 0.5, gravity: 1.05, inertia: 1.7, arm: 1.01, "
                 "actuator: {time_constant: 0.001, gain: 0.995, thrust_max: 0.6}}\n"
                 "disturbances:\n  - {type: random_force, std: [0.05, 0.05], seed: 1}\n"
                 "  - {type: sensor_noise, std: [0.001, 0.001, 0.001, 0.001, 0.001, 0.001]}\n"
                 "  - {type: rotor_loss, rotor: 2, fraction: 0.3, at: 0.4}\n")
    import dataclasses

    plants = [plant_for(dataclasses.replace(s, plant=dataclasses.replace(s.plant, mass=m)))
              for m in (0.5, 0.9, 4.0)]

    def records(native):
        loop = SampledLoop(plants, law_for(s), initial_state(s), max_position_error=0.3,
                           disturbances=[s.disturbances] * 3, native=native)
        blocks = []     # the loop reuses its buffers: copy each block as it comes
        loop.run(s.n_steps, lambda b: blocks.append([np.copy(getattr(b, f)) for f in
                                                     ("x", "u", "cmd", "thrust", "saturated", "alive")]),
                 block_steps=300)
        return loop, blocks

    try:
        native, a = records(True)
    except NativeUnavailable as error:
        pytest.skip(f"no native law here: {error}")
    numpy_loop, b = records(False)
    assert native.native is not None and numpy_loop.native is None
    assert list(native.diverged_step) == list(numpy_loop.diverged_step) and native.diverged_step[2] > 0
    assert native.reasons == numpy_loop.reasons
    quiet = SampledLoop(plants, law_for(s), initial_state(s), max_position_error=0.3,
                        disturbances=[s.disturbances] * 3, native=True, record=False)
    quiet.run(s.n_steps, lambda b: None, block_steps=300)     # a sweep's loop: nothing recorded
    assert quiet.reasons == numpy_loop.reasons
    for loop in (native, quiet):
        for name in ("sum_sq", "max_abs", "final", "max_position", "peak", "saturated", "steps"):
            np.testing.assert_array_equal(getattr(loop.stats, name), getattr(numpy_loop.stats, name))
    assert a[0][4].any()                                     # the rotors saturate
    for x, y in zip(a, b):
        for u, v in zip(x, y):
            np.testing.assert_array_equal(u, v)
