"""Paper §4, eqs. (31)–(40): how large a perturbation the frozen-time LQR provably tolerates.

With Δu = −K Δx the error obeys Δẋ = A_c Δx + D, A_c = A − B K (eq. 31). For a
Lyapunov pair A_cᵀ P_L + P_L A_c = −Q̃ (eq. 35 with the sign corrected: the paper
writes +Q), V = Δxᵀ P_L Δx has V̇ = −Δxᵀ Q̃ Δx + 2 Δxᵀ P_L D, so ‖D‖ ≤ κ ‖Δx‖ with

    κ < κ⁺ = λ_min(Q̃) / (2 λ_max(P_L))        (eq. 40)

makes V̇ < 0 for every Δx ≠ 0. Two choices of the pair, both reported by `margins`:

- "lqr" (the default of `kappa_plus`, the paper's intent): P_L = P, the ARE solution
  whose gain K = R⁻¹ Bᵀ P is used. Then Q̃ = Q + Kᵀ R K (not the LQR's Q: the ARE
  gives A_cᵀ P + P A_c = −Q − P B R⁻¹ Bᵀ P).
- "identity": Q̃ = I, κ⁺ = 1 / (2 λ_max(P_I)). Over all Q̃ ≻ 0 this ratio is largest
  at Q̃ = I (a classical result, e.g. Khalil, Nonlinear Systems, §9.1), so
  κ⁺_identity ≥ κ⁺_lqr; and it is exact for its V: D = κ v vᵀ Δx with v P_I's top
  eigenvector gives V̇(v) > 0 for any κ > κ⁺.

Both are sufficient conditions about one V at one frozen time: a larger measured
κ(t) does not mean the loop is unstable, and frozen-time stability at every t does
not by itself make the time-varying loop stable (the paper does not address either).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from planquad.controllers.riccati import gain_from_riccati, solve_care
from planquad.controllers.weights import LqrWeights
from planquad.reference.inversion import reference_from_flat
from planquad.vehicle.dynamics import jacobians, state_derivative
from planquad.vehicle.params import Vehicle

PAIRS = ("lqr", "identity")


@dataclasses.dataclass(frozen=True)
class Margins:
    """κ⁺(t) for both Lyapunov pairs. Each shape (n,); identity ≥ lqr elementwise."""

    lqr: np.ndarray
    identity: np.ndarray


def lyapunov_solution(Ac: np.ndarray, Qt: np.ndarray) -> np.ndarray:
    """P with Acᵀ P + P Ac = −Qt, batched. Ac (n, k, k), Qt (k, k) or (n, k, k) → (n, k, k).

    Kronecker form, one k²×k² solve per time: with row-major vec, vec(M X) = (M ⊗ I) vec X
    and vec(X N) = (I ⊗ Nᵀ) vec X. Unlike diagonalising Ac, it does not lose accuracy
    when Ac is close to defective (repeated closed-loop poles are common in LQR).
    """
    Ac = np.asarray(Ac, dtype=float)
    n, k = Ac.shape[0], Ac.shape[-1]
    AcT = np.swapaxes(Ac, -1, -2)
    L = np.zeros((n, k, k, k, k))           # L[:, i, a, j, b] = Kronecker rows (i, a), columns (j, b)
    for a in range(k):                     # strided writes: ≈ 2× faster than einsum with eye
        L[:, :, a, :, a] += AcT            # Acᵀ ⊗ I
        L[:, a, :, a, :] += AcT            # I ⊗ Acᵀ
    L = L.reshape(n, k * k, k * k)
    rhs = -np.broadcast_to(Qt, (n, k, k)).reshape(n, k * k, 1)
    P = np.linalg.solve(L, rhs).reshape(n, k, k)
    return 0.5 * (P + np.swapaxes(P, -1, -2))


def certified_gain(P: np.ndarray, Qt: np.ndarray) -> np.ndarray:
    """κ⁺ = λ_min(Qt) / (2 λ_max(P)) of eq. (40). P, Qt (n, k, k) symmetric → (n,)."""
    return np.linalg.eigvalsh(Qt)[..., 0] / (2 * np.linalg.eigvalsh(P)[..., -1])


def margins(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray) -> Margins:
    """κ⁺ of the frozen-time LQR at each (A, B), both pairs. A (n, k, k), B (n, k, m).

    Raises DesignError where the ARE has no stabilising solution (from solve_care).
    """
    A, B = np.asarray(A, dtype=float), np.asarray(B, dtype=float)
    P = solve_care(A, B, Q, R)
    K = gain_from_riccati(B, P, R)
    KT = np.swapaxes(K, -1, -2)
    Qt = Q + KT @ R @ K
    lqr = certified_gain(P, 0.5 * (Qt + np.swapaxes(Qt, -1, -2)))
    P_identity = lyapunov_solution(A - B @ K, np.eye(A.shape[-1]))
    identity = certified_gain(P_identity, np.broadcast_to(np.eye(A.shape[-1]), P_identity.shape))
    return Margins(lqr=lqr, identity=identity)


def kappa_plus(A: np.ndarray, B: np.ndarray, weights: LqrWeights, *,
               pair: str = "lqr") -> np.ndarray:
    """κ⁺(t) for the quadrotor's weights. A (n, 6, 6), B (n, 6, 2) → (n,).

    pair "lqr" (default: V = Δxᵀ P_ARE Δx, as the paper means) or "identity" (Q̃ = I).
    """
    if pair not in PAIRS:
        raise ValueError(f"pair: expected one of {PAIRS}, got {pair!r}")
    return getattr(margins(A, B, weights.Q_matrix, weights.R_matrix), pair)


def kappa_along(trajectory, vehicle: Vehicle, weights: LqrWeights, t: np.ndarray, *,
                pair: str = "lqr") -> np.ndarray:
    """κ⁺(t) along a reference, linearised about the nominal vehicle's (x_ref, u_ff). (n,)."""
    x_ref, u_ff = reference_from_flat(trajectory.flat(np.asarray(t, dtype=float), 4), vehicle)
    A, B = jacobians(x_ref, u_ff, vehicle)
    return kappa_plus(A, B, weights, pair=pair)


