"""The closed loop in MuJoCo: the paper's Case A and Case B, the callback's lifetime."""

import dataclasses

import mujoco
import numpy as np
import pytest

from conftest import NOMINAL, PAPER_LAG, PAPER_WEIGHTS, TABLE1_REAL
from planquad.controllers.tracking import TrackingLaw
from planquad.reference.inversion import state_from_flat
from planquad.controllers.schedule import GainSchedule
from planquad.sim.metrics import TrackingStats
from planquad.sim.plant import build_plant
from planquad.sim.records import STEP_FIELDS, StepBlock
from planquad.sim.continuous import StageCallback, simulate
from planquad.sim.hooks import control_callback
from planquad.reference.shapes import Circle

CASE_A_TOL = 1e-9          # m over 20 s at 1 ms with RK4: the paper's "perfect tracking"
CASE_B_BOUND = (0.15, 0.22)  # m, max position error of FF + LQR (measured 0.186 m)


def _run(plant, law, trajectory, *, steps=20_000, x0=None, bound=1e3, block_steps=1000, native=None):
    blocks = []
    stats = TrackingStats()

    def sink(block):
        blocks.append(block)
        stats.update(block)

    if x0 is None:
        x0 = state_from_flat(trajectory.flat(0.0, 4), law.nominal)
    outcome = simulate(plant, law, n_steps=steps, x0=x0, max_position_error=bound, sink=sink,
                       block_steps=block_steps, native=native)
    return outcome, StepBlock.concat(blocks), stats


def _case_b_law(spacing=0.05, feedback=True):
    trajectory = Circle()
    gains = GainSchedule(trajectory, NOMINAL, PAPER_WEIGHTS, spacing=spacing) if feedback else None
    return TrackingLaw(trajectory, NOMINAL, gains), trajectory


def test_case_a_tracks_perfectly():
    trajectory = Circle()
    outcome, steps, stats = _run(build_plant(NOMINAL, None), TrackingLaw(trajectory, NOMINAL, None),
                                 trajectory)
    assert outcome.status == "completed" and len(steps) == 20_000
    assert stats.summary()["max_position_error"] <= CASE_A_TOL
    np.testing.assert_array_equal(steps.t, np.arange(20_000) * 1e-3)


def test_case_b_feedback_keeps_the_error_bounded():
    law, trajectory = _case_b_law()
    outcome, _, stats = _run(build_plant(TABLE1_REAL, PAPER_LAG), law, trajectory)
    assert outcome.status == "completed"
    assert CASE_B_BOUND[0] < stats.summary()["max_position_error"] < CASE_B_BOUND[1]


def test_case_b_feedforward_only_leaves_the_trajectory():
    law, trajectory = _case_b_law(feedback=False)
    outcome, _, stats = _run(build_plant(TABLE1_REAL, PAPER_LAG), law, trajectory)
    assert stats.summary()["max_position_error"] > 1.0


def test_gain_interpolation_does_not_change_tracking():
    """Knots every 50 ms against the exact ARE at every stage time (knots every h/2)."""
    plant = build_plant(TABLE1_REAL, PAPER_LAG)
    coarse, trajectory = _case_b_law(spacing=0.05)
    exact, _ = _case_b_law(spacing=5e-4)
    _, steps_coarse, _ = _run(plant, coarse, trajectory, steps=4000)
    _, steps_exact, _ = _run(plant, exact, trajectory, steps=4000)
    assert np.abs(steps_coarse.x - steps_exact.x).max() < 1e-7


