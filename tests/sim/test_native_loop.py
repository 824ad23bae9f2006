"""The C loop over physics steps (planquad/sim/native/loop.c) against SampledLoop's per-step
path (one Python call of the native per-step work and one of Batch.step a step), bit for bit.

One physics step of the loop against Batch.step itself (states and warnings, a diverging sample,
any thread's data); random scenarios with and without a flight computer (rates, delays, sensors,
the EKF, sensor noise, forces, rotor lag, saturation), S = 1 and S = 37 on threads down to one
sample each, blocks cut anywhere: every record, signal, verdict, reason, metric, the batch's
states and warnings and the flight computer's running state compared as int64 views; a
checkpoint taken with either path resumed with the other; samples aborted mid-block and a
diverging sample; a failing controller mid-block; a log written by the per-step path verifies
with the loop. On threads the per-sample work of the built-in law and of the flight computer runs
in the threads' chunks beside the mj_steps (loop.c's fused steps): S = 37 and 200 on 2 threads,
EKF on, against the unfused loop and the per-step path, and a filter going non-finite mid-block
stopping both at the same step with the same error.
"""

import numpy as np
import pytest

from planquad.errors import NativeUnavailable
from planquad.experiments.assemble import initial_state, law_for, plant_for
from planquad.scenario.loader import parse_scenario
from planquad.sim.plant import default_vehicle
from planquad.sim.sampled import SampledLoop
from sim.test_flight_native import _random_scenario, _sample_sensors


def _bits(a):
    a = np.asarray(a)
    return a if a.dtype == bool else np.ascontiguousarray(a, dtype=np.float64).view(np.int64)


def _law_scenario(rng):
    """A scenario without a flight computer: the law sampled at the physics rate."""
    lines = ["duration: 0.6", "plant: {mass: 0.5, gravity: 1.05, inertia: 1.7, arm: 1.01, "
             f"actuator: {{time_constant: 0.001, gain: 0.995{', thrust_max: 0.45' if rng.random() < 0.3 else ''}}}}}",
             f"controller: {{sampling: step, integral: {str(rng.random() < 0.4).lower()}}}"]
    if rng.random() < 0.6:
        lines.append("disturbances:\n  - {type: sensor_noise, std: [0.001, 0.002, 0.001, 0.002, 0.001, 0.003], "
                     f"seed: {int(rng.integers(0, 100))}}}\n  - {{type: white_force, std: [0.02, 0.01], "
                     f"seed: {int(rng.integers(0, 100))}}}")
    text = "\n".join(lines) + "\n"
    return parse_scenario(text, source="random.yaml", defaults=default_vehicle()), text


def _fly(plants, law, x0, disturbances, sensors, *, loop, record, n_steps, block_steps, bound=1.0,
         nthread=1, stop=None, checkpoint=None, fuse=True):
    sampled = SampledLoop(plants, law, x0, max_position_error=bound, disturbances=disturbances, native=True,
                          record=record, sensors=sensors, nthread=nthread, loop=loop)
    if loop:
        sampled.loop.set_threads(nthread, per_thread=1)
        sampled.loop.ctx.fuse = int(fuse)
    if checkpoint is not None:
        sampled.restore(checkpoint)
    blocks = []

    def keep(b):
        if b.x is not None:
            blocks.append([a.copy() for a in (b.x, b.u, b.cmd, b.thrust, b.saturated, b.alive)]
                          + [None if b.signals is None else b.signals.copy()])
    status = sampled.run(n_steps, keep, block_steps=block_steps, stop=stop)
    return sampled, blocks, status


def _same(a, b, text=""):
    (loop_a, blocks_a), (loop_b, blocks_b) = a, b
    np.testing.assert_array_equal(loop_a.diverged_step, loop_b.diverged_step, err_msg=text)
    assert loop_a.reasons == loop_b.reasons, text
    for name in ("sum_sq", "max_abs", "final", "max_position", "peak", "saturated", "steps"):
        np.testing.assert_array_equal(_bits(getattr(loop_a.stats, name)), _bits(getattr(loop_b.stats, name)),
                                      err_msg=f"{name}\n{text}")
    np.testing.assert_array_equal(_bits(loop_a.batch.state), _bits(loop_b.batch.state), err_msg=text)
    np.testing.assert_array_equal(loop_a.batch.warning, loop_b.batch.warning, err_msg=text)
    assert len(blocks_a) == len(blocks_b)
    for x, y in zip(blocks_a, blocks_b):
        for field, p, q in zip(("x", "u", "cmd", "thrust", "saturated", "alive", "signals"), x, y):
            if p is None or q is None:
                assert p is None and q is None, field
                continue
            np.testing.assert_array_equal(_bits(p), _bits(q), err_msg=f"{field}\n{text}")
    if hasattr(loop_a.law, "state"):
        state_a, state_b = loop_a.law.state(), loop_b.law.state()
        assert state_a.keys() == state_b.keys()
        for key in state_a:
            np.testing.assert_array_equal(_bits(state_a[key]), _bits(state_b[key]), err_msg=key)


