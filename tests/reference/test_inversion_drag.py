"""The drag-aware feedforward: against the paper's without drag, its own ODE, scipy, and its fixed point."""

import dataclasses
import math

import numpy as np
import pytest

from bench.bench_drag_ff import SCENARIO, closed_loop
from planquad.reference.feasibility import check
from planquad.reference.inversion import gravity_sensitivity, input_rate_from_flat, reference_from_flat
from planquad.reference.inversion_drag import COMPLEX_STEP, CONVERGED, DragAwareInversion
from planquad.reference.shapes import Circle, FigureEight, Hover
from planquad.scenario.loader import load_resolved
from planquad.vehicle.drag import RotorDrag, state_derivative_with_drag
from planquad.vehicle.params import Vehicle

CRAZYFLIE = Vehicle(mass=0.03, gravity=9.81, inertia=1.4e-5, arm=0.046)
DRAG = RotorDrag(k_d=2.05e-6, k_z=1.5106e-6, thrust_coefficient=4.6e-8)
EIGHT = FigureEight(width=20.0, height=5.0, period=9.5, center=(0.0, 5.0))   # 5.0 m/s mean speed
OPEN_LOOP_TOL = 1e-7     # m over one lap (9.5 s): the drag-aware feedforward alone, solve_ivp rtol 1e-10
CONSISTENCY_TOL = 1e-10  # f(x_ref, u_ff) against d/dt x_ref, relative to the largest rate


def _times(n=801, period=9.5):
    return np.linspace(0.0, period, n)


@pytest.mark.parametrize("trajectory", [Circle(), FigureEight(period=20.0)], ids=repr)   # rotors > 0
@pytest.mark.parametrize("corrections", [0, 1])
def test_without_drag_it_is_the_papers_inversion(trajectory, corrections):
    vehicle = Vehicle(mass=0.5, gravity=1.05, inertia=1.7, arm=1.01)
    inversion = DragAwareInversion(vehicle, RotorDrag(0.0, 0.0, 1e-3), corrections=corrections)
    flat = trajectory.flat(_times(), 6)
    x, u = inversion.reference(flat)
    x0, u0 = reference_from_flat(flat[..., :5], vehicle)
    np.testing.assert_allclose(x, x0, rtol=0, atol=1e-15)
    np.testing.assert_allclose(u, u0, rtol=0, atol=1e-15 * np.max(np.abs(u0)))


def test_hover_needs_the_weight_and_no_tilt_whatever_the_drag():
    x, u = DragAwareInversion(CRAZYFLIE, DRAG).reference(Hover((1.0, 2.0)).flat(np.zeros(3), 6))
    np.testing.assert_allclose(u, [[0.03 * 9.81, 0.0]] * 3, rtol=1e-15, atol=1e-20)
    np.testing.assert_allclose(x, [[1, 0, 2, 0, 0, 0]] * 3, atol=1e-16)


def test_level_cruise_tilts_against_the_h_force_in_closed_form():
    """Constant speed V along X, k_z = 0: b1·(m g e_Z + k_d Ω v) = 0 gives tan θ = k_d Ω V / (m g),
    and T = b3·(m g e_Z) = m g cos θ (the tilted H-force carries the rest), Ω = 2√(T/(2 k_T))."""
    V = 5.0
    cruise = type("Cruise", (), {"smoothness": math.inf, "flat": lambda self, t, order: np.stack(
        [np.stack([V * np.asarray(t), np.full(np.shape(t), V)] + [np.zeros(np.shape(t))] * (order - 1), -1),
         np.zeros(np.shape(t) + (order + 1,))], -2)})()
    drag = dataclasses.replace(DRAG, k_z=0.0)
    x, u = DragAwareInversion(CRAZYFLIE, drag).reference(cruise.flat(np.array([0.0, 1.0]), 6))
    weight = CRAZYFLIE.mass * CRAZYFLIE.gravity
    T = u[0, 0]
    omega = 2 * math.sqrt(T / (2 * drag.thrust_coefficient))
    assert x[0, 4] == pytest.approx(math.atan2(drag.k_d * omega * V, weight), rel=1e-14)
    assert T == pytest.approx(weight * math.cos(x[0, 4]), rel=1e-14)
    assert abs(u[0, 1]) < 1e-18 and abs(x[0, 5]) < 1e-15


def test_its_reference_satisfies_the_drag_dynamics():
    """ẋ_ref (a complex step in time through the inversion) = f_drag(x_ref, u_ff) on the reference."""
    inversion = DragAwareInversion(CRAZYFLIE, DRAG)
    flat = EIGHT.flat(_times(97), 7)
    x, u = inversion.reference(flat)
    rate = inversion.reference(flat[..., :7] + 1j * COMPLEX_STEP * flat[..., 1:8])[0].imag / COMPLEX_STEP
    f = state_derivative_with_drag(x, u, CRAZYFLIE, DRAG)
    assert np.max(np.abs(f - rate), axis=0).max() <= CONSISTENCY_TOL * np.max(np.abs(rate))


