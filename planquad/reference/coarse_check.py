"""The pre-flight check on a coarse grid, refined only where a bound or an extreme can be reached.

planquad.reference.feasibility evaluates the inversion at every point of the run's half-step
grid (0.35-0.7 us a point in numpy: 14 ms for Case B's 20 s). Here the same grid is evaluated
at every `stride`-th point first (a node). Between two nodes a and b (h = their distance in
time), a checked quantity q (rotor thrusts, theta_ref, thetadot_ref, Zddot_d + g, the thrust
rates) stays within

    (q_a + q_b) / 2 +- L h / 2,

L a bound on |dq/dt| over the gap: RATE_SAFETY times the largest of q's rates at the two
nodes and the secants of the gap and of its neighbours, plus h/2 times q's second derivative
at the nodes (rates and second derivatives are central differences at the grid's own
spacing: every node is evaluated with its two grid neighbours). A gap whose band could cross a
bound (the ones feasibility checks), or reach beyond the extremes found so far (or equal one
earlier than where it was found), is split at a SPLIT-th of its length and looked at again,
down to every grid point. What is left unevaluated is proven not to matter, so the first
violation (time, field, value) and every extreme with its time are those of the full grid,
bit for bit: each evaluated point is a grid point, computed by the same functions as there.

The rates are sampled ones, as in feasibility.periodic_proof: the proof holds where the nodes
resolve the reference. So it applies only to references that say on what time scale they
change (`time_scale()`, planquad.reference.shapes and .waypoints), with at least SCALE_POINTS
nodes per time scale; any non-finite value at a node hands the whole check back to the full grid.
"""

from __future__ import annotations

import math

import numpy as np

STRIDE = 64          # grid points between nodes, at most
MIN_STRIDE = 8       # below this, the full grid costs no more
SCALE_POINTS = 10    # nodes per trajectory.time_scale(), at least
SPLIT = 8            # a flagged gap is looked at again with nodes SPLIT times closer
RATE_SAFETY = 2.0    # the sampled rates' bound is doubled (as feasibility.periodic_proof's)
_KEYS = ("F1", "F2", "theta", "thetadot", "margin")       # evaluated at each point
RATES = {"F1dot": "F1", "F2dot": "F2"}                     # central differences of those


def node_stride(trajectory, inversion, dt: float) -> int | None:
    """Grid points between the first nodes, or None where the coarse check does not apply (the
    drag-aware feedforward, a reference without time_scale(), nodes too close to gain)."""
    scale = getattr(trajectory, "time_scale", None)
    if inversion is not None or not callable(scale):
        return None
    span = float(scale())
    if not span > 0:
        return None
    stride = STRIDE if math.isinf(span) else min(STRIDE, int(span / (SCALE_POINTS * dt)))
    return stride if stride >= MIN_STRIDE else None


class _Points:
    """The grid points evaluated so far (indices -1..n, the grid's and one beyond each end, as the
    full grid's central differences use): their series in `columns`, t, flat, x, u, thrust in
    chunks, each point's row in `row` (-1: not evaluated)."""

    def __init__(self, trajectory, nominal, dt: float, n: int):
        self.trajectory, self.nominal, self.dt = trajectory, nominal, dt
        self.row = np.full(n + 2, -1, dtype=np.int64)       # by grid index + 1
        self.count = 0
        self.chunks: list[dict[str, np.ndarray]] = []
        self.columns: dict[str, np.ndarray] = {key: np.empty(0) for key in _KEYS}

    def add(self, index: np.ndarray) -> None:
        """Evaluate the grid points `index` (int64 in -1..n, any order, repeats allowed) not evaluated yet."""
        from planquad.reference.feasibility import _series

        new = _unique(index[self.row[index + 1] < 0])
        if not len(new):
            return
        t = new * self.dt
        flat = self.trajectory.flat(t, 4)
        series, x, u, thrust = _series(flat, self.nominal, None)
        self.row[new + 1] = np.arange(self.count, self.count + len(new))
        self.count += len(new)
        self.chunks.append({"t": t, "flat": flat, "x": x, "u": u, "thrust": thrust})
        self.columns = {key: np.concatenate([self.columns[key], series[key]]) for key in _KEYS}

    def at(self, index: np.ndarray) -> np.ndarray:
        """Rows of grid indices `index` (all evaluated)."""
        return self.row[index + 1]

    def gather(self, index: np.ndarray) -> dict[str, np.ndarray]:
        """t, flat, x, u, thrust and the series at grid indices `index` (all evaluated)."""
        rows = self.at(index)
        out = {key: np.concatenate([chunk[key] for chunk in self.chunks])[rows] for key in self.chunks[0]}
        out.update({key: value[rows] for key, value in self.columns.items()})
        return out

    def finite(self) -> bool:
        return all(np.isfinite(chunk[key]).all() for chunk in self.chunks for key in ("x", "u"))