def test_logged_values_are_what_the_law_computes_at_each_step_start():
    law, trajectory = _case_b_law()
    plant = build_plant(TABLE1_REAL, PAPER_LAG)
    _, steps, _ = _run(plant, law, trajectory, steps=300, block_steps=128)
    np.testing.assert_allclose(steps.u, law.evaluate(steps.t, steps.x)[0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(steps.thrust_cmd, law.evaluate(steps.t, steps.x)[1], rtol=0, atol=1e-12)
    # With the lag started at steady state, the first applied thrust is gain × first command.
    np.testing.assert_allclose(steps.thrust[0], PAPER_LAG.gain * steps.thrust_cmd[0], rtol=1e-15)


def test_block_size_does_not_change_the_result():
    law, trajectory = _case_b_law()
    plant = build_plant(TABLE1_REAL, PAPER_LAG)
    _, a, _ = _run(plant, law, trajectory, steps=2500, block_steps=1000)
    _, b, _ = _run(plant, law, trajectory, steps=2500, block_steps=333)
    for field in dataclasses.fields(StepBlock):
        np.testing.assert_array_equal(getattr(a, field.name), getattr(b, field.name))


def test_divergence_stops_the_run_and_keeps_the_steps_before_it():
    law, trajectory = _case_b_law(feedback=False)
    outcome, steps, _ = _run(build_plant(TABLE1_REAL, PAPER_LAG), law, trajectory, bound=1.0)
    assert outcome.status == "diverged" and "exceeds" in outcome.reason
    error = np.hypot(*(steps.x - steps.x_ref)[:, [0, 2]].T)
    assert len(steps) == outcome.steps and error.max() <= 1.0
    assert f"t = {outcome.steps * 1e-3:.4f} s" in outcome.reason


def test_callback_is_installed_only_during_the_run_and_restored_on_error():
    law, trajectory = _case_b_law()
    plant = build_plant(TABLE1_REAL, PAPER_LAG)
    seen = []

    def sink(block):
        seen.append(mujoco.get_mjcb_control())
        if len(seen) == 2:
            raise RuntimeError("sink failed")

    assert mujoco.get_mjcb_control() is None
    with pytest.raises(RuntimeError, match="sink failed"):
        simulate(plant, law, n_steps=5000, x0=np.zeros(6), max_position_error=1e3, sink=sink)
    assert seen[0] is not None
    assert mujoco.get_mjcb_control() is None


def test_exception_inside_the_callback_stops_the_run_with_the_completed_steps():
    law, trajectory = _case_b_law()
    plant = build_plant(TABLE1_REAL, PAPER_LAG)
    blocks = []
    original = StageCallback.__call__

    def failing(self, model, data):
        if data.time > 0.0123:
            raise FloatingPointError("law failed")
        original(self, model, data)

    StageCallback.__call__ = failing
    try:
        with pytest.raises(FloatingPointError):
            simulate(plant, law, n_steps=100, x0=np.zeros(6), max_position_error=1e3,
                     sink=blocks.append, native=False)
    finally:
        StageCallback.__call__ = original
    assert mujoco.get_mjcb_control() is None
    assert len(blocks) == 1 and len(blocks[0]) == 12   # steps 0..11 completed; step 12 failed mid-way


def test_control_callback_restores_a_previous_callback():
    def previous(m, d):
        pass

    mujoco.set_mjcb_control(previous)
    try:
        with control_callback(lambda m, d: None):
            assert mujoco.get_mjcb_control() is not previous
        assert mujoco.get_mjcb_control() is previous
    finally:
        mujoco.set_mjcb_control(None)




@pytest.mark.parametrize("case", ["A", "B"])
def test_native_callback_equals_the_python_law(case):
    if case == "A":
        trajectory = Circle()
        law, plant = TrackingLaw(trajectory, NOMINAL, None), build_plant(NOMINAL, None)
    else:
        law, trajectory = _case_b_law()
        plant = build_plant(TABLE1_REAL, PAPER_LAG)
    out_native, native, stats = _run(plant, law, trajectory, steps=3000, native=True)
    out_python, python, _ = _run(plant, law, trajectory, steps=3000, native=False)
    assert (out_native.law, out_python.law) == ("native", "python")
    for name in STEP_FIELDS:     # one law, two languages: bit for bit
        np.testing.assert_array_equal(getattr(native, name), getattr(python, name), err_msg=name)
    if case == "A":
        assert stats.summary()["max_position_error"] <= CASE_A_TOL


def test_without_a_native_build_the_python_law_runs(monkeypatch):
    import planquad.sim.native as native
    from planquad.errors import NativeUnavailable

    def unavailable():
        raise NativeUnavailable("no compiler (test)")

    monkeypatch.setattr(native, "load", unavailable)
    law, trajectory = _case_b_law()
    outcome, _, _ = _run(build_plant(TABLE1_REAL, PAPER_LAG), law, trajectory, steps=100)
    assert outcome.law == "python"
    with pytest.raises(NativeUnavailable):
        _run(build_plant(TABLE1_REAL, PAPER_LAG), law, trajectory, steps=100, native=True)
