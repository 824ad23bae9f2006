"""Gain schedules K(t): the paper's frozen-time LQR along the reference (§4), and a constant gain.

At each time the gain is the infinite-horizon LQR of the linearisation (A(t), B(t))
(eq. 46). Speed: one ARE per physics stage (40,000 for a 20 s run) would cost
seconds even batched. The gain varies on the reference's time scale, not the
physics step's, so the ARE is solved at knots every `spacing` seconds, many knots
in one batched eigen-decomposition of the Hamiltonian (with a horizon, up to
KNOT_BATCH ahead of need), and K(t) between knots is a cubic (Catmull-Rom)
interpolant. Its error is O(spacing³); tests measure it against the exact ARE at
every step and its effect on tracking.
"""

from __future__ import annotations

import math

import numpy as np

from planquad.controllers.margin import certified_gain
from planquad.controllers.riccati import gain_from_riccati, solve_care, with_error_integrals
from planquad.controllers.weights import LqrWeights
from planquad.reference.inversion import reference_from_flat
from planquad.vehicle.drag import jacobians_with_drag
from planquad.vehicle.dynamics import jacobians
from planquad.vehicle.params import Vehicle


KNOT_BATCH = 256          # knots solved in one call ahead of need, when a schedule knows its horizon


class ConstantGain:
    """One gain for all times (the textbook hover-point LQR). K shape (2, 6)."""

    def __init__(self, K: np.ndarray):
        self.K = np.asarray(K, dtype=float)

    def __call__(self, t: np.ndarray) -> np.ndarray:
        """K at each time. t (n,) → (n, 2, 6)."""
        return np.broadcast_to(self.K, (len(t), *self.K.shape)).copy()