def perturbation_gain(x: np.ndarray, x_ref: np.ndarray, xdot: np.ndarray, xdot_ref: np.ndarray,
                      A: np.ndarray, B: np.ndarray, K: np.ndarray) -> np.ndarray:
    """κ(t) = ‖D‖ / ‖Δx‖ that a run actually met, D = Δẋ − A_c Δx (eq. 31). Shape (n,).

    x, x_ref, xdot, xdot_ref (n, 6); A (n, 6, 6), B (n, 6, 2), K (n, 2, 6) the gains the
    run used. Where Δx = 0: 0 if D = 0, else inf. Compare with κ⁺ of the same times.

    D collects everything the linear model misses: the Taylor remainder (O(‖Δx‖²)) and
    the plant/model mismatch. The latter does not vanish with Δx, so κ(t) → ∞ where the
    error crosses zero: assumption (32) holds only for vanishing perturbations.

    Where ẋ comes from (see `perturbation_along`):
    - exactly, from the logged state and the force the actuators applied:
      ẋ = state_derivative(x, input_from_thrust(thrust, plant.arm), plant), the real
      plant's eq. (5), which is what the simulator integrates (error: round-off, plus
      whatever the MJCF adds to eq. (5));
    - model-free, by differencing the logged samples: difference Δx itself,
      np.gradient(x − x_ref, dt, axis=0, edge_order=2), not x and x_ref separately;
      the error is dt²/6 ‖Δx⃛‖ (twice that at the ends), i.e. a relative error in κ of
      about dt² ω³/6 for an error oscillating at ω (5e-6 at 1 ms, ω = 3 rad/s). Then
      pass that as xdot and zeros as xdot_ref.
    """
    dx = np.asarray(x, dtype=float) - x_ref
    Ac = A - B @ K
    D = (np.asarray(xdot, dtype=float) - xdot_ref) - np.einsum("nij,nj->ni", Ac, dx)
    size_D, size_dx = np.linalg.norm(D, axis=-1), np.linalg.norm(dx, axis=-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(size_dx > 0, size_D / size_dx, np.where(size_D > 0, np.inf, 0.0))


def perturbation_along(trajectory, nominal: Vehicle, t: np.ndarray, x: np.ndarray,
                       xdot: np.ndarray, K: np.ndarray) -> np.ndarray:
    """κ(t) of a logged run: t (n,), plant states x (n, 6), their ẋ (n, 6), gains K (n, 2, 6).

    ẋ_ref = f(x_ref, u_ff) of the nominal model, exact because the inversion makes
    (x_ref, u_ff) a solution of eq. (5). Shape (n,).
    """
    x_ref, u_ff = reference_from_flat(trajectory.flat(np.asarray(t, dtype=float), 4), nominal)
    A, B = jacobians(x_ref, u_ff, nominal)
    return perturbation_gain(x, x_ref, xdot, state_derivative(x_ref, u_ff, nominal), A, B, K)


def met_perturbation(t: np.ndarray, x: np.ndarray, x_ref: np.ndarray, u: np.ndarray,
                     u_ff: np.ndarray, nominal: Vehicle) -> np.ndarray:
    """κ(t) = ‖D‖/‖Δx‖ the run actually met, from logged data alone. (n,).

    D = Δẋ − A_cΔx with A_cΔx = AΔx + BΔu and Δu = u − u_ff the logged feedback
    (= −KΔx), so no gain is needed; Δẋ is the central difference of the logged
    Δx = x − x_ref (second order in the 1 ms step). Linear in what the log holds.
    Computed in blocks of MET_BLOCK steps (each with its neighbours, so every value is the
    one of the whole series): memory does not grow with the log (the Jacobians are (n, 6, 6)).
    """
    n = len(t)
    if n <= MET_BLOCK:
        return _met(t, x, x_ref, u, u_ff, nominal)
    out = np.empty(n)
    for a in range(0, n, MET_BLOCK):
        b = min(a + MET_BLOCK, n)
        lo, hi = max(a - 2, 0), min(b + 2, n)       # central differences need each side's neighbour
        part = _met(t[lo:hi], x[lo:hi], x_ref[lo:hi], u[lo:hi], u_ff[lo:hi], nominal)
        out[a:b] = part[a - lo:b - lo]
    return out


MET_BLOCK = 50_000


def _met(t, x, x_ref, u, u_ff, nominal: Vehicle) -> np.ndarray:
    dx = x - x_ref
    dxdot = np.gradient(dx, t, axis=0, edge_order=2)
    A, B = jacobians(x_ref, u_ff, nominal)
    D = dxdot - np.einsum("nij,nj->ni", A, dx) - np.einsum("nij,nj->ni", B, u - u_ff)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.linalg.norm(D, axis=1) / np.linalg.norm(dx, axis=1)
