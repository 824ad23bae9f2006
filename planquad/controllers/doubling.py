"""The discrete ARE by the structured doubling algorithm, batched: the MPC's terminal costs.

    P = ΦᵀPΦ − (ΦᵀPΓ + N)(R + ΓᵀPΓ)⁻¹(ΓᵀPΦ + Nᵀ) + Q

is, with A = Φ − ΓR⁻¹Nᵀ, G = ΓR⁻¹Γᵀ and H = Q − NR⁻¹Nᵀ, the DARE P = AᵀP(I + GP)⁻¹A + H,
whose stabilising solution the structure-preserving doubling iteration (SDA, in its
discrete-time form, after E. K.-W. Chu, H.-Y. Fan, W.-W. Lin and co-authors)

    W_k = I + G_k H_k
    A_{k+1} = A_k W_k⁻¹ A_k,   G_{k+1} = G_k + A_k W_k⁻¹ G_k A_kᵀ,   H_{k+1} = H_k + A_kᵀ H_k W_k⁻¹ A_k

reaches quadratically (H_k → P; H_k is the cost-to-go of a 2^k-stage horizon). It is a handful
of batched 6×6 solves and products for a whole chunk of stages, where scipy's
solve_discrete_are is a QZ decomposition of a 14×14 pencil per stage (4.6 ms each, measured:
half of the MPC's time at 100 Hz). tests/controllers/test_doubling.py holds it to scipy's.
"""

from __future__ import annotations

import numpy as np

TOLERANCE = 1e-14        # relative change of H in max norm at which an iteration has converged
MAX_ITERATIONS = 60      # 2^60 stages: an iteration still moving after this has no stabilising P


def dare_doubling(Phi: np.ndarray, Gamma: np.ndarray, Q: np.ndarray, R: np.ndarray,
                  N: np.ndarray, *, fused: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Stabilising solutions of the discrete ARE with cross term, batched over the first axis.

    Phi (n, k, k), Gamma (n, k, r), Q (n, k, k), R (n, r, r), N (n, k, r) → P (n, k, k) and
    converged (n,) bool: False where the iteration did not settle in MAX_ITERATIONS, left
    finite numbers, or settled on a P whose closed loop Φ − ΓK is not stable (no stabilising
    solution to working precision; the caller says so). The whole batch iterates until every
    member has settled, so a member's bits depend on its batch: call it on fixed batches (the
    MPC's chunks) for results that do not depend on where a run started. fused (0.8.0's MPC):
    W⁻¹[A | G] in one batched solve (one LU an iteration instead of two), and each member frozen
    at the iteration it settles (13 on case_b_mpc, where the batch of 256 went on to 17 while
    round-off kept one member or another above the tolerance), so that its bits are its own.
    """
    if fused:
        return _dare_doubling_frozen(Phi, Gamma, Q, R, N)
    Phi, Gamma = np.asarray(Phi, dtype=float), np.asarray(Gamma, dtype=float)
    k = Phi.shape[-1]
    R_N = np.linalg.solve(R, np.swapaxes(N, -1, -2))                       # R⁻¹Nᵀ (n, r, k)
    A = Phi - Gamma @ R_N
    G = Gamma @ np.linalg.solve(R, np.swapaxes(Gamma, -1, -2))             # ΓR⁻¹Γᵀ
    H = Q - N @ R_N
    G, H = (G + np.swapaxes(G, -1, -2)) / 2, (H + np.swapaxes(H, -1, -2)) / 2
    eye = np.eye(k)
    settled = np.zeros(len(Phi), dtype=bool)
    failed = np.zeros(len(Phi), dtype=bool)
    with np.errstate(over="ignore", invalid="ignore"):
        for _ in range(MAX_ITERATIONS):
            W = eye + G @ H
            WA = np.linalg.solve(W, A)                                      # W⁻¹A
            WG = np.linalg.solve(W, G)                                      # W⁻¹G
            A, G, H, change = _doubled(A, G, H, WA, WG)
            # A member that overflowed has no stabilising solution: parked at zeros (W = I) so
            # that the batch's solves go on for the others.
            lost = ~(np.isfinite(change) & np.isfinite(A).all(axis=(-2, -1)) & np.isfinite(G).all(axis=(-2, -1)))
            failed |= lost
            A[failed], G[failed], H[failed] = 0.0, 0.0, 0.0
            settled = ~failed & (change <= TOLERANCE * np.abs(H).max(axis=(-2, -1)))
            if (settled | failed).all():
                break
    return H, settled & _stabilising(Phi, Gamma, R, N, H, settled)



def _doubled(A, G, H, WA, WG):
    """One doubling of (A, G, H) (each (B, k, k)) given W⁻¹A and W⁻¹G, W = I + GH: the next
    A, G, H (G and H symmetrised) and each member's largest change of H (B,)."""
    At = np.swapaxes(A, -1, -2)
    H_next = H + At @ H @ WA
    G = G + A @ WG @ At
    A = A @ WA
    H_next = (H_next + np.swapaxes(H_next, -1, -2)) / 2
    G = (G + np.swapaxes(G, -1, -2)) / 2
    return A, G, H_next, np.abs(H_next - H).max(axis=(-2, -1))