def test_one_step_of_the_loop_is_batch_step_bit_for_bit():
    """States and warnings (Batch keeps mjWarningStat's [last info, count]), a sample whose state
    is not finite among them, each thread's mjData, any slice."""
    s, _ = _law_scenario(np.random.default_rng(0))
    law = law_for(s)
    S = 37
    plants = [plant_for(s.with_overrides({"plant.mass": 0.3 + 0.02 * i}), law, artefacts=False) for i in range(S)]
    sampled = SampledLoop(plants, law, initial_state(s), max_position_error=1.0, disturbances=[s.disturbances] * S,
                          native=True, loop=True)
    sampled.loop.set_threads(3, per_thread=1)
    rng = np.random.default_rng(1)
    batch, lib, ctx = sampled.batch, sampled.loop.module.lib, sampled.loop.ctx
    qvel, ctrl = batch.bind("qvel"), batch.bind("ctrl")
    qvel[:] += rng.normal(0, 0.5, qvel.shape)
    ctrl[:] = rng.uniform(0.0, 1.5, ctrl.shape)
    qvel[5, 1] = np.nan
    qvel[20, 0] = 1e200
    for _ in range(4):
        state, warning = batch.state.copy(), batch.warning.copy()
        batch.step()
        want_state, want_warning = batch.state.copy(), batch.warning.copy()
        batch.state[:], batch.warning[:] = state, warning
        for t, (lo, hi) in enumerate(((0, 11), (11, 12), (12, 37))):
            lib.planquad_loop_physics(ctx, t, lo, hi)
        np.testing.assert_array_equal(_bits(batch.state), _bits(want_state))
        np.testing.assert_array_equal(batch.warning, want_warning)
    assert want_warning[5, :, 1].any() and want_warning[20, :, 1].any() and not want_warning[0].any()


@pytest.mark.parametrize("seed", range(16))
def test_the_loop_is_the_per_step_path_bit_for_bit(seed):
    rng = np.random.default_rng(100 + seed)
    s, text = _law_scenario(rng) if seed % 4 == 0 else _random_scenario(rng)
    law = law_for(s)
    S = 37 if seed % 3 == 1 else 1
    plants = [plant_for(s.with_overrides({"plant.mass": float(rng.uniform(0.45, 0.55))}), law, artefacts=False)
              for _ in range(S)]
    x0 = initial_state(s) + rng.normal(0, 0.02, (S, 6)) * (rng.random() < 0.7)
    sensors = _sample_sensors(rng, s.sensors, S) if hasattr(law, "bind") else None
    block_steps = int(rng.integers(37, 400))
    record = seed % 5 != 4
    runs = {loop: _fly(plants, law, x0, [s.disturbances] * S, sensors, loop=loop, record=record,
                       n_steps=s.n_steps, block_steps=block_steps, nthread=2 if S > 1 else 1)[:2]
            for loop in (True, False)}
    assert runs[True][0].loop is not None and runs[False][0].loop is None
    assert runs[False][0].not_loop_because == "loop=False"
    _same(runs[True], runs[False], text)


@pytest.mark.parametrize("first, then", [(True, False), (False, True)])
def test_a_checkpoint_of_either_path_goes_on_in_the_other_bit_for_bit(first, then):
    s, text = _random_scenario(np.random.default_rng(7))
    law = law_for(s)
    S = 5
    plants = [plant_for(s, law, artefacts=False) for _ in range(S)]
    x0 = initial_state(s) + np.random.default_rng(8).normal(0, 0.02, (S, 6))
    whole = _fly(plants, law, x0, [s.disturbances] * S, None, loop=True, record=True, n_steps=s.n_steps,
                 block_steps=70, nthread=2)
    calls = iter(range(100))
    part = _fly(plants, law, x0, [s.disturbances] * S, None, loop=first, record=True, n_steps=s.n_steps,
                block_steps=70, nthread=2, stop=lambda: next(calls) == 3)
    assert part[2] == "interrupted"
    rest = _fly(plants, law, x0, [s.disturbances] * S, None, loop=then, record=True, n_steps=s.n_steps,
                block_steps=70, nthread=2, checkpoint=part[0].checkpoint())
    assert rest[2] == "completed"
    _same((rest[0], part[1] + rest[1]), whole[:2], text)


