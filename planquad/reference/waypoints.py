"""Waypoint references: minimum-snap splines, rest-to-rest moves, CSV waypoint files.

Same protocol as planquad.reference.shapes (planquad.reference.protocol): `flat(t, order)` has shape t.shape + (2, order + 1),
[..., 0, k] = X^(k)(t), [..., 1, k] = Z^(k)(t), analytic for order <= MAX_ORDER.

Each segment is stored as polynomial coefficients in its local time tau = (t - t_i) / T_i in
[0, 1], lowest power first: local time keeps the linear algebra well scaled for any
durations, and d^k/dt^k = T_i^-k d^k/dtau^k.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import math
import os
import pathlib

import numpy as np

from planquad.errors import ScenarioError
from planquad.files import read_regular_file
from planquad.reference.protocol import MAX_ORDER, check_order

# MinimumSnap: segments of DEGREE; derivatives 1..END_REST zero at both ends; 1..CONTINUITY
# continuous at interior waypoints; minimises the integral of derivative SNAP squared.
DEGREE, END_REST, CONTINUITY, SNAP = 9, 4, 6, 4
_P = np.polynomial.polynomial   # lowest power first, like the coefficients here
MAX_CSV_BYTES = 1 << 20

# The rest-to-rest steps s(0) = 0, s(1) = 1: degree 9 has s'..s'''' zero at both ends (s' peaks
# at 630/256), degree 11 has s'..s^(5) zero (s' peaks at 2772/1024).
_STEP9 = _P.polyint(630 * _P.polymul(_P.polypow([0.0, 1.0], 4), _P.polypow([1.0, -1.0], 4)))
_STEP11 = _P.polyint(2772 * _P.polymul(_P.polypow([0.0, 1.0], 5), _P.polypow([1.0, -1.0], 5)))
_STEP9_PEAK = 630 / 256


def _falling(j: np.ndarray, k: int) -> np.ndarray:
    """j (j-1) ... (j-k+1), the factor d^k/dtau^k brings down on tau^j (0 where j < k)."""
    return np.array([math.perm(i, k) for i in j], dtype=float)


def _derivative_table(coeffs: np.ndarray, durations: np.ndarray) -> np.ndarray:
    """Coefficients (in tau) of d^k/dt^k of each segment, k = 0..MAX_ORDER.

    coeffs (n, 2, d+1), durations (n,) -> shape (d + 1, n, 2, MAX_ORDER + 1), indexed
    [power, segment, axis, k]: power first, so that evaluation gathers contiguous rows.
    """
    n, _, width = coeffs.shape
    table = np.zeros((width, n, 2, MAX_ORDER + 1))
    for k in range(min(MAX_ORDER, width - 1) + 1):
        scaled = coeffs[..., k:] * _falling(np.arange(k, width), k) / durations[:, None, None] ** k
        table[:width - k, :, :, k] = scaled.transpose(2, 0, 1)
    return table


def _evaluate(t, order: int, knots: np.ndarray, table: np.ndarray, first, last) -> np.ndarray:
    """Piecewise polynomial on knots (n+1,), at rest at `first` before and at `last` after.

    table from _derivative_table; first, last (2,). Shape t.shape + (2, order + 1).
    """
    check_order(order)
    t = np.asarray(t, dtype=float)
    seg = np.clip(np.searchsorted(knots, t, side="right") - 1, 0, len(knots) - 2)
    tau = np.clip((t - knots[seg]) / (knots[seg + 1] - knots[seg]), 0.0, 1.0)
    out = np.zeros(t.shape + (2, order + 1))
    # tau repeated over each point's 2 (order + 1) coefficients: the Horner steps are then one
    # contiguous loop each, not a loop of order + 1 a point (a broadcast (n, 1, 1): 2.4x the time).
    tau = np.repeat(tau, 2 * (order + 1)).reshape(out.shape)
    # Horner, one coefficient at a time (small temporaries), every power's rows gathered at once.
    for power in table[::-1, ..., :order + 1].take(seg, axis=1):
        out *= tau
        out += power
    # Outside the knots the vehicle rests: the exact point, every derivative exactly 0.
    before, after = t < knots[0], t > knots[-1]
    out[before], out[after] = 0.0, 0.0
    out[before, :, 0], out[after, :, 0] = first, last
    return out


def _snap_gram(width: int) -> np.ndarray:
    """Q with c^T Q c = integral over tau in [0, 1] of (d^4 p / dtau^4)^2. Shape (width, width)."""
    f = _falling(np.arange(width), SNAP)
    j = np.arange(width)
    return np.outer(f, f) / np.maximum(j[:, None] + j[None, :] - 2 * SNAP + 1, 1)


def _qp(times: np.ndarray, points: np.ndarray):
    """The equality-constrained QP of MinimumSnap, per axis: min c^T H c subject to A c = b.

    c: one axis's (n, DEGREE+1) local coefficients, flattened. Time is in units of the mean
    duration, so H is the snap cost times mean^7 (the same minimiser).
    Returns H (10n, 10n) and A (8n + 2, 10n), sparse, and b (8n + 2, 2) for X and Z.
    """
    import scipy.sparse as sp   # only waypoint scenarios pay for scipy's import

    durations = np.diff(times)
    n, width = len(durations), DEGREE + 1
    ratio = durations.mean() / durations        # d^k/dt^k = ratio^k d^k/dtau^k in mean-duration units
    j = np.arange(width)
    rows, rhs = [], []      # each row: (columns, values), sparse: a row touches one or two segments

    def derivative(i, tau, k):
        return i * width + j, ratio[i] ** k * _falling(j, k) * float(tau) ** np.maximum(j - k, 0)

    def scaled(row, factor):
        return row[0], row[1] / factor

    for i, tau, point in ((0, 0, points[0]), (n - 1, 1, points[-1])):
        rows.append(derivative(i, tau, 0))
        rhs.append(point)
        for k in range(1, END_REST + 1):        # rows equal to 0 are scaled to O(1) entries
            rows.append(scaled(derivative(i, tau, k), ratio[i] ** k))
            rhs.append((0.0, 0.0))
    for i in range(1, n):                       # the interior knot between segments i-1 and i
        rows += [derivative(i - 1, 1, 0), derivative(i, 0, 0)]
        rhs += [points[i], points[i]]
        for k in range(1, CONTINUITY + 1):
            (left, a), (right, b) = derivative(i - 1, 1, k), derivative(i, 0, k)
            rows.append(scaled((np.concatenate([left, right]), np.concatenate([a, -b])),
                               max(ratio[i - 1], ratio[i]) ** k))
            rhs.append((0.0, 0.0))
    H = sp.block_diag([r ** (2 * SNAP - 1) * _snap_gram(width) for r in ratio], format="csr")
    row_index = np.concatenate([np.full(len(cols), r) for r, (cols, _) in enumerate(rows)])
    A = sp.csr_matrix((np.concatenate([v for _, v in rows]), (row_index, np.concatenate([c for c, _ in rows]))),
                      shape=(len(rows), n * width))
    return H, A, np.array(rhs, dtype=float)


def _solve_qp(H, A, b) -> np.ndarray:
    """Direct KKT solve [[2H, A^T], [A, 0]] [c; lambda] = [0; b]. Shape (10n, 2)."""
    import scipy.sparse as sp
    import scipy.sparse.linalg as spla

    kkt = sp.bmat([[2 * H, A.T], [A, None]], format="csc")
    rhs = np.vstack([np.zeros((H.shape[0], 2)), b])
    lu = spla.splu(kkt)
    x = lu.solve(rhs)
    x += lu.solve(rhs - kkt @ x)                # one refinement step: the monomial basis is ill-conditioned
    return x[:H.shape[0]]


def _profile_times(s: np.ndarray, v: float, a: float) -> np.ndarray:
    """When a smooth speed profile along a path passes its arc lengths s (k,), 0 first. Shape (k,).

    The speed ramps up as v step9(t / t_r) (t_r = 2.46 v / a: acceleration <= a), cruises at
    v, and ramps down the same way; v is lowered when the path is too short to reach it. (A
    trapezoid's abrupt ramps instead make the spline ring: it must reach cruise speed from
    snap-free rest within the first segment.)
    """
    length = s[-1]
    v = min(v, math.sqrt(length * a / _STEP9_PEAK))
    ramp_time = _STEP9_PEAK * v / a
    ramp_length = v * ramp_time / 2             # the step's mean is 1/2
    total = 2 * ramp_time + (length - 2 * ramp_length) / v
    u = np.linspace(0.0, 1.0, 4001)
    covered = v * ramp_time * _P.polyval(u, _P.polyint(_STEP9))   # distance after u * ramp_time

    def on_ramp(distance):
        return ramp_time * np.interp(distance, covered, u)
    return np.where(s <= ramp_length, on_ramp(s),
                    np.where(s >= length - ramp_length, total - on_ramp(length - s),
                             ramp_time + (s - ramp_length) / v))


MAX_WAYPOINTS = 5000        # a sparse KKT system of 18 x 5000 rows: solved in a second


def _as_points(points, field: str) -> np.ndarray:
    p = np.asarray(points, dtype=float)
    if p.ndim != 2 or p.shape[1] != 2 or p.shape[0] < 2:
        raise ValueError(f"{field}: expected shape (k, 2) with k >= 2 points [X, Z], got shape {p.shape}")
    if len(p) > MAX_WAYPOINTS:
        raise ValueError(f"{field}: {len(p)} points, expected at most {MAX_WAYPOINTS}")
    bad = np.flatnonzero(~np.isfinite(p).all(axis=1))
    if bad.size:
        raise ValueError(f"{field}[{bad[0]}]: expected finite numbers, got {p[bad[0]].tolist()}")
    return p


@dataclasses.dataclass(frozen=True)
class MinimumSnap:
    """Piecewise degree-9 polynomial through `points` at `times` with the least total snap.

    Minimises the integral over [t0, t_end] of X''''(t)^2 + Z''''(t)^2 subject to: through
    points[i] at times[i]; X', X'', X''', X'''' (and those of Z) zero at t0 = times[0] and at
    t_end = times[-1]; derivatives 1..6 continuous at every interior waypoint. Solved exactly
    (one sparse KKT system). The fifth derivative is left free (nonzero) at t0 and t_end.

    Smoothness: C^inf inside segments, C^6 at interior waypoints, C^4 at t0 and t_end, where
    it joins the rest held outside: before t0 at points[0], after t_end at points[-1]
    (position held, every derivative exactly 0).

    Why degree 9, not the textbook 7: a segment between two rests has 10 end conditions
    (position and derivatives 1..4 at each end), more than degree 7 has coefficients; and
    with snap itself pinned at the ends, minimum snap over all functions has no minimiser
    (its infimum wants snap to jump there), so the minimum is over degree-9 pieces. C^6 is
    the smoothness of the unpinned minimum-snap spline (2 * 4 - 2); imposing it leaves the
    optimiser 2 coefficients per interior waypoint and axis.

    points: shape (k, 2), k >= 2, [X, Z] in m. times: shape (k,), strictly increasing, in s.
    """

    points: tuple[tuple[float, float], ...]
    times: tuple[float, ...]
    _coeffs: np.ndarray = dataclasses.field(init=False, repr=False, compare=False)
    _table: np.ndarray = dataclasses.field(init=False, repr=False, compare=False)

    smoothness = 4   # C^6 between waypoints, C^4 where it joins the rest held outside

    def __post_init__(self):
        p = _as_points(self.points, "points")
        t = np.asarray(self.times, dtype=float)
        if t.shape != (len(p),):
            raise ValueError(f"times: expected shape ({len(p)},), one per point, got shape {t.shape}")
        for i, now in enumerate(map(float, t)):
            if not math.isfinite(now):
                raise ValueError(f"times[{i}]: expected a finite number, got {now!r}")
            if i and not now > t[i - 1]:
                raise ValueError(f"times[{i}]: times must increase strictly "
                                 f"({now!r} after {float(t[i - 1])!r})")
        object.__setattr__(self, "points", tuple((float(x), float(z)) for x, z in p))
        object.__setattr__(self, "times", tuple(map(float, t)))
        coeffs = _solve_qp(*_qp(t, p)).reshape(len(t) - 1, DEGREE + 1, 2).transpose(0, 2, 1)
        coeffs.flags.writeable = False
        object.__setattr__(self, "_coeffs", coeffs)
        object.__setattr__(self, "_table", _derivative_table(coeffs, np.diff(t)))

    @classmethod
    def from_limits(cls, points, *, max_speed: float, max_acceleration: float,
                    t0: float = 0.0) -> MinimumSnap:
        """Times for `points` (k, 2) keeping |velocity| <= max_speed, |acceleration| <= max_acceleration.

        First guess: each waypoint gets the time at which one smooth speed profile along the
        polyline (from rest to rest, within both limits; _profile_times) passes it, so the
        vehicle flows through interior waypoints. Then all durations are scaled by one factor
        s: the solution for durations s T is the first one slowed down (the cost scales by
        s^-7, the constraints not at all), with peak speed v/s and peak acceleration a/s^2,
        where v and a are exact polynomial maxima (max_norm), not samples. So
        s = max(v / max_speed, sqrt(a / max_acceleration)) makes the binding limit exact (to
        1e-9, inside) and the other hold. A lone segment takes 2.46 length / max_speed (the
        peak of the degree-9 step); many waypoints along a path approach length / max_speed.
        Consecutive equal points are refused: a segment of length 0 gets no time.
        """
        for name, value in (("max_speed", max_speed), ("max_acceleration", max_acceleration)):
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name}: expected a finite number > 0, got {value!r}")
        p = _as_points(points, "points")
        distance = np.hypot(*np.diff(p, axis=0).T)
        if np.any(distance == 0):
            i = int(np.flatnonzero(distance == 0)[0]) + 1
            raise ValueError(f"points[{i}]: equals points[{i - 1}]; a segment of length 0 gets "
                             "no time from the limits (remove the point, or give times)")
        elapsed = _profile_times(np.concatenate([[0.0], np.cumsum(distance)]), max_speed, max_acceleration)
        guess = cls(p, t0 + elapsed)
        scale = max(guess.max_norm(1) / max_speed, math.sqrt(guess.max_norm(2) / max_acceleration))
        return cls(p, t0 + elapsed * scale * (1 + 1e-9))    # 1e-9: round-off lands inside the limits

    @property
    def coefficients(self) -> np.ndarray:
        """Segment i's [X, Z] in tau = (t - times[i]) / (times[i+1] - times[i]), lowest power first.

        Shape (k - 1, 2, 10), read-only.
        """
        return self._coeffs

    @property
    def t_end(self) -> float:
        """The last waypoint's time: the reference rests from here on."""
        return self.times[-1]

    def flat(self, t, order: int = 4) -> np.ndarray:
        """Shape t.shape + (2, order + 1)."""
        return _evaluate(t, order, np.asarray(self.times), self._table, self.points[0], self.points[-1])

    def joins(self) -> np.ndarray:
        """The times where its pieces join, s (the waypoints': the reference is analytic between
        them; planquad check's coarse grid, planquad.reference.coarse_check). Shape (k,)."""
        return np.asarray(self.times, dtype=float)

    def time_scale(self) -> float:
        """The time over which the reference changes appreciably, s: the shortest segment over
        its degree (a degree-9 piece turns at most 8 times; planquad check's coarse grid,
        planquad.reference.coarse_check)."""
        return float(np.diff(self.times).min()) / DEGREE

    def snap_cost(self) -> float:
        """The minimised integral of X''''^2 + Z''''^2, exact from the coefficients. In m^2 / s^7."""
        per_segment = np.einsum("iaj,jl,ial->i", self._coeffs, _snap_gram(DEGREE + 1), self._coeffs)
        return float(np.sum(per_segment / np.diff(self.times) ** (2 * SNAP - 1)))

    def max_norm(self, order: int) -> float:
        """max over [t0, t_end] of |(X^(order), Z^(order))|, at the real roots of its slope."""
        check_order(order)
        best = 0.0
        grid = np.linspace(0.0, 1.0, 33)        # a safety net should round-off lose a root
        for c in self._table[..., order].transpose(1, 2, 0):   # (2, 10) per segment
            square = _P.polyadd(_P.polymul(c[0], c[0]), _P.polymul(c[1], c[1]))
            roots = np.roots(_P.polyder(square)[::-1]) if square.size > 1 else np.array([])
            tau = np.concatenate([grid, roots[(abs(roots.imag) < 1e-7) & (roots.real > 0)
                                              & (roots.real < 1)].real])
            best = max(best, float(_P.polyval(tau, square).max()))
        return math.sqrt(best)


@dataclasses.dataclass(frozen=True)
class RestToRest:
    """A straight move from `start` to `end` ([X, Z] in m) in `duration` s from time t0.

    P(t) = start + (end - start) s(tau), tau = (t - t0) / duration, where s is the degree-11
    step: s(0) = 0, s(1) = 1, s' = 2772 tau^5 (1 - tau)^5, so s'..s^(5) are zero at both ends.
    The speed peaks at the midpoint, 2772/1024 = 2.71 times the mean. At rest (held) outside
    [t0, t0 + duration]: C^5 everywhere, C^inf inside.
    """

    start: tuple[float, float]
    end: tuple[float, float]
    duration: float
    t0: float = 0.0
    _table: np.ndarray = dataclasses.field(init=False, repr=False, compare=False)

    smoothness = 5   # derivatives 1..5 vanish at both ends

    @property
    def t_end(self) -> float:
        return self.t0 + self.duration

    def __post_init__(self):
        p = _as_points([self.start, self.end], "start, end")
        if not (math.isfinite(self.duration) and self.duration > 0):
            raise ValueError(f"duration: expected a finite number > 0, got {self.duration!r}")
        if not math.isfinite(self.t0):
            raise ValueError(f"t0: expected a finite number, got {self.t0!r}")
        for name, value in (("start", tuple(map(float, p[0]))), ("end", tuple(map(float, p[1]))),
                            ("duration", float(self.duration)), ("t0", float(self.t0))):
            object.__setattr__(self, name, value)
        coeffs = np.outer(p[1] - p[0], _STEP11)
        coeffs[:, 0] += p[0]
        object.__setattr__(self, "_table", _derivative_table(coeffs[None], np.array([self.duration])))

    def flat(self, t, order: int = 4) -> np.ndarray:
        """Shape t.shape + (2, order + 1)."""
        knots = np.array([self.t0, self.t0 + self.duration])
        return _evaluate(t, order, knots, self._table, self.start, self.end)

    def joins(self) -> np.ndarray:
        """The times where its pieces join, s (the move's start and end: the reference is analytic
        between them; planquad check's coarse grid, planquad.reference.coarse_check). Shape (2,)."""
        return np.array([self.t0, self.t0 + self.duration])

    def time_scale(self) -> float:
        """The time over which the reference changes appreciably, s: the duration over the step's
        degree, 11 (planquad check's coarse grid, planquad.reference.coarse_check)."""
        return self.duration / 11


SNIPPET = 24     # characters of a CSV cell an error shows (escaped): a file not ours is not echoed


def _snippet(cell: str) -> str:
    """A cell of a CSV for an error line: quoted, escaped, at most SNIPPET characters."""
    from planquad.printable import printable

    return "'" + printable(cell, SNIPPET) + "'"


def from_csv(path: str | os.PathLike) -> MinimumSnap:
    """A MinimumSnap through the timed waypoints of a CSV file.

    The header names the columns t, X, Z once each, in any order; other columns are refused
    (a typo is not silently dropped). Every further non-blank line is one waypoint: t in s,
    strictly increasing, X and Z in m; at least 2. Any problem with the file raises
    ScenarioError `path:line: field: problem` (exit code 2).
    """
    source = os.fspath(path)

    def problem(line, message):
        return ScenarioError(f"{source}:{line}: {message}")

    try:
        raw = read_regular_file(pathlib.Path(path), MAX_CSV_BYTES, what="waypoint CSV file")
        text = raw.decode("utf-8-sig")                       # -sig: a spreadsheet's BOM
        reader = csv.reader(io.StringIO(text, newline=""))
        lines = [(reader.line_num, [cell.strip() for cell in row]) for row in reader
                 if any(cell.strip() for cell in row)]
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise ScenarioError(f"{source}: cannot read waypoints: {exc}") from None
    if not lines:
        raise problem(1, "missing header: expected the columns t, X, Z")
    header_line, header = lines[0]
    for name in header:
        if name not in ("t", "X", "Z") or header.count(name) > 1:
            # A file that is no CSV of ours (/etc/passwd) shows no more of itself than a bounded snippet.
            raise problem(header_line, f"column {_snippet(name)}: expected each of t, X, Z once, and nothing else")
    for name in ("t", "X", "Z"):
        if name not in header:
            raise problem(header_line, f"missing column {name}")
    rows = []
    for line, cells in lines[1:]:
        if len(cells) != len(header):
            raise problem(line, f"expected {len(header)} fields ({', '.join(header)}), got {len(cells)}")
        row = {}
        for name, cell in zip(header, cells):
            try:
                row[name] = float(cell)
            except ValueError:
                raise problem(line, f"{name}: expected a number, got {_snippet(cell)}") from None
            if not math.isfinite(row[name]):
                raise problem(line, f"{name}: expected a finite number, got {_snippet(cell)}")
        if rows and not row["t"] > rows[-1]["t"]:
            raise problem(line, f"t: times must increase ({row['t']!r} after {rows[-1]['t']!r})")
        rows.append(row)
    if len(rows) < 2:
        raise problem(lines[-1][0], f"expected at least 2 waypoint rows after the header, got {len(rows)}")
    return MinimumSnap([(row["X"], row["Z"]) for row in rows], [row["t"] for row in rows])