def check_coarse(trajectory, nominal, actuator, dt: float, n: int, stride: int, extremes: dict):
    """Grid points 0..n-1 of spacing dt: `extremes` (feasibility.Extreme by key) updated as a
    full-grid pass would, and the first violation (feasibility.Violation) or None; or False
    where a node is not finite (the caller then evaluates the full grid). Also the number of
    grid points evaluated."""
    from planquad.reference.feasibility import _first_violation_of, _limit_violation

    points = _Points(trajectory, nominal, dt, n)
    nodes = _unique(np.append(np.arange(0, n, stride, dtype=np.int64), n - 1))
    limited = actuator is not None and actuator.limited
    low_thrust = actuator.thrust_min if limited else 0.0
    while True:
        points.add(np.concatenate([nodes - 1, nodes, nodes + 1]))
        values, rates, curvatures = _at_nodes(points, nodes)
        if not (all(np.isfinite(v).all() for v in (*values.values(), *rates.values())) and points.finite()):
            return False, points.count
        gap = np.diff(nodes) > 1
        if not gap.any():
            break
        flag = np.zeros(len(nodes) - 1, dtype=bool)
        h = np.diff(nodes) * dt
        bands = {key: _band(values[key], rates[key], curvatures[key], h) for key in values}
        low, high = bands["margin"]
        flag |= ~(low > 0)
        low, high = bands["theta"]
        flag |= ~(np.degrees(np.maximum(np.abs(low), np.abs(high))) < 90)
        for r in ("F1", "F2"):
            low, high = bands[r]
            flag |= ~(low >= low_thrust)
            if limited:
                flag |= ~(high <= actuator.thrust_max)
        for key, (low, high) in bands.items():
            v = values[key]
            i, j = int(np.argmin(v)), int(np.argmax(v))
            start = nodes[:-1]
            flag |= ~(low >= v[i]) | ((low == v[i]) & (start < nodes[i]))
            flag |= ~(high <= v[j]) | ((high == v[j]) & (start < nodes[j]))
        flag &= gap
        if not flag.any():
            break
        a, b = nodes[:-1][flag], nodes[1:][flag]
        step = np.maximum((b - a) // SPLIT, 1)
        count = (b - a - 1) // step                  # new nodes strictly inside each gap
        offsets = np.arange(count.sum()) - np.repeat(np.cumsum(count) - count, count) + 1
        inside = np.repeat(a, count) + offsets * np.repeat(step, count)
        nodes = _unique(np.concatenate([nodes, inside]))
    c = points.gather(nodes)
    t = c["t"]
    for key, extreme in extremes.items():
        extreme.update(t, values[key])
    series = {key: c[key] for key in _KEYS}
    found = [v for v in (_first_violation_of(t, c["flat"], c["x"], c["u"], nominal, thrust=c["thrust"]),
                         _limit_violation(t, series, actuator)) if v is not None]
    return (min(found, key=lambda v: v.time) if found else None), points.count


def _unique(index: np.ndarray) -> np.ndarray:
    """The sorted distinct entries of an int64 array (np.unique's hash table costs milliseconds
    at these sizes in numpy 2.4)."""
    index = np.sort(index)
    return index[np.concatenate([[True], index[1:] != index[:-1]])] if len(index) else index


def _at_nodes(points: _Points, nodes: np.ndarray):
    """Each checked quantity at the nodes, its rate and its second derivative (central
    differences over the nodes' grid neighbours; a thrust rate's second derivative: 0)."""
    rows = [points.at(nodes - 1), points.at(nodes), points.at(nodes + 1)]
    dt = points.dt
    values, rates, curvatures = {}, {}, {}
    for key in _KEYS:
        q = points.columns[key]
        before, here, after = (q[r] for r in rows)
        values[key] = here
        rates[key] = (after - before) / (2.0 * dt)          # np.gradient's central difference
        curvatures[key] = (after - 2.0 * here + before) / (dt * dt)
    for key, of in RATES.items():
        values[key], rates[key] = rates[of], curvatures[of]
        curvatures[key] = np.zeros_like(values[key])
    return values, rates, curvatures


def _band(q: np.ndarray, rate: np.ndarray, curvature: np.ndarray, h: np.ndarray):
    """(low, high) of q over each gap between consecutive nodes. q, rate, curvature (m,), h (m-1,)."""
    secant = np.abs(np.diff(q)) / h
    steepest = np.maximum(np.abs(rate[:-1]), np.abs(rate[1:]))
    steepest = np.maximum(steepest, secant)
    steepest[1:] = np.maximum(steepest[1:], secant[:-1])
    steepest[:-1] = np.maximum(steepest[:-1], secant[1:])
    bend = np.maximum(np.abs(curvature[:-1]), np.abs(curvature[1:]))
    slack = RATE_SAFETY * (steepest + h / 2 * bend) * h / 2
    middle = (q[:-1] + q[1:]) / 2
    return middle - slack, middle + slack
