"""Finite-horizon time-varying LQR along the reference (Drake's FiniteHorizonLinearQuadraticRegulator).

Problem, for the linearisation Δẋ = A(t) Δx + B(t) Δu of eq. (5) about (x_ref, u_ff):

    min  Δx(tf)ᵀ Qf Δx(tf) + ∫_{t0}^{tf} (Δxᵀ Q Δx + Δuᵀ R Δu) dt

solved by Δu = −K(t) Δx with K(t) = R⁻¹ B(t)ᵀ P(t), where P(t) = P(t)ᵀ ⪰ 0 is the
cost-to-go matrix (cost from t on = Δx(t)ᵀ P(t) Δx(t)) and solves the Riccati
differential equation, backward from P(tf) = Qf:

    −Ṗ = P A + Aᵀ P − P B R⁻¹ Bᵀ P + Q.

As in Drake: Qf defaults to the zero matrix (FiniteHorizonLinearQuadraticRegulatorOptions:
"If unset, then Qf will be set to the zero matrix"), there is no cross term N, and
Drake's affine terms (k0, sx, s0) vanish because the reference satisfies eq. (5)
exactly (c(t) = f(x_ref, u_ff) − ẋ_ref ≡ 0). With Qf = 0 the gains fade to K(tf) = 0
over the last few closed-loop time constants; to track up to the end of a run,
either put tf past the run's end (the reference is defined for all t) or pass
Qf = the ARE solution at tf (measured on the default circle, Q = 10 I, R = I:
‖K(tf − 1 s)‖ ≈ 0.41 of the frozen-time gain with Qf = 0, ≈ 0.99 with Qf = P_ARE(tf)).

Method (why not RK4 on the Riccati equation: 4000 steps of a dozen small numpy
calls each cost ≈ 0.2 s in Python). P = Y X⁻¹ where [X; Y] solves the *linear*
Hamiltonian system ż = H(t) z, H = [[A, −B R⁻¹ Bᵀ], [−Q, −Aᵀ]]. Its one-step
transition over each knot interval is computed for all intervals at once (4th-order
Magnus expansion at the two Gauss points, batched matrix exponential); the
sequential backward sweep is then one 12×6 product and one 6×6 solve per knot,
restarting from [I; P] each step so nothing grows (the Davison–Maki instability
needs many steps without renormalising). Global error O(spacing⁴).
Between knots P is a cubic Hermite interpolant using Ṗ from the Riccati equation
itself at the knots (error O(spacing⁴)); B(t) is evaluated exactly at the asked times.
Measured at the default 5 ms: P within 2e-8 (relative) of DOP853 at rtol 1e-11 on the
default circle; 20 s of it is built in ≈ 0.05 s.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg.lapack import dgesv

from planquad.controllers.riccati import gain_from_riccati, hamiltonian
from planquad.controllers.weights import LqrWeights
from planquad.errors import DesignError
from planquad.reference.inversion import reference_from_flat
from planquad.vehicle.dynamics import jacobians
from planquad.vehicle.params import Vehicle

_GAUSS_OFFSET = math.sqrt(3) / 6     # Gauss–Legendre nodes at 1/2 ∓ √3/6 of the interval
SPACING = 0.005                      # s between knots; all are held: ~1.4 MB a second of horizon (measured)


class FiniteHorizonLqr:
    """P(t) and K(t) of the finite-horizon LQR on [t0, tf] for any linearisation.

    `linearisation(t)` maps times (m,) to (A (m, n, n), B (m, n, k)); Q (n, n) ⪰ 0,
    R (k, k) ≻ 0, Qf (n, n) ⪰ 0 (None: zero, as in Drake). Knots sit at
    t0 + j (tf − t0)/N, j = 0..N, N = ceil((tf − t0)/spacing), so the first and last
    knots are t0 and tf exactly and P(tf) = Qf bit for bit. Memory: 2 (N + 1) n×n
    matrices (≈ 2.3 MB for 20 s at 5 ms with n = 6).
    """

    def __init__(self, linearisation, Q: np.ndarray, R: np.ndarray, *, t0: float, tf: float,
                 Qf: np.ndarray | None = None, spacing: float = SPACING):
        if not (math.isfinite(t0) and math.isfinite(tf) and tf > t0):
            raise ValueError(f"horizon: expected finite t0 < tf, got t0 = {t0!r}, tf = {tf!r}")
        if not (spacing > 0 and math.isfinite(spacing)):
            raise ValueError(f"spacing: expected a finite number > 0, got {spacing!r}")
        self.linearisation = linearisation
        self.Q, self.R = np.asarray(Q, dtype=float), np.asarray(R, dtype=float)
        self.t0, self.tf = float(t0), float(tf)
        self.Qf = _checked_terminal_cost(Qf, len(self.Q))
        self.n = max(1, math.ceil((self.tf - self.t0) / spacing - 1e-9))
        self.h = (self.tf - self.t0) / self.n
        self.knots = self._times(np.arange(self.n + 1, dtype=float))
        # A hostile Q or model overflows the sweep (e^{-Ω} first): said once below, in one line, not
        # as numpy's RuntimeWarnings and then a 'diverged' run with non-finite gains.
        with np.errstate(all="ignore"):
            self._P = self._sweep_backward()
            self._Pdot = self._riccati_rhs(self._P, *linearisation(self.knots))
        finite = np.isfinite(self._P).all(axis=(1, 2)) & np.isfinite(self._Pdot).all(axis=(1, 2))
        if not finite.all():
            last = int(np.flatnonzero(~finite)[-1])       # the sweep runs backward: where it was lost
            raise DesignError(_NO_SWEEP + f" (P leaves the floats at t = {self.knots[last]:.6g} s)")

    def P(self, t: np.ndarray) -> np.ndarray:
        """Cost-to-go matrix P(t). t shape (m,), in [t0, tf] → (m, n, n)."""
        i, s = self._locate(t)
        h00, h10, h01, h11 = (w[:, None, None] for w in _hermite_basis(s))
        # Cubic Hermite on [knot i, knot i+1]; the slopes are dP/ds = h·Ṗ.
        return (h00 * self._P[i] + h01 * self._P[i + 1]
                + self.h * (h10 * self._Pdot[i] + h11 * self._Pdot[i + 1]))

    def __call__(self, t: np.ndarray) -> np.ndarray:
        """Gain K(t) = R⁻¹ B(t)ᵀ P(t), B exact at t. t shape (m,), in [t0, tf] → (m, k, n).

        Same call as planquad.controllers.schedule.GainSchedule, so it can stand in for it.
        """
        t = np.atleast_1d(np.asarray(t, dtype=float))
        _, B = self.linearisation(t)
        return gain_from_riccati(B, self.P(t), self.R)

    def _times(self, u: np.ndarray) -> np.ndarray:
        """Times at knot coordinate u ∈ [0, N]; u = N gives tf exactly."""
        return self.t0 + (self.tf - self.t0) * (u / self.n)

    def _hamiltonian(self, t: np.ndarray) -> np.ndarray:
        """H(t) = [[A, −B R⁻¹ Bᵀ], [−Q, −Aᵀ]]. Shape (m, 2n, 2n)."""
        return hamiltonian(*self.linearisation(t), self.Q, self.R)

    def _sweep_backward(self) -> np.ndarray:
        """P at every knot, from P(tf) = Qf back to t0. Shape (N + 1, n, n)."""
        j = np.arange(self.n, dtype=float)
        H1 = self._hamiltonian(self._times(j + 0.5 - _GAUSS_OFFSET))
        H2 = self._hamiltonian(self._times(j + 0.5 + _GAUSS_OFFSET))
        h, n_state = self.h, len(self.Q)
        # 4th-order Magnus: z(t_{j+1}) ≈ exp(Ω_j) z(t_j); going back is exp(−Ω_j).
        omega = 0.5 * h * (H1 + H2) + (math.sqrt(3) / 12) * h * h * (H2 @ H1 - H1 @ H2)
        back = _expm(-omega)
        left, right = back[:, :, :n_state].copy(), back[:, :, n_state:].copy()
        P = np.empty((self.n + 1, n_state, n_state))
        P[-1] = P_next = self.Qf
        for k in range(self.n - 1, -1, -1):
            Z = left[k] + right[k] @ P_next            # [X; Y] at t_k from [I; P(t_{k+1})]
            # P = Y X⁻¹, i.e. Pᵀ = X⁻ᵀ Yᵀ. LAPACK directly: np.linalg.solve's checks
            # cost 3× the solve itself on a 6×6.
            _, _, P_transposed, info = dgesv(Z[:n_state].T, Z[n_state:].T)
            if info != 0:
                raise DesignError(_NO_SWEEP + f" (X singular at t = {self.knots[k]:.6g} s)")
            P[k] = P_next = P_transposed.T
        P[:-1] = 0.5 * (P[:-1] + np.swapaxes(P[:-1], 1, 2))   # only round-off is asymmetric
        return P

    def _riccati_rhs(self, P: np.ndarray, A: np.ndarray, B: np.ndarray) -> np.ndarray:
        """Ṗ = −(P A + Aᵀ P − P B R⁻¹ Bᵀ P + Q). Shapes (m, n, n)."""
        PA, PB = P @ A, P @ B
        PGP = PB @ np.linalg.solve(self.R, np.swapaxes(PB, -1, -2))
        PGP = 0.5 * (PGP + np.swapaxes(PGP, -1, -2))   # so that the interpolant is exactly symmetric
        return -(PA + np.swapaxes(PA, -1, -2) - PGP + self.Q)

    def _locate(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Interval index i (m,) and fraction s ∈ [0, 1] (m,) of each time."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        slack = 1e-9 * max(1.0, abs(self.t0), abs(self.tf))   # grid round-off, not extrapolation
        if t.size and (t.min() < self.t0 - slack or t.max() > self.tf + slack):
            raise ValueError(f"finite-horizon gains are defined on [{self.t0}, {self.tf}] s, "
                             f"asked for [{t.min()}, {t.max()}] s: build them with a horizon "
                             f"that covers the run")
        u = np.clip(self.n * ((t - self.t0) / (self.tf - self.t0)), 0.0, self.n)
        i = np.minimum(np.floor(u).astype(int), self.n - 1)
        return i, u - i


class FiniteHorizonGains(FiniteHorizonLqr):
    """The finite-horizon LQR along a reference: eq. (5) linearised about (x_ref, u_ff)
    of the nominal vehicle. K(t) shape (m, 2, 6), P(t) shape (m, 6, 6).
    """

    def __init__(self, trajectory, vehicle: Vehicle, weights: LqrWeights, *, t0: float,
                 tf: float, Qf: np.ndarray | None = None, spacing: float = SPACING):
        self.trajectory, self.vehicle, self.weights = trajectory, vehicle, weights
        super().__init__(self._along_reference, weights.Q_matrix, weights.R_matrix,
                         t0=t0, tf=tf, Qf=Qf, spacing=spacing)

    def _along_reference(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        x_ref, u_ff = reference_from_flat(self.trajectory.flat(t, 4), self.vehicle)
        return jacobians(x_ref, u_ff, self.vehicle)


_NO_SWEEP = ("the finite-horizon LQR cannot be designed: its Riccati sweep backward does not stay finite; "
             "check the nominal `model:` values and controller.Q, R, Qf")


def _checked_terminal_cost(Qf: np.ndarray | None, n_state: int) -> np.ndarray:
    if Qf is None:
        return np.zeros((n_state, n_state))
    Qf = np.array(Qf, dtype=float)
    if Qf.shape != (n_state, n_state) or not np.isfinite(Qf).all():
        raise ValueError(f"Qf: expected a finite {n_state}×{n_state} matrix, got shape {Qf.shape}")
    if not np.allclose(Qf, Qf.T, rtol=0, atol=1e-12 * max(1.0, np.abs(Qf).max())):
        raise ValueError("Qf: expected a symmetric matrix; pass (Qf + Qf.T) / 2")
    smallest = np.linalg.eigvalsh(Qf).min()
    if smallest < -1e-12 * max(1.0, np.abs(Qf).max()):
        raise ValueError(f"Qf: expected positive semi-definite, smallest eigenvalue {smallest:.3g}")
    return Qf


def _hermite_basis(s: np.ndarray) -> tuple[np.ndarray, ...]:
    """Cubic Hermite weights (value at 0, slope at 0, value at 1, slope at 1). Each (n,).

    Exact at s = 0 and s = 1 (weights 1, 0, 0, 0 and 0, 0, 1, 0), so knots are reproduced.
    """
    s2, s3 = s * s, s * s * s
    return 2 * s3 - 3 * s2 + 1, s3 - 2 * s2 + s, 3 * s2 - 2 * s3, s3 - s2


def _expm(X: np.ndarray) -> np.ndarray:
    """Matrix exponential, batched over the first axis. Shape (n, k, k).

    Scaling and squaring with a Taylor polynomial whose degree d is the smallest
    with θ^(d+1)/(d+1)! ≤ 2⁻⁵³, θ = max ‖X‖₁ after scaling to θ ≤ 1/2 (d = 9 at the
    default spacing). scipy.linalg.expm is ≈ 5× slower on thousands of small matrices.
    """
    theta = float(np.abs(X).sum(axis=-2).max())
    squarings = max(0, math.ceil(math.log2(theta / 0.5))) if theta > 0 else 0
    X = X / 2.0**squarings
    theta /= 2.0**squarings
    degree = 1
    while theta ** (degree + 1) / math.factorial(degree + 1) > 2.0**-53:
        degree += 1
    diagonal = np.arange(X.shape[-1])
    E = X / degree
    E[:, diagonal, diagonal] += 1.0
    for k in range(degree - 1, 0, -1):      # Horner: I + X (I + X/2 (I + ... (I + X/d)))
        E = X @ E
        E *= 1.0 / k
        E[:, diagonal, diagonal] += 1.0
    for _ in range(squarings):
        E = E @ E
    return E