def _dare_doubling_frozen(Phi, Gamma, Q, R, N):
    """dare_doubling(fused=True): the same iteration on the members still moving only."""
    Phi, Gamma = np.asarray(Phi, dtype=float), np.asarray(Gamma, dtype=float)
    Q, R, N = (np.asarray(a, dtype=float) for a in (Q, R, N))
    k = Phi.shape[-1]
    R_N = np.linalg.solve(R, np.swapaxes(N, -1, -2))
    A = Phi - Gamma @ R_N
    G = Gamma @ np.linalg.solve(R, np.swapaxes(Gamma, -1, -2))
    H = Q - N @ R_N
    G, H = (G + np.swapaxes(G, -1, -2)) / 2, (H + np.swapaxes(H, -1, -2)) / 2
    P = H.copy()
    settled = np.zeros(len(Phi), dtype=bool)
    live = np.arange(len(Phi))                     # the members still iterating
    eye = np.eye(k)
    with np.errstate(over="ignore", invalid="ignore"):
        for _ in range(MAX_ITERATIONS):
            W = eye + G @ H
            WAG = np.linalg.solve(W, np.concatenate([A, G], axis=-1))     # W⁻¹[A | G]
            WA, WG = WAG[..., :k], WAG[..., k:]
            A, G, H, change = _doubled(A, G, H, WA, WG)
            lost = ~(np.isfinite(change) & np.isfinite(A).all(axis=(-2, -1)) & np.isfinite(G).all(axis=(-2, -1)))
            done = ~lost & (change <= TOLERANCE * np.abs(H).max(axis=(-2, -1)))
            P[live[done]] = H[done]
            settled[live[done]] = True
            keep = ~(done | lost)                  # a lost member has no stabilising solution: dropped
            if not keep.any():
                break
            if not keep.all():
                live, A, G, H = live[keep], A[keep], G[keep], H[keep]
    return P, settled & _stabilising(Phi, Gamma, R, N, P, settled)


def _stabilising(Phi, Gamma, R, N, P, settled) -> np.ndarray:
    """Whether each settled P's gain K = (R + ΓᵀPΓ)⁻¹(ΓᵀPΦ + Nᵀ) makes Φ − ΓK stable (spectral radius
    < 1). H_k settles wherever the cost-to-go does, also where no stabilising solution exists (an
    uncontrollable unstable or marginal mode that Q does not weigh: P = 0 there, and scipy finds
    no solution); such a member is not converged (the caller falls back to scipy, which says so)."""
    ok = np.zeros(len(P), dtype=bool)
    at = np.flatnonzero(settled)
    if not len(at):
        return ok
    P, Phi, Gamma, R, N = P[at], Phi[at], Gamma[at], np.asarray(R, dtype=float)[at], np.asarray(N, dtype=float)[at]
    Gt = np.swapaxes(Gamma, -1, -2)
    try:
        K = np.linalg.solve(R + Gt @ P @ Gamma, Gt @ P @ Phi + np.swapaxes(N, -1, -2))
        radius = np.abs(np.linalg.eigvals(Phi - Gamma @ K)).max(axis=-1)
    except np.linalg.LinAlgError:
        return ok
    ok[at] = radius < 1
    return ok
