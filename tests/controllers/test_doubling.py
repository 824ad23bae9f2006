"""The doubling iteration for the discrete ARE (the MPC's terminal cost) against scipy's
solve_discrete_are, the DARE's residual, and the MPC's stages it fills."""

import numpy as np
import pytest
import scipy.linalg

from planquad.controllers.discrete import sampled_cost, zoh_with_delay
from planquad.controllers.doubling import dare_doubling

# scipy's QZ-based solution has a DARE residual ~1e-12 relative on these: the two agree to this.
AGREEMENT = 1e-10


def _design(n: int, seed: int):
    """Random sampled planar-quadrotor-like designs: ZOH of a random A, B at 10 ms with Van Loan's cost."""
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(n, 6, 6)) * 0.8
    B = rng.normal(size=(n, 6, 2))
    q = rng.uniform(0.5, 20.0, size=(n, 6))
    r = rng.uniform(0.2, 5.0, size=(n, 2))
    Phi, Gamma, _, _ = zoh_with_delay(A, B, 0.01, 0.0)
    Qs, Rs, Ns = [], [], []
    for i in range(n):
        Qd, Rd, Nd = sampled_cost(A[i], B[i], np.diag(q[i]), np.diag(r[i]), 0.01)
        Qs.append(Qd), Rs.append(Rd), Ns.append(Nd)
    return Phi, Gamma, np.array(Qs), np.array(Rs), np.array(Ns)


def _residual(Phi, Gamma, Q, R, N, P):
    T = np.swapaxes(Phi, -1, -2) @ P @ Gamma + N
    rhs = np.swapaxes(Phi, -1, -2) @ P @ Phi - T @ np.linalg.solve(R + np.swapaxes(Gamma, -1, -2) @ P @ Gamma,
                                                                   np.swapaxes(T, -1, -2)) + Q
    return np.abs(rhs - P).max(axis=(-2, -1)) / np.abs(P).max(axis=(-2, -1))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_it_is_scipys_stabilising_solution(seed):
    Phi, Gamma, Q, R, N = _design(16, seed)
    P, settled = dare_doubling(Phi, Gamma, Q, R, N)
    assert settled.all()
    for i in range(len(P)):
        reference = scipy.linalg.solve_discrete_are(Phi[i], Gamma[i], Q[i], R[i], s=N[i])
        assert np.abs(P[i] - reference).max() <= AGREEMENT * np.abs(reference).max()
        K = np.linalg.solve(R[i] + Gamma[i].T @ P[i] @ Gamma[i], Gamma[i].T @ P[i] @ Phi[i] + N[i].T)
        assert np.abs(np.linalg.eigvals(Phi[i] - Gamma[i] @ K)).max() < 1     # the stabilising one
    assert (P == np.swapaxes(P, -1, -2)).all()
    assert _residual(Phi, Gamma, Q, R, N, P).max() < 1e-12


def test_the_scalar_dare_is_its_closed_form():
    """x' = a x + b u, cost q x² + r u²: p = (q(1−a²)… ) the positive root of b²p² + (r(1−a²) − qb²)p − qr = 0."""
    a, b, q, r = 1.2, 0.5, 2.0, 0.7
    P, settled = dare_doubling(np.array([[[a]]]), np.array([[[b]]]), np.array([[[q]]]), np.array([[[r]]]),
                               np.zeros((1, 1, 1)))
    c1, c0 = r * (1 - a * a) - q * b * b, -q * r
    p = (-c1 + np.sqrt(c1 * c1 - 4 * b * b * c0)) / (2 * b * b)
    assert settled.all() and abs(P[0, 0, 0] - p) <= 1e-13 * p


def test_an_unstabilisable_pair_is_reported_not_settled():
    """An unstable mode the input cannot reach: no stabilising solution, the member is flagged."""
    Phi = np.array([np.diag([1.5, 0.5]), np.diag([0.9, 0.5])])
    Gamma = np.array([[[0.0], [1.0]], [[1.0], [1.0]]])
    Q, R, N = np.broadcast_to(np.eye(2), (2, 2, 2)), np.ones((2, 1, 1)), np.zeros((2, 2, 1))
    _, settled = dare_doubling(Phi, Gamma, Q, R, N)
    assert settled.tolist() == [False, True]


@pytest.mark.parametrize("phi", [1.0, -1.0, 1.0000001])
def test_a_mode_it_cannot_stabilise_is_not_converged_though_the_cost_settles(phi):
    """x' = φ x + 0·u with q = 0: the cost-to-go H_k stays 0, so the iteration settled at once on
    P = 0, reported converged, while the closed loop keeps |φ| ≥ 1 and scipy finds no solution
    (the MPC took the P, where 0.6.0's scipy refused the design)."""
    one = np.ones((1, 1, 1))
    P, settled = dare_doubling(phi * one, 0 * one, 0 * one, one, np.zeros((1, 1, 1)))
    assert not settled.any()
    with pytest.raises(np.linalg.LinAlgError):
        scipy.linalg.solve_discrete_are(phi * one[0], 0 * one[0], 0 * one[0], one[0])


def test_only_the_member_that_cannot_be_stabilised_is_not_converged():
    Phi, Gamma, Q, R, N = _design(4, 5)
    Phi[2], Gamma[2], Q[2], N[2] = np.eye(6), 0.0, 0.0, 0.0
    P, settled = dare_doubling(Phi, Gamma, Q, R, N)
    assert settled.tolist() == [True, True, False, True]
