"""Lyapunov margin κ⁺ of eq. (40): closed forms, the P_L = P_ARE identity, and that the bound is real."""

import numpy as np
import pytest
import scipy.linalg

from conftest import NOMINAL, PAPER_WEIGHTS, TABLE1_REAL
from planquad.vehicle.dynamics import jacobians, state_derivative
from planquad.reference.inversion import reference_from_flat
from planquad.controllers.riccati import lqr_gains, solve_care
from planquad.controllers.margin import certified_gain, kappa_along, kappa_plus, lyapunov_solution, margins, perturbation_along, perturbation_gain
from planquad.reference.shapes import Circle, FigureEight

LYAPUNOV_TOL = 1e-12      # residual / solution agreement, relative
IDENTITY_TOL = 1e-10      # P_L against P_ARE, relative
KAPPA_TOL = 1e-12         # closed forms, relative


def _along(trajectory, t, vehicle=NOMINAL):
    x_ref, u_ff = reference_from_flat(trajectory.flat(t, 4), vehicle)
    return jacobians(x_ref, u_ff, vehicle)


def _closed_loop(trajectory, t):
    A, B = _along(trajectory, t)
    K = lqr_gains(A, B, PAPER_WEIGHTS.Q_matrix, PAPER_WEIGHTS.R_matrix)
    P = solve_care(A, B, PAPER_WEIGHTS.Q_matrix, PAPER_WEIGHTS.R_matrix)
    return A - B @ K, K, P


def test_lyapunov_solution_matches_scipy_and_solves_the_equation():
    rng = np.random.default_rng(3)
    Ac = rng.normal(size=(30, 6, 6)) - 4 * np.eye(6)
    Qt = np.diag([1.0, 2, 3, 4, 5, 6])
    P = lyapunov_solution(Ac, Qt)
    residual = np.swapaxes(Ac, 1, 2) @ P + P @ Ac + Qt
    assert np.abs(residual).max() < LYAPUNOV_TOL * np.abs(Qt).max() * 100
    for k in range(len(Ac)):
        P_ref = scipy.linalg.solve_continuous_lyapunov(Ac[k].T, -Qt)
        np.testing.assert_allclose(P[k], P_ref, rtol=0, atol=LYAPUNOV_TOL * np.abs(P_ref).max() * 100)


def test_diagonal_closed_loop_gives_the_slowest_rate():
    # Ac = −diag(λ): P_I = diag(1 / 2λ), so κ⁺ = 1 / (2 λ_max(P_I)) = min λ.
    rates = np.array([[0.7, 2.0, 3.0, 1.5, 5.0, 0.9], [4.0, 4.0, 4.0, 4.0, 4.0, 4.0]])
    Ac = -np.stack([np.diag(r) for r in rates])
    P = lyapunov_solution(Ac, np.eye(6))
    np.testing.assert_allclose(P, np.stack([np.diag(1 / (2 * r)) for r in rates]), rtol=KAPPA_TOL)
    np.testing.assert_allclose(certified_gain(P, np.broadcast_to(np.eye(6), P.shape)),
                               rates.min(axis=1), rtol=KAPPA_TOL)


def test_normal_closed_loop_with_rotation_gives_its_decay_rate():
    # Ac = −α I + ω J (J skew): Acᵀ + Ac = −2α I, so P_I = I / 2α and κ⁺ = α, whatever ω.
    alpha, omega = 0.8, 3.0
    Ac = np.array([[-alpha, omega], [-omega, -alpha]])[None]
    P = lyapunov_solution(Ac, np.eye(2))
    np.testing.assert_allclose(P[0], np.eye(2) / (2 * alpha), rtol=0, atol=KAPPA_TOL)
    assert certified_gain(P, np.eye(2)[None])[0] == pytest.approx(alpha, rel=KAPPA_TOL)


