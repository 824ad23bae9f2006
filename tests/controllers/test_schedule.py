"""Paper §4: Jacobians against finite differences, the ARE against python-control."""

import numpy as np
import pytest

from conftest import NOMINAL, PAPER_WEIGHTS, TABLE1_REAL
from planquad.vehicle.dynamics import jacobians, state_derivative
from planquad.reference.inversion import reference_from_flat
from planquad.controllers.riccati import lqr_gains, solve_care
from planquad.controllers.schedule import GainSchedule
from planquad.controllers.weights import LqrWeights
from planquad.reference.shapes import Circle, FigureEight

FD_STEP = 1e-6
JACOBIAN_TOL = 1e-8
ARE_RESIDUAL_TOL = 1e-9
GAIN_TOL = 1e-9
INTERPOLATION_TOL = 1e-5   # relative, Catmull-Rom at 50 ms knots on the default references


@pytest.mark.parametrize("vehicle", [NOMINAL, TABLE1_REAL])
def test_jacobians_match_central_differences(vehicle):
    rng = np.random.default_rng(1)
    x, u = rng.uniform(-1.5, 1.5, (20, 6)), rng.uniform(0.1, 3, (20, 2))
    A, B = jacobians(x, u, vehicle)
    eye6, eye2 = np.eye(6) * FD_STEP, np.eye(2) * FD_STEP
    A_fd = np.stack([(state_derivative(x + e, u, vehicle) - state_derivative(x - e, u, vehicle))
                     / (2 * FD_STEP) for e in eye6], axis=-1)
    B_fd = np.stack([(state_derivative(x, u + e, vehicle) - state_derivative(x, u - e, vehicle))
                     / (2 * FD_STEP) for e in eye2], axis=-1)
    np.testing.assert_allclose(A, A_fd, atol=JACOBIAN_TOL)
    np.testing.assert_allclose(B, B_fd, atol=JACOBIAN_TOL)


def test_paper_eq_27_errata_are_fixed():
    A, _ = jacobians(np.array([0, 0, 0, 0, 0.3, 0]), np.array([2.0, 0]), NOMINAL)
    assert A[1, 1] == 0                              # eq. (27) has a spurious 1 here
    assert A[1, 4] == pytest.approx(2 * np.cos(0.3))  # and misses d Xddot / d theta
    assert A[3, 4] == pytest.approx(-2 * np.sin(0.3))


def test_scalar_lqr_closed_form():
    # xdot = u, cost q x² + r u²: P = sqrt(q r), K = sqrt(q / r).
    P = solve_care(np.zeros((1, 1, 1)), np.ones((1, 1, 1)), np.array([[4.0]]), np.array([[0.25]]))
    assert P[0, 0, 0] == pytest.approx(1.0, abs=1e-14)


def _along(trajectory, t, vehicle=NOMINAL):
    x, u = reference_from_flat(trajectory.flat(t, 4), vehicle)
    return jacobians(x, u, vehicle)


@pytest.mark.parametrize("trajectory", [Circle(), FigureEight()], ids=repr)
def test_gains_match_python_control_and_solve_the_are(trajectory):
    import control

    t = np.linspace(0, 20, 9)
    A, B = _along(trajectory, t)
    weights = LqrWeights(Q=(10, 1, 10, 1, 5, 0.5), R=(1.0, 2.0))
    P = solve_care(A, B, weights.Q_matrix, weights.R_matrix)
    K = lqr_gains(A, B, weights.Q_matrix, weights.R_matrix)
    for k in range(len(t)):
        K_ref, P_ref, _ = control.lqr(A[k], B[k], weights.Q_matrix, weights.R_matrix)
        np.testing.assert_allclose(K[k], K_ref, rtol=0, atol=GAIN_TOL)
        np.testing.assert_allclose(P[k], P_ref, rtol=0, atol=GAIN_TOL)
    G = B @ np.linalg.solve(weights.R_matrix, np.swapaxes(B, 1, 2))
    residual = P @ A + np.swapaxes(A, 1, 2) @ P - P @ G @ P + weights.Q_matrix
    assert np.abs(residual).max() < ARE_RESIDUAL_TOL


@pytest.mark.parametrize("trajectory", [Circle(), FigureEight()], ids=repr)
def test_closed_loop_is_hurwitz_at_every_step(trajectory):
    t = np.arange(0, 20000) * 1e-3
    schedule = GainSchedule(trajectory, NOMINAL, PAPER_WEIGHTS, spacing=0.05)
    A, B = _along(trajectory, t)
    eig = np.linalg.eigvals(A - B @ schedule(t))
    assert eig.real.max() < 0


@pytest.mark.parametrize("trajectory", [Circle(), FigureEight()], ids=repr)
def test_interpolated_schedule_is_close_to_the_exact_are_everywhere(trajectory):
    t = np.arange(0, 20000) * 1e-3          # every physics step of a 20 s run
    schedule = GainSchedule(trajectory, NOMINAL, PAPER_WEIGHTS, spacing=0.05)
    exact = schedule.exact(t)
    rel = np.abs(schedule(t) - exact).max(axis=(1, 2)) / np.abs(exact).max(axis=(1, 2))
    assert rel.max() < INTERPOLATION_TOL
    # At the knots the interpolant is the ARE itself.
    knots = np.arange(0, 400) * 0.05
    np.testing.assert_allclose(schedule(knots), schedule.exact(knots), rtol=0, atol=1e-12)


def test_schedule_does_not_depend_on_how_times_are_blocked():
    schedule = GainSchedule(Circle(), NOMINAL, PAPER_WEIGHTS, spacing=0.05)
    t = np.arange(0, 4001) * 5e-4
    whole = schedule(t)
    pieces = np.concatenate([schedule(t[:1234]), schedule(t[1234:3000]), schedule(t[3000:])])
    np.testing.assert_array_equal(whole, pieces)


def test_kappa_min_counts_only_the_knots_before_until_among_those_let_go():
    """A run that stopped early in a block whose knots a later (prefetched) table had let go: the
    minimum of every knot let go was kept, whatever its time, so the summary's lyapunov_margin.at
    lay beyond the run's end (1.9 s for a run of 2 ms) and its own log did not verify."""
    schedule = GainSchedule(Circle(), NOMINAL, PAPER_WEIGHTS, spacing=0.05)
    first = np.arange(0, 2.0, 0.01)
    exact = schedule.kappa_plus(first)
    schedule.kappa_plus(np.arange(2.0, 4.0, 0.01))          # the next block: the first one's knots let go
    for until in (0.0, 0.3, 1.0, 1.9):
        knots = np.arange(int(round(until / 0.05)) + 1)
        fresh = GainSchedule(Circle(), NOMINAL, PAPER_WEIGHTS, spacing=0.05)
        kappa = fresh.kappa_plus(knots * 0.05)
        value, at = schedule.kappa_min(until)
        assert at <= until + 1e-12 and value == kappa.min(), (until, value, at, kappa.min())
    assert schedule.kappa_min(4.0)[0] <= exact.min()