def test_samples_aborted_mid_block_and_a_diverging_one_alike():
    """A tight abort bound that stops samples inside blocks, one sample started with a huge speed
    (non-finite, MuJoCo warnings); after every sample has failed the run ends early alike."""
    s, text = _law_scenario(np.random.default_rng(3))
    law = law_for(s)
    S = 37
    plants = [plant_for(s, law, artefacts=False) for _ in range(S)]
    x0 = initial_state(s) + np.random.default_rng(4).normal(0, 0.05, (S, 6))
    x0[11, 1] = 1e160
    runs = {loop: _fly(plants, law, x0, [s.disturbances] * S, None, loop=loop, record=True, n_steps=s.n_steps,
                       block_steps=150, bound=0.02, nthread=2)[:2] for loop in (True, False)}
    diverged = runs[True][0].diverged_step
    assert (diverged >= 0).sum() > 3 and diverged[11] == 0 and (diverged % 150 != 0).any()
    _same(runs[True], runs[False], text)


def test_a_controller_failing_mid_block_fails_the_loop_as_the_per_step_path():
    pytest.importorskip("numba")
    from sim.test_compiled_engines import Failing, _scenario

    from planquad.errors import ControllerError

    s = _scenario("duration: 1.0\nplant: {mass: 0.5}\n")
    law = law_for(s, Failing(0.25))
    plants = [plant_for(s, law, artefacts=False) for _ in range(3)]
    seen = {}
    for loop in (True, False):
        sampled = SampledLoop(plants, law, initial_state(s), max_position_error=1.0,
                              disturbances=[s.disturbances] * 3, native=True, loop=loop)
        assert (sampled.loop is not None) == loop
        with pytest.raises(ControllerError) as error:
            sampled.run(s.n_steps, lambda block: None, block_steps=100)
        seen[loop] = str(error.value), _bits(sampled.partial.x).tolist(), _bits(sampled.batch.state).tolist()
    assert seen[True] == seen[False]
    assert "(step 250)" in seen[True][0] and len(seen[True][1]) == 50


EKF_TEXT = ("duration: {duration}\ncontroller: {{rate: 100, delay: 0.01, integral: true}}\n"
            "sensors: {{position: {{rate: 100, std: [0.002, 0.002], seed: 1}}, "
            "attitude: {{rate: 500, std: 0.002, seed: 2}}, "
            "rate: {{rate: 500, std: 0.005, bias_walk: 0.01, seed: 3}}}}\n"
            "estimator: {{type: kalman, gyro_bias: true, model_error: true}}\n"
            "plant: {{actuator: {{time_constant: 0.001, gain: 0.995}}}}\n"
            "disturbances: [{{type: sensor_noise, std: [0.001, 0.002, 0.001, 0.002, 0.001, 0.003], "
            "seed: 4}}, "
            "{{type: white_force, std: [0.01, 0.01], seed: 5}}]\n")