@pytest.mark.parametrize("a", [-1.0, 0.0, 2.0])
def test_scalar_lqr_margin_is_the_closed_loop_pole(a):
    # ẋ = a x + b u: P = r (a + √(a² + b² q/r)) / b², Ac = −√(a² + b² q/r).
    # Scalar: Q̃ = q + r K² = −2 Ac P, so both pairs give κ⁺ = |Ac|.
    b, q, r = 2.0, 3.0, 0.5
    pole = np.sqrt(a * a + b * b * q / r)
    m = margins(np.array([[[a]]]), np.array([[[b]]]), np.array([[q]]), np.array([[r]]))
    assert m.lqr[0] == pytest.approx(pole, rel=KAPPA_TOL)
    assert m.identity[0] == pytest.approx(pole, rel=KAPPA_TOL)


def test_lyapunov_pair_with_Q_plus_KRK_is_the_are_solution():
    t = np.linspace(0, 20, 41)
    Ac, K, P = _closed_loop(FigureEight(), t)
    R = PAPER_WEIGHTS.R_matrix
    P_L = lyapunov_solution(Ac, PAPER_WEIGHTS.Q_matrix + np.swapaxes(K, 1, 2) @ R @ K)
    assert np.abs(P_L - P).max() < IDENTITY_TOL * np.abs(P).max()


def test_identity_pair_is_never_worse_than_the_lqr_pair():
    # λ_min(Q̃)/λ_max(P) is largest at Q̃ = I; the reported default is the paper's (lqr) pair.
    m = margins(*_along(Circle(), np.linspace(0, 20, 200)), PAPER_WEIGHTS.Q_matrix,
                PAPER_WEIGHTS.R_matrix)
    assert (m.identity >= m.lqr * (1 - 1e-12)).all()
    np.testing.assert_array_equal(kappa_along(Circle(), NOMINAL, PAPER_WEIGHTS,
                                              np.linspace(0, 20, 200)), m.lqr)


@pytest.mark.parametrize("pair", ["lqr", "identity"])
def test_certified_bound_holds_for_every_perturbation_below_it(pair):
    # D = M Δx with ‖M‖₂ = 0.99 κ⁺: V̇ = Δxᵀ (−Q̃ + P M + Mᵀ P) Δx < 0 for all Δx,
    # i.e. the symmetric matrix is negative definite (stronger than random Δx samples).
    rng = np.random.default_rng(7)
    Ac, K, P_are = _closed_loop(Circle(), np.array([1.3]))
    if pair == "lqr":
        P, Qt = P_are[0], PAPER_WEIGHTS.Q_matrix + K[0].T @ PAPER_WEIGHTS.R_matrix @ K[0]
    else:
        P, Qt = lyapunov_solution(Ac, np.eye(6))[0], np.eye(6)
    kappa = kappa_plus(*_along(Circle(), np.array([1.3])), PAPER_WEIGHTS, pair=pair)[0]
    for _ in range(200):
        M = rng.normal(size=(6, 6))
        M *= 0.99 * kappa / np.linalg.norm(M, 2)
        assert np.linalg.eigvalsh(-Qt + P @ M + M.T @ P).max() < 0
    dx = rng.normal(size=(1000, 6))
    rotation = np.linalg.qr(rng.normal(size=(6, 6)))[0]          # orthogonal: ‖M‖₂ = 0.99 κ⁺
    for M in (0.99 * kappa * np.eye(6), 0.99 * kappa * rotation):
        Vdot = np.einsum("ni,ij,nj->n", dx, -Qt, dx) + 2 * np.einsum("ni,ij,jk,nk->n", dx, P, M, dx)
        assert (Vdot < 0).all()


@pytest.mark.parametrize("pair", ["lqr", "identity"])
def test_a_perturbation_just_above_the_bound_makes_this_V_grow(pair):
    # D = κ u vᵀ Δx, v = P's top eigenvector, u = P v / ‖P v‖ = v: at Δx = v,
    # V̇ = −vᵀ Q̃ v + 2 κ λ_max(P) > 0 once κ > vᵀ Q̃ v / (2 λ_max(P)) = κ⁺ · factor,
    # factor = vᵀ Q̃ v / λ_min(Q̃) (exactly 1 for Q̃ = I: that bound is tight for its V).
    A, B = _along(Circle(), np.array([1.3]))
    Ac, K, P_are = _closed_loop(Circle(), np.array([1.3]))
    if pair == "lqr":
        P, Qt = P_are[0], PAPER_WEIGHTS.Q_matrix + K[0].T @ PAPER_WEIGHTS.R_matrix @ K[0]
    else:
        P, Qt = lyapunov_solution(Ac, np.eye(6))[0], np.eye(6)
    kappa_plus_value = kappa_plus(A, B, PAPER_WEIGHTS, pair=pair)[0]
    v = np.linalg.eigh(P)[1][:, -1]
    factor = (v @ Qt @ v) / np.linalg.eigvalsh(Qt)[0]
    if pair == "identity":
        assert factor == pytest.approx(1.0, rel=1e-12)
    kappa = 1.01 * factor * kappa_plus_value
    M = kappa * np.outer(v, v)
    assert np.linalg.norm(M, 2) == pytest.approx(kappa)
    assert -v @ Qt @ v + 2 * v @ P @ M @ v > 0