def test_the_rotor_speed_fixed_point_closes_after_one_per_rotor_pass():
    """Ω the force equations used against Σ√(F_i/k_T) of its own thrusts: collective only ~1e-7,
    one per-rotor pass at rounding."""
    flat = EIGHT.flat(_times(), 6)
    collective = np.abs(DragAwareInversion(CRAZYFLIE, DRAG, corrections=0).rotor_speed_residual(flat))
    per_rotor = np.abs(DragAwareInversion(CRAZYFLIE, DRAG).rotor_speed_residual(flat))
    assert 1e-8 < collective.max() < 1e-6
    assert per_rotor.max() < 1e-11
    assert DragAwareInversion(CRAZYFLIE, DRAG).convergence(flat).max() <= CONVERGED


def test_a_samples_values_do_not_depend_on_its_block():
    inversion = DragAwareInversion(CRAZYFLIE, DRAG)
    flat = EIGHT.flat(_times(3001), 6)
    whole = inversion.reference(flat)
    parts = [inversion.reference(flat[a:b]) for a, b in ((0, 1), (1, 1700), (1700, 3001))]
    for k in (0, 1):
        assert np.array_equal(np.concatenate([p[k] for p in parts]).view(np.int64), whole[k].view(np.int64))


def test_complex_steps_through_it_are_the_derivatives():
    """u̇_ff (lag compensation) against central differences in time; ∂/∂g against differences in g."""
    inversion = DragAwareInversion(CRAZYFLIE, DRAG)
    t, h = _times(41), 1e-5
    rate = inversion.input_rate(EIGHT.flat(t, 7))
    central = (inversion.reference(EIGHT.flat(t + h, 6))[1] - inversion.reference(EIGHT.flat(t - h, 6))[1]) / (2 * h)
    for k in (0, 1):
        np.testing.assert_allclose(rate[:, k], central[:, k], rtol=0, atol=1e-7 * np.max(np.abs(rate[:, k])))
    dx, du = inversion.gravity_sensitivity(EIGHT.flat(t, 6))
    g = CRAZYFLIE.gravity
    pair = [DragAwareInversion(dataclasses.replace(CRAZYFLIE, gravity=g + s * 1e-6), DRAG).reference(EIGHT.flat(t, 6))
            for s in (1, -1)]
    np.testing.assert_allclose(du, (pair[0][1] - pair[1][1]) / 2e-6, rtol=1e-6, atol=1e-12)
    np.testing.assert_allclose(dx, (pair[0][0] - pair[1][0]) / 2e-6, rtol=1e-6, atol=1e-9)
    # without drag: the paper's complex steps
    plain = DragAwareInversion(CRAZYFLIE, RotorDrag(0.0, 0.0, 1e-8))
    flat = EIGHT.flat(t, 7)
    np.testing.assert_allclose(plain.input_rate(flat), input_rate_from_flat(flat[..., :6], CRAZYFLIE),
                               rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(plain.gravity_sensitivity(flat)[1], gravity_sensitivity(flat[..., :5], CRAZYFLIE)[1],
                               rtol=1e-12, atol=1e-15)


def test_too_much_drag_is_refused_before_flight_with_the_time():
    """20× a Crazyflie's rotor drag: its fixed point diverges where it is fastest (or the tilt passes
    90°): `planquad check` says where, nothing NaN is flown."""
    strong = RotorDrag(20 * DRAG.k_d, 20 * DRAG.k_z, DRAG.thrust_coefficient)
    report = check(EIGHT, CRAZYFLIE, duration=9.5, timestep=0.001, inversion=DragAwareInversion(CRAZYFLIE, strong))
    assert not report.flyable and report.violation.singular
    assert "rotor-drag fixed point" in report.violation.what or "theta_ref" in report.violation.what
    ok = check(EIGHT, CRAZYFLIE, duration=9.5, timestep=0.001, inversion=DragAwareInversion(CRAZYFLIE, DRAG))
    assert ok.flyable
    thrusts = {e.name: (e.low, e.high) for e in ok.extremes}
    u = DragAwareInversion(CRAZYFLIE, DRAG).reference(EIGHT.flat(np.arange(19001) * 5e-4, 6))[1]
    assert thrusts["rotor 1 thrust"][1] == pytest.approx(np.max(0.5 * u[:, 0] + 0.5 / CRAZYFLIE.arm * u[:, 1]),
                                                         rel=1e-12)


@pytest.fixture(scope="module")
def scenario():
    return load_resolved(SCENARIO)


def test_open_loop_the_drag_aware_feedforward_flies_the_reference_and_the_papers_drifts(scenario):
    """solve_ivp (DOP853, rtol 1e-10) of the drag ODE driven by each feedforward alone, one lap."""
    aware = closed_loop(scenario, "drag_aware", feedback="none", duration=9.5)
    unaware = closed_loop(scenario, "inversion", feedback="none", duration=9.5)
    assert aware["max"] < OPEN_LOOP_TOL
    assert unaware["max"] > 1.0


def test_closed_loop_the_drag_aware_design_tracks_at_least_5x_better(scenario):
    """With the LQR on each design's linearisation, one lap: plant = model (the drag-aware loop is
    exact) and a plant 10 % heavier than the model (both loops correct an error)."""
    exact = {ff: closed_loop(scenario, ff, duration=9.5) for ff in ("inversion", "drag_aware")}
    assert exact["drag_aware"]["max"] < 1e-9 and exact["inversion"]["max"] > 0.5
    heavy = {ff: closed_loop(scenario, ff, duration=9.5, plant={"mass": 0.033}) for ff in ("inversion", "drag_aware")}
    assert heavy["inversion"]["max"] >= 5 * heavy["drag_aware"]["max"]
