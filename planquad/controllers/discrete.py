"""The discrete-time design of the sampled law (controller.gain: discrete).

The flight computer updates the command every control period T from the state at
t_k = k·T; the command computed at t_k acts on the plant, held (zero-order hold),
over [t_k + D, t_{k+1} + D), D ≥ 0 the latency. In deviations from the reference
(δx = x − x_ref(t), δu = u − u_ff at the time the command acts) the linearisation
δẋ = A δx + B δu, frozen at t_k, samples exactly to

    δx_{k+1} = Φ δx_k + Γ1 δu_{k−m−1} + Γ0 δu_{k−m},
    Φ = e^{AT},  Γ0 = ∫_0^{T−D'} e^{As} ds B,  Γ1 = e^{A(T−D')} ∫_0^{D'} e^{As} ds B,

with D = m·T + D', m = floor(D/T), 0 ≤ D' < T (D/T is snapped to an integer within
1e-9 relative, so that D = 2·T gives m = 2, D' = 0, Γ1 = 0): over [t_k, t_k + D') the
command of t_{k−m−1} still acts, over [t_k + D', t_{k+1}) that of t_{k−m}.
The augmented state ξ_k = [δx_k; δu_{k−1}; …; δu_{k−p}] holds p = m + (1 if D' > 0
else 0) past commands in a shift register, and the law is

    δu_k = −Kx δx_k − Σ_{j=1..p} Ku_j δu_{k−j}

(D = 0: p = 0, the plain ZOH model δx_{k+1} = Φ δx_k + Γ0 δu_k and δu_k = −Kx δx_k).

The cost: the exact sampled equivalent of ∫ (δxᵀQδx + δuᵀRδu) dt over each period
with the held input (Van Loan's method): Σ_k δx_kᵀQd δx_k + 2 δx_kᵀNd δu_k + δu_kᵀRd δu_k.
With delay (p > 0) the same cost is put on the state at the instants t_k + D where the
commands land: over those instants the delayed plant is the delay-free ZOH model, so
the augmented model's LQR is the delay-free gain K0 on the state predicted to t_k + D
from δx_k and the commands in flight (predictor_gains; a DARE on the augmented state
is ill-conditioned beyond a few periods). DiscreteGains checks the augmented closed
loop's spectral radius at every knot. (sampled_cost's rectangle-rule option, Q·T on
δx_k and R·T on δu_k, is kept for the augmented DARE in the tests.)

Gains vary along the reference as in planquad.controllers.schedule: the DARE is solved
at knots j·spacing and the gain entries are Catmull-Rom interpolated between knots.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.linalg

from planquad.controllers.mpc_support import _one_thread
from planquad.controllers.schedule import _catmull_rom_weights
from planquad.controllers.weights import LqrWeights
from planquad.errors import DesignError
from planquad.reference.inversion import reference_from_flat
from planquad.vehicle.dynamics import jacobians
from planquad.vehicle.params import Vehicle

MAX_DELAY_PERIODS = 100      # commands in flight: the predictor's terms
_SNAP = 1e-9   # relative tolerance to which D/T counts as an integer


def split_delay(T: float, D: float) -> tuple[int, float]:
    """(m, D') with D = m·T + D', 0 ≤ D' < T; D/T within 1e-9 relative of an integer counts as one."""
    q = D / T
    nearest = round(q)
    if abs(q - nearest) <= _SNAP * max(1.0, abs(q)):
        return int(nearest), 0.0
    m = math.floor(q)
    return m, min(max(D - m * T, 0.0), T)


def _zoh_blocks(A: np.ndarray, B: np.ndarray, tau: float) -> tuple[np.ndarray, np.ndarray]:
    """(e^{Aτ}, ∫_0^τ e^{As} ds B) from one exponential of [[A, B], [0, 0]]·τ, batched."""
    n, r = A.shape[-1], B.shape[-1]
    M = np.zeros(np.broadcast_shapes(A.shape[:-2], B.shape[:-2]) + (n + r, n + r))
    M[..., :n, :n] = A
    M[..., :n, n:] = B
    E = scipy.linalg.expm(M * tau)
    return E[..., :n, :n], E[..., :n, n:]


def zoh_with_delay(A: np.ndarray, B: np.ndarray, T: float, D: float = 0.0
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """The sampled model with a delayed ZOH input, batched over leading axes.

    A (..., n, n), B (..., n, r) → (Φ (..., n, n), Γ0 (..., n, r), Γ1 (..., n, r), p):
    δx_{k+1} = Φ δx_k + Γ1 δu_{k−m−1} + Γ0 δu_{k−m} (module docstring); Γ1 = 0 when D' = 0.
    """
    if not (T > 0 and math.isfinite(T)):
        raise ValueError(f"sampling period: expected a finite number > 0, got {T!r}")
    if not (D >= 0 and math.isfinite(D)):
        raise ValueError(f"delay: expected a finite number >= 0, got {D!r}")
    A, B = np.asarray(A, dtype=float), np.asarray(B, dtype=float)
    m, rest = split_delay(T, D)
    if rest == 0.0:
        Phi, Gamma0 = _zoh_blocks(A, B, T)
        return Phi, Gamma0, np.zeros_like(Gamma0), m
    late, Gamma0 = _zoh_blocks(A, B, T - rest)      # e^{A(T−D')}, Γ0
    early, integral = _zoh_blocks(A, B, rest)       # e^{AD'}, ∫_0^{D'} e^{As} ds B
    return late @ early, Gamma0, late @ integral, m + 1


def augmented(Phi: np.ndarray, Gamma0: np.ndarray, Gamma1: np.ndarray, p: int
              ) -> tuple[np.ndarray, np.ndarray]:
    """The model of ξ_k = [δx_k; δu_{k−1}; …; δu_{k−p}], batched.

    Φ (..., n, n), Γ0, Γ1 (..., n, r) → Ad (..., n + r p, n + r p), Bd (..., n + r p, r).
    p is zoh_with_delay's: Γ1 (if nonzero) multiplies δu_{k−p} and Γ0 multiplies
    δu_{k−p+1} when Γ1 ≠ 0 (D' > 0), δu_{k−p} when Γ1 = 0 (δu_{k−0} = δu_k: the input, Bd).
    D' > 0 is read off Γ1 not being identically zero (zoh_with_delay returns exact zeros for D' = 0).
    """
    n, r = Gamma0.shape[-2:]
    lead = np.broadcast_shapes(Phi.shape[:-2], Gamma0.shape[:-2], Gamma1.shape[:-2])
    size = n + r * p
    Ad = np.zeros(lead + (size, size))
    Bd = np.zeros(lead + (size, r))
    Ad[..., :n, :n] = Phi
    delayed = p > 0 and np.any(Gamma1 != 0)
    m = p - 1 if delayed else p                      # Γ0 acts on δu_{k−m}

    def column(j):                                   # the columns of δu_{k−j}, j ≥ 1, in ξ_k
        return slice(n + r * (j - 1), n + r * j)

    if m == 0:
        Bd[..., :n, :] = Gamma0
    else:
        Ad[..., :n, column(m)] = Gamma0
    if delayed:
        Ad[..., :n, column(p)] = Gamma1
    if p > 0:
        Bd[..., n:n + r, :] = np.eye(r)              # δu_k becomes δu_{(k+1)−1}
        for j in range(1, p):                        # δu_{k−j} becomes δu_{(k+1)−(j+1)}
            Ad[..., column(j + 1), column(j)] = np.eye(r)
    return Ad, Bd


def sampled_cost(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray, T: float, p: int = 0
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(Qd (..., n + r p, n + r p), Rd (..., r, r), Nd (..., n + r p, r)) of the sampled cost.

    p = 0: Van Loan's exact ∫_0^T [δx; δu]ᵀ diag(Q, R) [δx; δu] dt along the held input,
    [[Qd, Nd], [Ndᵀ, Rd]] = F22ᵀ F12 from exp([[−Mᵀ, diag(Q, R)], [0, M]]·T), M = [[A, B], [0, 0]].
    p > 0: Qd = diag(Q·T, 0), Rd = R·T, Nd = 0 (module docstring). A (..., n, n), B (..., n, r).
    """
    A, B = np.asarray(A, dtype=float), np.asarray(B, dtype=float)
    Q, R = np.asarray(Q, dtype=float), np.asarray(R, dtype=float)
    n, r = B.shape[-2:]
    lead = np.broadcast_shapes(A.shape[:-2], B.shape[:-2])
    if p > 0:
        size = n + r * p
        Qd = np.zeros(lead + (size, size))
        Qd[..., :n, :n] = Q * T
        return Qd, np.broadcast_to(R * T, lead + (r, r)).copy(), np.zeros(lead + (size, r))
    k = n + r
    M = np.zeros(lead + (k, k))
    M[..., :n, :n] = A
    M[..., :n, n:] = B
    W = np.zeros((k, k))
    W[:n, :n] = Q
    W[n:, n:] = R
    C = np.zeros(lead + (2 * k, 2 * k))
    C[..., :k, :k] = -np.swapaxes(M, -1, -2)
    C[..., :k, k:] = W
    C[..., k:, k:] = M
    F = scipy.linalg.expm(C * T)
    cost = np.swapaxes(F[..., k:, k:], -1, -2) @ F[..., :k, k:]
    cost = (cost + np.swapaxes(cost, -1, -2)) / 2
    return cost[..., :n, :n], cost[..., n:, n:], cost[..., :n, n:]


def dlqr_gain(Ad: np.ndarray, Bd: np.ndarray, Qd: np.ndarray, Rd: np.ndarray,
              Nd: np.ndarray | None = None) -> np.ndarray:
    """K = (Rd + BdᵀPBd)⁻¹(BdᵀPAd + Ndᵀ) of the discrete ARE, batched over leading axes.

    Ad (..., k, k), Bd (..., k, r), Qd (..., k, k), Rd (..., r, r), Nd (..., k, r) → K (..., r, k).
    Raises DesignError where the DARE has no stabilising solution or the closed loop
    Ad − Bd K has a spectral radius ≥ 1.
    """
    Ad, Bd = np.asarray(Ad, dtype=float), np.asarray(Bd, dtype=float)
    k, r = Bd.shape[-2:]
    lead = np.broadcast_shapes(Ad.shape[:-2], Bd.shape[:-2], np.shape(Qd)[:-2], np.shape(Rd)[:-2],
                               () if Nd is None else np.shape(Nd)[:-2])
    Ad, Bd = np.broadcast_to(Ad, lead + (k, k)), np.broadcast_to(Bd, lead + (k, r))
    Qd, Rd = np.broadcast_to(Qd, lead + (k, k)), np.broadcast_to(Rd, lead + (r, r))
    Nd = np.zeros(lead + (k, r)) if Nd is None else np.broadcast_to(Nd, lead + (k, r))
    K = np.empty(lead + (r, k))
    for i in np.ndindex(*lead):
        a, b, s = Ad[i], Bd[i], Nd[i]
        try:
            P = scipy.linalg.solve_discrete_are(a, b, Qd[i], Rd[i], s=s)
        except (np.linalg.LinAlgError, ValueError) as error:
            raise DesignError(_NO_DARE + f" (at knot {_index(i)}: {error})") from None
        K[i] = np.linalg.solve(Rd[i] + b.T @ P @ b, b.T @ P @ a + s.T)
        radius = np.abs(np.linalg.eigvals(a - b @ K[i])).max()
        if not (radius < 1):
            raise DesignError(_NO_DARE + f" (at knot {_index(i)} the closed loop's spectral radius is {radius:.6g})")
    return K


def _index(i: tuple[int, ...]) -> str:
    return ", ".join(map(str, i)) or "0"


_NO_DARE = ("the discrete LQR cannot be designed: the discrete ARE has no stabilising solution "
            "(the sampled linearisation is not stabilisable or Q is not detectable, to working "
            "precision); check the nominal `model:` values, controller.rate, controller.delay "
            "and controller.Q, R")


def predictor_gains(A: np.ndarray, B: np.ndarray, K0: np.ndarray, T: float, D: float) -> np.ndarray:
    """[Kx | Ku_1 … Ku_p] of δu_k = −K0 x̂(t_k + D): the delay-free gain K0 (..., r, n) on the
    state predicted to when u_k lands, from δx_k and the commands still in flight. Batched.

    x̂(t_k + D) = e^{AD} δx_k + Σ_{j=1..m} e^{A(j−1)T} Γ_T δu_{k−j} + e^{AmT} Γ_{D'} δu_{k−m−1}
    (the last term when D' > 0), Γ_τ = ∫_0^τ e^{As} ds B. Over the landing instants the delayed
    plant is the delay-free ZOH model, so this is the augmented model's LQR with the cost on the
    state when each command lands: its closed loop keeps the delay-free poles, plus p·r at zero.
    """
    m, rest = split_delay(T, D)
    n = A.shape[-1]
    _, Gamma_T, _, _ = zoh_with_delay(A, B, T, 0.0)
    gains = [K0 @ scipy.linalg.expm(A * D)]
    step = scipy.linalg.expm(A * T)
    carry = np.broadcast_to(np.eye(n), A.shape)        # e^{A(j−1)T}
    for _ in range(m):
        gains.append(K0 @ carry @ Gamma_T)
        carry = carry @ step
    if rest > 0:
        _, Gamma_rest, _, _ = zoh_with_delay(A, B, rest, 0.0)
        gains.append(K0 @ carry @ Gamma_rest)
    return np.concatenate(gains, axis=-1)


class DiscreteGains:
    """The discrete design along a reference: Kx(t) (2, 6) and the past-command gains (2, 2p).

    Knots sit at j·spacing for integer j (as in GainSchedule), independent of which
    times are asked for; at each knot the linearisation along the reference is sampled
    (zoh_with_delay, augmented), the cost sampled (sampled_cost) and the DARE solved
    (dlqr_gain). Between knots the gain entries are Catmull-Rom interpolated.
    Passed as the `gains` of TrackingLaw, which calls gains(t) for Kx.
    """

    def __init__(self, trajectory, vehicle: Vehicle, weights: LqrWeights, *, period: float,
                 delay: float = 0.0, spacing: float):
        if not (isinstance(period, (int, float)) and math.isfinite(period) and period > 0):
            raise ValueError(f"controller.rate: expected a control period that is a finite number "
                             f"of seconds > 0, got {period!r}")
        if not (isinstance(delay, (int, float)) and math.isfinite(delay) and delay >= 0):
            raise ValueError(f"controller.delay: expected a finite number of seconds >= 0, got {delay!r}")
        if delay > MAX_DELAY_PERIODS * period * (1 + _SNAP):
            raise ValueError(f"controller.delay: {delay!r} s is more than {MAX_DELAY_PERIODS} control "
                             f"periods ({period!r} s, controller.rate)")
        if not (spacing > 0 and math.isfinite(spacing)):
            raise ValueError(f"gain spacing: expected a finite number > 0, got {spacing!r}")
        self.trajectory = trajectory
        self.vehicle = vehicle
        self.weights = weights
        self.period = float(period)
        self.delay = float(delay)
        self.spacing = spacing
        m, rest = split_delay(self.period, self.delay)
        self.p = m + (1 if rest > 0 else 0)
        self._cached: dict[int, np.ndarray] = {}   # the last call's knot gains (2, 6 + 2p), by knot index

    def exact(self, t: np.ndarray) -> np.ndarray:
        """The design solved at each time itself: [Kx | Ku_1 … Ku_p]. t (n,) → (n, 2, 6 + 2p)."""
        # One BLAS thread, as the MPC's stages: these are 6×6 to 10×10 problems, and OpenBLAS's
        # threads waiting on a loaded machine made them 5–27× slower (40 knots: 3.6 s against 0.13 s
        # at 10 Hz, 200 ms late); the same bits (tests/controllers/test_discrete.py).
        return _one_thread(self._exact, t)

    def _exact(self, t: np.ndarray) -> np.ndarray:
        # A hostile model or weights overflow e^{CT} and the DARE: what comes out is checked (scipy
        # refuses non-finite input, the closed loop's radius is checked), so the one line of
        # DesignError is all the user sees, not numpy's RuntimeWarnings before it.
        with np.errstate(all="ignore"):
            x_ref, u_ff = reference_from_flat(self.trajectory.flat(np.asarray(t, dtype=float), 4),
                                              self.vehicle)
            A, B = jacobians(x_ref, u_ff, self.vehicle)
            Phi, Gamma, _, _ = zoh_with_delay(A, B, self.period, 0.0)
            Qd, Rd, Nd = sampled_cost(A, B, self.weights.Q_matrix, self.weights.R_matrix, self.period, 0)
            try:
                K0 = dlqr_gain(Phi, Gamma, Qd, Rd, Nd)
                if self.p == 0:
                    return K0
                K = predictor_gains(A, B, K0, self.period, self.delay)
                Ad, Bd = augmented(*zoh_with_delay(A, B, self.period, self.delay))
                radius = np.abs(np.linalg.eigvals(Ad - Bd @ K)).max(axis=-1)
                if not (radius < 1).all():
                    i = int(np.argmax(radius))
                    raise DesignError(_NO_DARE + f" (at knot {i} the delayed closed loop's spectral radius "
                                                 f"is {radius[i]:.6g})")
                return K
            except DesignError as error:
                t = np.atleast_1d(t)
                raise DesignError(f"{error}, among the times {t[0]:.6g} … {t[-1]:.6g} s") from None

    def _knot_gains(self, knots: np.ndarray) -> np.ndarray:
        """Full gains at knots j·spacing, (len(knots), 2, 6 + 2p), reusing the previous call's overlap."""
        missing = [j for j in knots.tolist() if j not in self._cached]
        if missing:
            self._cached.update(zip(missing, self.exact(np.array(missing) * self.spacing)))
        self._cached = {j: self._cached[j] for j in knots.tolist()}
        return np.stack(list(self._cached.values()))

    def full(self, t: np.ndarray) -> np.ndarray:
        """Interpolated [Kx | Ku_1 … Ku_p]. t (n,), sorted → (n, 2, 6 + 2p)."""
        t = np.asarray(t, dtype=float)
        first = math.floor(t[0] / self.spacing) - 1
        knots = np.arange(first, math.floor(t[-1] / self.spacing) + 3)
        K = self._knot_gains(knots)
        s = t / self.spacing                    # the fraction from t alone: blocking-independent
        j = np.floor(s)
        neighbours = K.reshape(len(knots), -1)[(j.astype(int) - first)[:, None] + np.arange(-1, 3)]
        gains = np.einsum("nk,nkj->nj", _catmull_rom_weights(s - j), neighbours)
        return gains.reshape(len(t), *K.shape[1:])

    def __call__(self, t: np.ndarray) -> np.ndarray:
        """Kx(t), the gain on δx_k. t (n,), sorted → (n, 2, 6)."""
        return self.full(t)[..., :6]

    def past(self, t: np.ndarray) -> np.ndarray:
        """[Ku_1 … Ku_p](t), the gains on δu_{k−1} … δu_{k−p}. t (n,), sorted → (n, 2, 2p)."""
        return self.full(t)[..., 6:]