def test_batch_equals_single_times():
    t = np.linspace(0, 20, 50)
    A, B = _along(FigureEight(), t)
    batch = margins(A, B, PAPER_WEIGHTS.Q_matrix, PAPER_WEIGHTS.R_matrix)
    for k in range(len(t)):
        single = margins(A[k:k + 1], B[k:k + 1], PAPER_WEIGHTS.Q_matrix, PAPER_WEIGHTS.R_matrix)
        assert single.lqr[0] == pytest.approx(batch.lqr[k], rel=1e-13)
        assert single.identity[0] == pytest.approx(batch.identity[k], rel=1e-13)


def test_unknown_pair_is_refused():
    with pytest.raises(ValueError, match="pair: expected one of"):
        kappa_plus(*_along(Circle(), np.array([0.0])), PAPER_WEIGHTS, pair="paper")


def test_perturbation_gain_recovers_a_known_linear_perturbation():
    rng = np.random.default_rng(11)
    t = np.linspace(0, 5, 20)
    A, B = _along(Circle(), t)
    K = lqr_gains(A, B, PAPER_WEIGHTS.Q_matrix, PAPER_WEIGHTS.R_matrix)
    M = rng.normal(size=(20, 6, 6)) * 0.01
    x_ref, dx = rng.normal(size=(20, 6)), rng.normal(size=(20, 6))
    xdot_ref = rng.normal(size=(20, 6))
    xdot = xdot_ref + np.einsum("nij,nj->ni", A - B @ K + M, dx)
    kappa = perturbation_gain(x_ref + dx, x_ref, xdot, xdot_ref, A, B, K)
    expected = np.linalg.norm(np.einsum("nij,nj->ni", M, dx), axis=1) / np.linalg.norm(dx, axis=1)
    np.testing.assert_allclose(kappa, expected, rtol=1e-9)
    zero = perturbation_gain(x_ref, x_ref, xdot_ref, xdot_ref, A, B, K)
    assert (zero == 0).all()


def test_taylor_remainder_is_quadratic_and_model_mismatch_is_not():
    # Eq. (31): with the nominal plant, D = O(‖Δx‖²) so κ halves with Δx;
    # with the Table 1 plant D does not vanish and κ doubles as Δx halves.
    t = np.linspace(0.5, 10, 40)
    trajectory = Circle()
    x_ref, u_ff = reference_from_flat(trajectory.flat(t, 4), NOMINAL)
    A, B = jacobians(x_ref, u_ff, NOMINAL)
    K = lqr_gains(A, B, PAPER_WEIGHTS.Q_matrix, PAPER_WEIGHTS.R_matrix)
    direction = np.random.default_rng(5).normal(size=(40, 6))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    kappas = {}
    for plant in (NOMINAL, TABLE1_REAL):
        for size in (1e-3, 5e-4):
            x = x_ref + size * direction
            u = u_ff - np.einsum("nij,nj->ni", K, x - x_ref)
            kappas[plant, size] = perturbation_along(trajectory, NOMINAL, t, x,
                                                     state_derivative(x, u, plant), K)
    np.testing.assert_allclose(kappas[NOMINAL, 5e-4] / kappas[NOMINAL, 1e-3], 0.5, rtol=2e-3)
    np.testing.assert_allclose(kappas[TABLE1_REAL, 5e-4] / kappas[TABLE1_REAL, 1e-3], 2.0, rtol=2e-2)
