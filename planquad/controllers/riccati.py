"""Riccati algebra, one copy of each formula: the Hamiltonian, the continuous ARE, K = R⁻¹BᵀP.

The ARE is written correctly (the paper's eq. 47 has a sign wrong):
P A + Aᵀ P − P B R⁻¹ Bᵀ P + Q = 0, solved batched through the stable invariant
subspace of the Hamiltonian. The finite-horizon design (planquad.controllers.
finite_horizon) integrates the same Hamiltonian; the margin (planquad.controllers.
margin) reuses P.
"""

from __future__ import annotations

import numpy as np

from planquad.errors import DesignError


def hamiltonian(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray) -> np.ndarray:
    """H = [[A, −B R⁻¹ Bᵀ], [−Q, −Aᵀ]], batched. A (n, k, k), B (n, k, m) → (n, 2k, 2k)."""
    G = B @ np.linalg.solve(R, np.swapaxes(B, -1, -2))
    return np.block([[A, -G], [np.broadcast_to(-Q, A.shape), -np.swapaxes(A, -1, -2)]])


def gain_from_riccati(B: np.ndarray, P: np.ndarray, R: np.ndarray) -> np.ndarray:
    """K = R⁻¹ Bᵀ P, batched. B (n, k, m), P (n, k, k) → (n, m, k)."""
    return np.linalg.solve(R, np.swapaxes(B, -1, -2) @ P)


def solve_care(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray) -> np.ndarray:
    """Stabilising solutions P of the continuous ARE, batched. A (n, k, k), B (n, k, m) → P (n, k, k).

    P = U₂ U₁⁻¹ from the stable invariant subspace [U₁; U₂] of the Hamiltonian
    (the eigenvector form of the Schur method). Raises DesignError where there is none.
    """
    n_state = A.shape[-1]
    try:
        H = hamiltonian(A, B, Q, R)
    except np.linalg.LinAlgError:
        raise DesignError("the LQR cannot be designed: R is singular to working precision (a weight that "
                          "underflows, or rotor limits that overflow); check controller.R and plant.actuator") from None
    if not np.isfinite(H).all():
        raise DesignError("the LQR cannot be designed: the linearisation along the reference is not finite "
                          "(a reference that no vehicle can fly, e.g. a period of a few ns: planquad check "
                          "says where)")
    eigenvalues, vectors = np.linalg.eig(H)
    stable = np.argsort(eigenvalues.real, axis=-1)[..., :n_state]
    if not (np.take_along_axis(eigenvalues.real, stable, axis=-1) < 0).all():
        raise DesignError("the LQR cannot be designed: the ARE has no stabilising solution (the "
                          "linearisation is not stabilisable or Q is not detectable, to working "
                          "precision); check the nominal `model:` values (a mass or inertia many "
                          "orders of magnitude off) and controller.Q, R")
    U = np.take_along_axis(vectors, stable[..., None, :], axis=-1)
    U1, U2 = U[..., :n_state, :], U[..., n_state:, :]
    # P U1 = U2  ⇔  U1ᵀ Pᵀ = U2ᵀ
    P = np.swapaxes(np.linalg.solve(np.swapaxes(U1, -1, -2), np.swapaxes(U2, -1, -2)), -1, -2).real
    return (P + np.swapaxes(P, -1, -2)) / 2


def lqr_gains(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray) -> np.ndarray:
    """The infinite-horizon LQR gain of each (A, B). Shape (n, m, k)."""
    return gain_from_riccati(B, solve_care(A, B, Q, R), R)


def with_error_integrals(A: np.ndarray, B: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The LQI augmentation: states [Δx, ∫ΔX, ∫ΔZ], d/dt ∫ΔX = ΔX, d/dt ∫ΔZ = ΔZ.

    A (n, 6, 6), B (n, 6, 2) → (n, 8, 8), (n, 8, 2).
    """
    n = A.shape[0]
    A8 = np.zeros((n, 8, 8))
    A8[:, :6, :6] = A
    A8[:, 6, 0] = A8[:, 7, 2] = 1.0
    B8 = np.zeros((n, 8, 2))
    B8[:, :6] = B
    return A8, B8