@pytest.mark.parametrize("S, seed", [(37, 0), (37, 1), (200, 2)])
def test_fused_threads_are_the_unfused_loop_and_the_per_step_path_bit_for_bit(S, seed):
    """The flight computer with sensors and the EKF (and the built-in law) on 2 threads, chunks down
    to a few samples, blocks cut anywhere: the fused loop against the unfused one and the per-step
    path, every record, signal, verdict, metric and running state as int64 views."""
    rng = np.random.default_rng(300 + seed)
    for s in (parse_scenario(EKF_TEXT.format(duration=0.4), source="ekf.yaml", defaults=default_vehicle()),
              _law_scenario(rng)[0]):
        law = law_for(s)
        plants = [plant_for(s.with_overrides({"plant.mass": float(rng.uniform(0.4, 0.6))}), law,
                            artefacts=False) for _ in range(S)]
        x0 = initial_state(s) + rng.normal(0, 0.02, (S, 6))
        flight = hasattr(law, "bind")
        if not flight:
            x0[S // 3, 1] = 1e3       # a sample that diverges
        sensors = _sample_sensors(rng, s.sensors, S) if flight else None
        block_steps = int(rng.integers(37, 150))
        runs = [_fly(plants, law, x0, [s.disturbances] * S, sensors, loop=loop, record=seed != 1,
                     n_steps=s.n_steps, block_steps=block_steps, nthread=2, fuse=fuse)[:2]
                for loop, fuse in ((True, True), (True, False), (False, False))]
        assert runs[0][0].loop.ctx.fuse == 1 and runs[1][0].loop.ctx.fuse == 0
        _same(runs[0], runs[1], f"flight {flight}")
        _same(runs[0], runs[2], f"flight {flight}")


def test_a_filter_failing_mid_block_stops_the_fused_loop_where_the_per_step_path_stops():
    """A sample whose state runs away makes its filter non-finite mid-block: the fused loop on 2
    threads, the unfused loop and the per-step path raise the same error at the same step, with the
    same steps before it kept and the same batch state."""
    from planquad.errors import ControllerError

    s = parse_scenario(EKF_TEXT.format(duration=1.0), source="ekf.yaml", defaults=default_vehicle())
    law = law_for(s)
    S = 37
    plants = [plant_for(s, law, artefacts=False) for _ in range(S)]
    x0 = initial_state(s) + np.random.default_rng(9).normal(0, 0.02, (S, 6))
    x0[23, 1] = 1e160
    seen = {}
    for loop, fuse in ((True, True), (True, False), (False, False)):
        sampled = SampledLoop(plants, law, x0, max_position_error=1.0, disturbances=[s.disturbances] * S,
                              native=True, loop=loop)
        if loop:
            sampled.loop.set_threads(2, per_thread=1)
            sampled.loop.ctx.fuse = int(fuse)
        blocks = []
        with pytest.raises(ControllerError) as error:
            sampled.run(s.n_steps, lambda b: blocks.append(_bits(b.x).copy()), block_steps=70)
        seen[loop, fuse] = (str(error.value), [b.tolist() for b in blocks],
                            _bits(sampled.batch.state).tolist(), sampled.batch.warning.tolist())
    assert seen[True, True] == seen[True, False] == seen[False, False]
    step = int(seen[True, True][0].split("at step ")[1].split()[0])
    assert step % 70 != 0 and step > 0, seen[True, True][0]


def test_where_the_loop_cannot_run_it_says_why(monkeypatch):
    s = parse_scenario("duration: 0.1\ncontroller: {sampling: step}\n", source="s.yaml", defaults=default_vehicle())
    law = law_for(s)
    plants = [plant_for(s, law, artefacts=False)]
    python = SampledLoop(plants, law, initial_state(s), max_position_error=1.0, disturbances=[s.disturbances],
                         native=False)
    assert python.loop is None and python.not_loop_because == "the per-step work runs in Python"
    monkeypatch.setenv("PLANQUAD_STEP_LOOP", "python")
    forced = SampledLoop(plants, law, initial_state(s), max_position_error=1.0, disturbances=[s.disturbances])
    assert forced.loop is None and forced.not_loop_because == "PLANQUAD_STEP_LOOP=python"
    with pytest.raises(NativeUnavailable, match="PLANQUAD_STEP_LOOP=python"):
        SampledLoop(plants, law, initial_state(s), max_position_error=1.0, disturbances=[s.disturbances], loop=True)


def test_a_log_the_per_step_path_wrote_verifies_with_the_loop(tmp_path, monkeypatch):
    """The flight computer with sensors, the EKF and a white force: written one Python call a step,
    verified by re-simulation through the loop (and the loop's own log too)."""
    from planquad.experiments.replay import verify
    from planquad.experiments.run import run_loaded
    from planquad.logs.reader import open_log

    text = ("duration: 0.3\ncontroller: {rate: 100, delay: 0.01}\n"
            "sensors: {position: {rate: 100, std: [0.002, 0.002], seed: 1}, rate: {rate: 500, std: 0.005, seed: 3}}\n"
            "estimator: {type: kalman}\nplant: {actuator: {time_constant: 0.001, gain: 0.995}}\n"
            "disturbances: [{type: white_force, std: [0.01, 0.01], seed: 5}]\n")
    for name, env in (("per_step", "python"), ("loop", None)):
        s = parse_scenario(text, source="s.yaml", defaults=default_vehicle()).with_overrides(
            {"log": str(tmp_path / f"{name}.mcap")})
        if env:
            monkeypatch.setenv("PLANQUAD_STEP_LOOP", env)
        run_loaded(s)
        monkeypatch.delenv("PLANQUAD_STEP_LOOP", raising=False)
        assert verify(s.log, open_log(s.log)).startswith(f"{s.log}: verified")