class GainSchedule:
    """K(t) of the frozen-time design along a reference, for any times.

    Knots sit at j·spacing for integer j, independent of which times are asked for,
    so the gains at a time do not depend on how a run is cut into blocks.
    """

    def __init__(self, trajectory, vehicle: Vehicle, weights: LqrWeights, *, spacing: float,
                 integral: tuple[float, float] | None = None, inversion=None, horizon: float | None = None):
        if not (spacing > 0 and math.isfinite(spacing)):
            raise ValueError(f"gain spacing: expected a finite number > 0, got {spacing!r}")
        self.trajectory = trajectory
        self.vehicle = vehicle
        self.weights = weights
        self.spacing = spacing
        # Integral action (LQI): weights on ∫e_X, ∫e_Z; the gains then have 8 columns.
        self.integral = integral
        # The drag-aware design (a planquad.reference.inversion_drag.DragAwareInversion): its
        # reference, linearised with the rotor drag (planquad.vehicle.drag); None: eq. (5)'s.
        self.inversion = inversion
        # The last time a run will ask for (its duration), or None. With it, a call that lacks knots
        # solves up to KNOT_BATCH of them at once, up to the horizon's last: one batched eigen-
        # decomposition instead of one per block (each call costs ~0.5 ms beside its ~35 µs a knot).
        # A knot's gain depends on its time alone, so the bits are those of a solve per block.
        self.horizon = horizon
        self._first = 0                            # the knot index of _K[0] and _P[0]
        self._K: np.ndarray | None = None          # knot gains (m, 2, 6|8), knots _first … _first + m − 1
        self._P: np.ndarray | None = None          # and the ARE's P (m, 6|8, 6|8)
        self._kappa: dict[int, float] = {}         # and κ⁺, once asked for
        # The knots let go, as the prefix minima of their κ⁺ in knot order: (knot, κ⁺) where κ⁺ is
        # below every knot let go before it, so that kappa_min(until) is exact for any `until`
        # (a run that stopped in a block whose knots a prefetched table had already let go).
        self._kappa_records: list[tuple[int, float]] = []
        self._kappa_dropped = -1                   # the last knot of records dropped (bounded memory)

    def exact(self, t: np.ndarray) -> np.ndarray:
        """The ARE gain solved at each time itself. t shape (n,) → (n, 2, 6) (or (n, 2, 8) with integral)."""
        return self._solve(t)[0]

    def _solve(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(K, P) at each time: gains (n, 2, 6|8) and the ARE's solutions (n, 6|8, 6|8)."""
        t = np.asarray(t, dtype=float)
        if self.inversion is None:
            x_ref, u_ff = reference_from_flat(self.trajectory.flat(t, 4), self.vehicle)
            A, B = jacobians(x_ref, u_ff, self.vehicle)
        else:
            x_ref, u_ff = self.inversion.reference(self.trajectory.flat(t, self.inversion.order))
            A, B = jacobians_with_drag(x_ref, u_ff, self.inversion.vehicle, self.inversion.drag)
        Q = self.weights.Q_matrix
        if self.integral is not None:
            A, B = with_error_integrals(A, B)
            Q = np.diag([*self.weights.Q, *self.integral])
        R = self.weights.R_matrix
        P = solve_care(A, B, Q, R)
        return gain_from_riccati(B, P, R), P

    def kappa_plus(self, t: np.ndarray) -> np.ndarray:
        """κ⁺(t) of eq. (40) (corrected) for this design, linear between knots. t sorted (n,) → (n,).

        At a knot, λ_min(Q + KᵀRK) / (2 λ_max(P)) with P the ARE's solution: with
        Q̃ = Q + KᵀRK the Lyapunov equation A_cᵀP + PA_c = −Q̃ is the ARE itself, so no
        other solve is needed (planquad.controllers.margin checks the identity). NaN with integral action.
        A diagnostic, computed only when asked, from the knots' cached K and P.
        """
        if self.integral is not None:
            return np.full(len(t), np.nan)
        a, b = self._knots_solved_around(t)
        knots = list(range(a, b + 1))
        missing = [j for j in knots if j not in self._kappa]
        if missing:       # and those solved ahead: one batched call (each knot's κ⁺ is its own)
            missing += [j for j in range(b + 1, self._first + len(self._K)) if j not in self._kappa]
            rows = np.array(missing) - self._first
            K, P = self._K[rows], self._P[rows]
            R = self.weights.R_matrix
            kappa = certified_gain(P, self.weights.Q_matrix + np.swapaxes(K, -1, -2) @ R @ K)
            self._kappa.update(zip(missing, kappa.tolist()))
        return np.interp(t, np.array(knots) * self.spacing, [self._kappa[j] for j in knots])

    def zdot_row(self, t: np.ndarray) -> np.ndarray:
        """P(t)[3, :6], the ARE solution's vertical-velocity row, linear between knots. (n, 6).

        The adaptation of gravity needs e4ᵀ P e (gravity enters Zddot alone)."""
        a, b = self._knots_solved_around(t)
        rows = self._P[a - self._first:b + 1 - self._first, 3, :6]
        knots = np.arange(a, b + 1)
        return np.stack([np.interp(t, knots * self.spacing, rows[:, k]) for k in range(6)], axis=1)

    def _knots_solved_around(self, t: np.ndarray) -> tuple[int, int]:
        """The first and last knot bracketing sorted times t, solved (cached) for linear interpolation."""
        a, b = math.floor(t[0] / self.spacing), math.floor(t[-1] / self.spacing) + 1
        self._knot_range(a, b)
        return a, b

    def _knot_range(self, a: int, b: int) -> np.ndarray:
        """K at knots a … b (a ≤ b), shape (b − a + 1, 2, 6|8), a view of the cache.

        The cache holds a run of consecutive knots: those asked for, the one before them where it
        was held (a table's gains ask one knot earlier than its κ⁺), and with a horizon those
        solved ahead of need, at most KNOT_BATCH beyond the first unless more are asked for. Knots
        before that are let go, their κ⁺ kept as prefix minima.
        """
        held = self._K is not None
        lo, hi = (self._first, self._first + len(self._K) - 1) if held else (a, a - 1)
        if not (held and lo <= a and b <= hi):
            self._extend(a, b, lo, hi)
        o = a - self._first
        return self._K[o:o + b - a + 1]

    def _extend(self, a: int, b: int, lo: int, hi: int) -> None:
        """Make the cache hold knots a … b, reusing the held lo … hi (empty: hi < lo) where they meet."""
        held = lo <= hi
        new_lo = a - 1 if held and lo <= a - 1 <= hi else a
        new_hi = b
        if self.horizon is not None and b > hi:       # solve ahead, up to the horizon's last knot
            new_hi = max(b, min(a + KNOT_BATCH - 1, math.floor(self.horizon / self.spacing) + 2))
        meet = held and new_lo <= hi and lo <= new_hi
        if meet:          # held knots after the new ones stay held, up to a batch from the first
            new_hi = max(new_hi, min(hi, new_lo + KNOT_BATCH - 1))
            keep_lo, keep_hi = max(lo, new_lo), min(hi, new_hi)
        else:
            keep_lo, keep_hi = new_hi + 1, new_hi
        missing = np.array([*range(new_lo, keep_lo), *range(keep_hi + 1, new_hi + 1)])
        K, P = self._solve(missing * self.spacing)
        left = keep_lo - new_lo                        # how many of the missing lie before the kept
        kept = slice(keep_lo - lo, keep_hi + 1 - lo)
        self._K = np.concatenate([K[:left], *((self._K[kept],) if meet else ()), K[left:]])
        self._P = np.concatenate([P[:left], *((self._P[kept],) if meet else ()), P[left:]])
        self._first = new_lo
        # The knots let go before the first held: their minima, in knot order. A κ⁺ of a knot after
        # the last held stays (it is that knot's, whenever asked): records only ever grow forward.
        for j in sorted(j for j in self._kappa if j < new_lo):
            kappa = self._kappa.pop(j)
            if not self._kappa_records or kappa < self._kappa_records[-1][1]:
                self._kappa_records.append((j, kappa))
        if len(self._kappa_records) > 4096:        # the oldest: no run's end lies before them
            self._kappa_dropped = self._kappa_records[2047][0]
            del self._kappa_records[:2048]

    def kappa_min(self, until: float) -> tuple[float, float] | None:
        """(smallest κ⁺, its time) over the knots in [0, until] that `kappa_plus` has evaluated
        (a run evaluates every knot it passes), or None if none was; O(1) memory."""
        last = math.floor(until / self.spacing + 1e-9)
        floor = next(((k, j) for j, k in reversed(self._kappa_records) if j <= last), None)
        if floor is None and self._kappa_dropped >= 0:
            return None                            # its minimum was let go: computed afresh
        candidates = ([floor] if floor else []) + [(k, j) for j, k in self._kappa.items() if j <= last]
        if not candidates:
            return None
        value, j = min(candidates)
        return value, j * self.spacing

    def __call__(self, t: np.ndarray) -> np.ndarray:
        """Interpolated K(t). t shape (n,), sorted → (n, 2, 6)."""
        t = np.asarray(t, dtype=float)
        first = math.floor(t[0] / self.spacing) - 1
        K = self._knot_range(first, math.floor(t[-1] / self.spacing) + 2)
        # The fraction within a knot interval from t alone (not from `first`), so that
        # a time gets bit-identical gains whatever block it is asked for in.
        s = t / self.spacing
        j = np.floor(s)
        gains = catmull_rom(K.reshape(len(K), -1), j.astype(np.intp) - first, s - j)
        return gains.reshape(len(t), *K.shape[1:])


def catmull_rom(knots: np.ndarray, i: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Σ_k w_k(s) knots[i + k − 1] over k = 0 … 3, the Catmull-Rom interpolant at fraction s of
    knot interval [i, i + 1]. knots (m, c), i (n,) with 1 ≤ i ≤ m − 3, s (n,) → (n, c).

    The same operations in the same order as np.einsum("nk,nkj->nj", weights, neighbours)
    with `_catmull_rom_weights` (which this replaces: the bits are those, tested): products
    w_k · K, summed from 0 in k's order; without the (n, 4, c) gather of neighbours. Where i
    never decreases (sorted times), each knot's row is repeated for the times in its interval.
    """
    s2 = s * s
    s3 = s2 * s
    weights = (0.5 * (-s + 2 * s2 - s3), 1 - 2.5 * s2 + 1.5 * s3, 0.5 * (s + 4 * s2 - 3 * s3), 0.5 * (s3 - s2))
    if len(i) and (i[1:] >= i[:-1]).all():
        counts = np.bincount(i - i[0])
        first, m = i[0] - 1, len(counts)
        def rows(k):
            return np.repeat(knots[first + k:first + k + m], counts, axis=0)
    else:
        def rows(k):
            return knots.take(i + (k - 1), axis=0)
    with np.errstate(all="ignore"):                # as einsum, which raised no warnings (0 · inf)
        out = rows(0)
        out *= weights[0][:, None]
        out += 0.0                                  # einsum's sum starts at +0: −0 · w becomes +0
        for k in (1, 2, 3):
            term = rows(k)
            term *= weights[k][:, None]
            out += term
    return out


def _catmull_rom_weights(s: np.ndarray) -> np.ndarray:
    """Weights of knots j−1, j, j+1, j+2 at fraction s of [j, j+1]. Shape (n, 4).

    The cubic through knots j (s = 0) and j+1 (s = 1) with central-difference slopes.
    """
    s2 = s * s
    s3 = s2 * s
    return np.stack([0.5 * (-s + 2 * s2 - s3), 1 - 2.5 * s2 + 1.5 * s3,
                     0.5 * (s + 4 * s2 - 3 * s3), 0.5 * (s3 - s2)], axis=1)
