"""The pre-flight check on a coarse grid, refined only where a bound or an extreme can be reached.

planquad.reference.feasibility evaluates the inversion at every point of the run's half-step
grid (0.25-0.7 us a point in numpy: 11 ms for Case B's 20 s on a quiet machine). Here the same
grid is evaluated at every `stride`-th point first (a node), each node with its two grid
neighbours (rates and second derivatives are central differences at the grid's own spacing;
the thrust rates the full grid reports are such differences too). Between two nodes a and b
(h apart in time) a checked quantity q (rotor thrusts, theta_ref, thetadot_ref, Zddot_d + g,
the thrust rates) is held to the tighter of two bands (_band):

    (q_a + q_b) / 2 +- L h / 2,

L = RATE_SAFETY times the largest of q's rates at the two nodes and the secants of the gap and
of its neighbours, plus h/2 times q's second derivatives at the nodes; and, where q is C2 over
the gap (the reference's smoothness at least FLAT_ORDER[q] + 2, or, for a reference of analytic
pieces that says where they meet, `joins()`, a gap whose nodes' grid neighbours reach no join),
the largest over the gap of the smaller of the two ends' Taylor parabolas (_tangent_bound)

    min(q_a + rate_a s + C s^2/2,  q_b - rate_b (h - s) + C (h - s)^2/2),   0 <= s <= h,

C = RATE_SAFETY times the largest second derivative at the gap's nodes and their neighbours
(and its mirror image for the least value). A join's grid neighbours are nodes from the start.
A gap whose band could cross a bound (the ones feasibility checks) gets nodes SPLIT times
closer; one whose band can only reach beyond an extreme found so far (or equal it earlier than
where it was found) gets nodes around where its rate's secant crosses zero (CHAIN: the nearest
grid points, then ever wider), and each is looked at again, down to every grid point; only the
gaps inside flagged ones are tested again (the rest are proven already, and the extremes only
grow). What is left unevaluated is proven not to matter, so the first violation (time, field,
value) and every extreme with its time are those of the full grid, bit for bit: each evaluated
point is a grid point, computed by the same functions as there, and the extremes are the
nodes' (each at its first occurrence). `exact_extremes=False` (planquad run's verdict) refines
for the bounds alone, and takes the second-order bound only where the first-order band flags a
gap (the tighter band lies inside it: the same flags).

The rates are sampled ones, as in feasibility.periodic_proof: the proof holds where the nodes
resolve the reference. So it applies only to references that say on what time scale they
change (`time_scale()`, planquad.reference.shapes and .waypoints), with at least SCALE_POINTS
nodes per time scale; any non-finite value at a node hands the whole check back to the full grid.
"""

from __future__ import annotations

import math

import numpy as np

STRIDE = 128         # grid points between nodes, at most
MIN_STRIDE = 8       # below this, the full grid costs no more
SCALE_POINTS = 10    # nodes per trajectory.time_scale(), at least
SPLIT = 16           # a flagged gap is looked at again with nodes SPLIT times closer
RATE_SAFETY = 2.0    # the sampled rates' bound is doubled (as feasibility.periodic_proof's)
# A refinement that would evaluate more than this share of the grid hands the check to the full
# grid (as a non-finite node does): a point costs several times more here (small batches, the
# bands), so a reference near a bound everywhere (thrust_min 1e-9 below a 2000 s rest-to-rest's
# thrust: 2.9 M of 4 M points refined) took 5x the full grid's time, ~15 min at the step limit.
MAX_SHARE = 0.25
_KEYS = ("F1", "F2", "theta", "thetadot", "margin")       # evaluated at each point
ORDER = _KEYS + ("F1dot", "F2dot")                         # and the thrusts' central differences
BOUNDED = ("F1", "F2", "theta", "margin")                  # those a bound applies to
# The highest derivative of the flat outputs each quantity depends on (eqs. 11, 17, 20).
FLAT_ORDER = {"F1": 4, "F2": 4, "theta": 2, "thetadot": 3, "margin": 2, "F1dot": 5, "F2dot": 5}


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
    full grid's central differences use): their series (`series()`, columns in _KEYS order), t,
    flat, x, u, thrust in chunks, each point's row in `row` (-1: not evaluated)."""

    def __init__(self, trajectory, evaluate, dt: float, n: int):
        self.trajectory, self.evaluate, self.dt = trajectory, evaluate, dt
        self.row = np.full(n + 2, -1, dtype=np.int64)       # by grid index + 1
        self.count = 0
        self.chunks: list[dict[str, np.ndarray]] = []
        self.finite = True                                  # every x and u so far
        self._series = np.empty((len(_KEYS), 0))             # one row a key, one column a point

    def add(self, index: np.ndarray) -> None:
        """Evaluate the grid points `index` (int64 in -1..n, any order, repeats allowed) not evaluated yet."""
        new = _unique(index[self.row[index + 1] < 0])
        if not len(new):
            return
        t = new * self.dt
        flat = self.trajectory.flat(t, 4)
        series, x, u, thrust = self.evaluate(flat)
        self.row[new + 1] = np.arange(self.count, self.count + len(new))
        self.count += len(new)
        self.chunks.append({"t": t, "flat": flat, "x": x, "u": u, "thrust": thrust})
        self.finite = self.finite and bool(np.isfinite(x).all() and np.isfinite(u).all())
        rows = np.empty((len(_KEYS), len(new)))            # one row a key (np.stack's cost, not its work)
        for c, key in enumerate(_KEYS):
            rows[c] = series[key]
        self._series = np.concatenate([self._series, rows], axis=1) if self.chunks[1:] else rows

    def series(self, index: np.ndarray) -> np.ndarray:
        """The series at grid indices `index` (all evaluated). Shape (len(_KEYS), len(index)): a row
        a key (np.take: a third of fancy indexing's time at these sizes)."""
        return np.take(self._series, self.row[index + 1], axis=1)

    def gather(self, index: np.ndarray) -> dict[str, np.ndarray]:
        """t, flat, x, u, thrust at grid indices `index` (all evaluated)."""
        rows = self.row[index + 1]
        return {key: np.concatenate([chunk[key] for chunk in self.chunks])[rows] for key in self.chunks[0]}


def check_coarse(trajectory, actuator, dt: float, n: int, stride: int, extremes: dict, *, evaluate,
                 first_violation, exact_extremes: bool = True):
    """Grid points 0..n-1 of spacing dt: `extremes` (feasibility.Extreme by key) updated as a
    full-grid pass would, and the first violation (feasibility.Violation) or None; or False
    where a node is not finite (the caller then evaluates the full grid). Also the number of
    grid points evaluated. exact_extremes False: gaps are refined for the bounds alone, and
    the extremes are those of the points evaluated.

    evaluate(flat) -> (series by _KEYS, x, u, thrust) and first_violation(t, flat, x, u, thrust,
    series) -> Violation or None are feasibility's own (this module does not import it: one
    layer, no cycle), so every point is computed and judged as the full grid's."""
    points = _Points(trajectory, evaluate, dt, n)
    nodes = _unique(np.append(np.arange(0, n, stride, dtype=np.int64), n - 1))
    limited = actuator is not None and actuator.limited
    low_thrust = actuator.thrust_min if limited else 0.0
    # The columns the bands are taken of: every one for the extremes, the bounded ones (the
    # thrusts, theta, the margin) for the verdict alone (a column's band is its own: the same
    # flags, in ~4/7 of the work).
    banded = list(range(len(ORDER))) if exact_extremes else [ORDER.index(key) for key in BOUNDED]
    F, THETA, MARGIN = [banded.index(ORDER.index(key)) for key in ("F1", "theta", "margin")]
    # Which quantities are C2, for _band's second-order bound: each needs the reference's
    # derivatives up to FLAT_ORDER[key] continuous, and two more.
    smoothness = float(getattr(trajectory, "smoothness", 0.0))
    smooth = np.array([smoothness >= FLAT_ORDER[key] + 2 for key in ORDER])[banded]
    # A reference of analytic pieces (`joins()`: where they meet) is C2 in every quantity over a
    # gap whose nodes' grid neighbours reach no join.
    joins = getattr(trajectory, "joins", None)
    joins = np.sort(np.asarray(joins(), dtype=float)) if callable(joins) and not smooth.all() else None
    if joins is not None:
        # Nodes at the two grid points either side of each join (and one beyond each), so that
        # every gap with points inside is clear of the joins from the first round on.
        j = np.floor(joins[(joins >= 0) & (joins <= (n - 1) * dt)] / dt).astype(np.int64)
        nodes = _unique(np.minimum(np.maximum(np.concatenate([nodes, j - 1, j, j + 1, j + 2]), 0), n - 1))
    k = len(ORDER)
    columns = np.arange(2 * k)
    offsets = np.array([[-1], [0], [1]], dtype=np.int64)
    # The extremes over every node so far (value, grid index of its first occurrence):
    # minus each column's least, then each one's greatest.
    best, where = np.full(2 * k, -np.inf), np.zeros(2 * k, dtype=np.int64)
    # `work`: the nodes looked at in this round, the gaps between them flagged or proven; only
    # the gaps inside the last round's flagged ones are `open` (the rest are proven already,
    # and their nodes are there for their secants).
    work, open_ = nodes, nodes[1:] - nodes[:-1] > 1
    near_bound = False
    while True:
        around = (work + offsets).ravel()          # work - 1, work, work + 1
        if points.count and points.count + np.count_nonzero(points.row[around + 1] < 0) > MAX_SHARE * n:
            return False, points.count             # near a bound almost everywhere: the full grid's cheaper
        points.add(around)
        signed = _at_nodes(points, work, around)
        if not (points.finite and np.isfinite(signed[:2, 1]).all()):
            return False, points.count
        # The least and the greatest of each column at once: the greatest of [-values, values].
        both = signed[0].reshape(2 * k, -1)
        i = np.argmax(both, axis=1)
        v, w = both[columns, i], work[i]
        take = (v > best) | ((v == best) & (w < where))
        best[take], where[take] = v[take], w[take]
        if not open_.any():
            break
        clean = smooth
        if joins is not None:
            reach = np.searchsorted(joins, np.array([work[:-1] - 1, work[1:] + 1]) * dt)
            clean = smooth[:, None] | (reach[0] == reach[1])
        h = (work[1:] - work[:-1]) * dt
        if exact_extremes:
            reach = _reach(signed, h, clean)
            flag = _near_signed(reach, F, THETA, MARGIN, low_thrust, actuator.thrust_max if limited else None)
        else:
            # The first-order band first: where it keeps every gap clear, so does the tighter
            # one (its band lies inside), and the second-order bound is not taken.
            args = (signed[:, :, banded], h, clean)
            flag = _near_signed(_reach(*args, second_order=False), F, THETA, MARGIN, low_thrust,
                                actuator.thrust_max if limited else None)
            if flag.any():
                flag = _near_signed(_reach(*args), F, THETA, MARGIN, low_thrust,
                                    actuator.thrust_max if limited else None)
        near_bound = near_bound or bool(flag.any())     # a violation can only lie in such a gap
        flag &= open_
        flagged = bool(flag.any())
        # Beyond an extreme of every node so far, or equal to it before where it was found.
        if exact_extremes:
            reach = reach.reshape(2 * k, -1)
            top = best[:, None]
            beyond = (~(reach <= top) | ((reach == top) & (work[:-1] < where[:, None]))) & open_
            below, above = beyond[:k].T, beyond[k:].T
            extreme = np.logical_or.reduce(beyond, axis=0) & ~flag
            extremes_left = bool(extreme.any())
        else:
            extreme, extremes_left = np.zeros_like(flag), False
        if not (flagged or extremes_left):
            break
        # A gap near a bound is split SPLIT ways; one that can only hold an extreme gets nodes
        # around where the extreme is predicted (_around_extremes), fewer and closer to it.
        inside = _split(work[:-1][flag], work[1:][flag]) if flagged else np.zeros(0, dtype=np.int64)
        if extremes_left:
            plus = signed[:2, 1]                       # the values and their rates, (k, len(work)) each
            around_extremes = _around_extremes(work, plus[0].T, plus[1].T, below, above, extreme)
            inside = np.concatenate([inside, around_extremes])
        flag |= extreme
        a, b = work[:-1][flag], work[1:][flag]
        nodes = np.concatenate([nodes, inside])
        # The next round: the flagged gaps' nodes, and one proven node beyond each for its secant.
        g = np.flatnonzero(flag)
        context = np.concatenate([work[np.maximum(g - 1, 0)], work[np.minimum(g + 2, len(work) - 1)]])
        work = _unique(np.concatenate([a, b, inside, context]))
        g = np.searchsorted(a, work[:-1], side="right") - 1
        open_ = (g >= 0) & (work[1:] <= b[np.maximum(g, 0)]) & (work[1:] - work[:-1] > 1)
    # The extremes over every node, each at its first occurrence, as Extreme.update over the
    # nodes in order would give them (the bits of an evaluated point's t: index * dt).
    # Extreme.update(t, [least, greatest]) in Python floats (its argmin, argmax: the first of equals).
    for key, extreme in extremes.items():
        j = ORDER.index(key)
        values, times = (-float(best[j]), float(best[k + j])), (int(where[j]) * dt, int(where[k + j]) * dt)
        i, m = int(values[1] < values[0]), int(values[1] > values[0])
        if values[i] < extreme.low:
            extreme.low, extreme.t_low = values[i], times[i]
        if values[m] > extreme.high:
            extreme.high, extreme.t_high = values[m], times[m]
    if not near_bound:        # every gap's band, and so every node, kept clear of every bound
        return None, points.count
    nodes = _unique(nodes)
    values = points.series(nodes)
    t = nodes * dt                                 # the bits of the evaluated points' t
    c = points.gather(nodes)
    series = {key: values[j] for j, key in enumerate(_KEYS)}
    return first_violation(t, c["flat"], c["x"], c["u"], c["thrust"], series), points.count


def _near(low, high, F, THETA, MARGIN, low_thrust, thrust_max):
    """The gaps whose band (low, high: columns F, F + 1 the thrusts, THETA, MARGIN) could cross a
    bound: the margin not above 0, |theta| not below 90 degrees, a thrust below low_thrust or
    above thrust_max (None: no upper bound). Bool, one per gap. The check takes _near_signed, in
    its layout; this is the plain statement it is held to (tests/reference/test_coarse_check_verdict.py)."""
    flag = ~(low[:, MARGIN] > 0)
    flag |= ~(np.degrees(np.maximum(np.abs(low[:, THETA]), np.abs(high[:, THETA]))) < 90)
    flag |= ~(low[:, F:F + 2] >= low_thrust).all(axis=1)
    if thrust_max is not None:
        flag |= ~(high[:, F:F + 2] <= thrust_max).all(axis=1)
    return flag


def _split(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Nodes strictly inside each gap (a, b) (int64 arrays), SPLIT times closer (every grid point
    at the last)."""
    step = np.maximum((b - a) // SPLIT, 1)
    count = (b - a - 1) // step
    offsets = np.arange(count.sum()) - np.repeat(np.cumsum(count) - count, count) + 1
    return np.repeat(a, count) + offsets * np.repeat(step, count)


def _unique(index: np.ndarray) -> np.ndarray:
    """The sorted distinct entries of an int64 array (np.unique's hash table costs milliseconds
    at these sizes in numpy 2.4). A stable sort (timsort) takes the sorted runs the callers
    concatenate (nodes - 1, nodes, nodes + 1) as runs: a third of the default sort's time."""
    if not len(index):
        return index
    index = np.sort(index, kind="stable")
    keep = np.empty(len(index), dtype=bool)
    keep[0] = True
    np.not_equal(index[1:], index[:-1], out=keep[1:])
    return index[keep]


def _at_nodes(points: _Points, nodes: np.ndarray, around: np.ndarray):
    """The checked quantities at the nodes (rows in ORDER), their rates and second derivatives
    (central differences over the nodes' grid neighbours; a thrust rate's second derivative: 0),
    each with its opposite: shape (3, 2, len(ORDER), len(nodes)), [values, rates, curvatures]
    [minus, plus][column][node]. around: nodes - 1, nodes, nodes + 1 concatenated."""
    dt, m, k = points.dt, len(nodes), len(ORDER)
    series = points.series(around)
    before, here, after = series[:, :m], series[:, m:2 * m], series[:, 2 * m:]
    signed = np.empty((3, 2, k, m))
    values, rate, curvature = signed[:, 1]
    keys = len(_KEYS)
    values[:keys] = here
    np.subtract(after, before, out=rate[:keys])
    rate[:keys] /= 2.0 * dt                            # np.gradient's central difference
    np.multiply(here, 2.0, out=curvature[:keys])
    np.subtract(after, curvature[:keys], out=curvature[:keys])
    curvature[:keys] += before
    curvature[:keys] /= dt * dt                        # (after - 2 here + before) / dt^2
    values[keys:] = rate[:2]                           # F1, F2: their rates are the last two rows
    rate[keys:] = curvature[:2]
    curvature[keys:] = 0.0
    np.negative(signed[:, 1], out=signed[:, 0])
    return signed


def _near_signed(reach, F, THETA, MARGIN, low_thrust, thrust_max):
    """_near of the band reach = [-low, high] (shape (2, k, gaps), from _reach): the same flags,
    -low's comparisons written as low's (-x > 0 is x < 0, -x >= c is x <= -c, |-x| = |x|)."""
    minus, high = reach
    flag = ~(minus[MARGIN] < 0)
    flag |= ~(np.degrees(np.maximum(np.abs(minus[THETA]), np.abs(high[THETA]))) < 90)
    flag |= ~((minus[F] <= -low_thrust) & (minus[F + 1] <= -low_thrust))
    if thrust_max is not None:
        flag |= ~((high[F] <= thrust_max) & (high[F + 1] <= thrust_max))
    return flag


def _reach(signed: np.ndarray, h: np.ndarray, smooth: np.ndarray, second_order: bool = True):
    """_band in _at_nodes' layout: [-low, high] of each column over each gap, shape (2, k, m-1),
    from signed (3, 2, k, m), h (m-1,), smooth (k,) or (k, m-1). The bits of _band's (the high of
    -q is minus q's low: -((q_a + q_b)/2 - slack) is (-q_a + -q_b)/2 + slack, each IEEE
    operation mirrored), on few temporaries and no concatenation."""
    (values, rate, curvature) = signed[:, 1]
    secant = values[:, 1:] - values[:, :-1]
    np.abs(secant, out=secant)
    secant /= h
    speed, bent = np.abs(rate), np.abs(curvature)
    steepest = np.maximum(speed[:, :-1], speed[:, 1:])
    np.maximum(steepest, secant, out=steepest)
    np.maximum(steepest[:, 1:], secant[:, :-1], out=steepest[:, 1:])
    np.maximum(steepest[:, :-1], secant[:, 1:], out=steepest[:, :-1])
    # The nodes' second derivatives, and the secant of their rates (some point of the gap has
    # that second derivative: the thrust rates' own, not sampled at the nodes, are bounded so).
    turn = rate[:, 1:] - rate[:, :-1]
    np.abs(turn, out=turn)
    turn /= h
    bend = np.maximum(bent[:, :-1], bent[:, 1:])
    np.maximum(bend, turn, out=bend)
    slack = h / 2 * bend
    slack += steepest                  # steepest + h/2 bend: the one IEEE sum either way round
    slack *= RATE_SAFETY
    slack *= h
    slack /= 2
    q = signed[0]                      # [-q, q]
    reach = q[:, :, :-1] + q[:, :, 1:]
    reach /= 2
    reach += slack
    every = bool(smooth.all())
    if not (second_order and (every or smooth.any())):
        return reach
    # The neighbours' nodes too, where the neighbouring gap is C2 as well (a node's second
    # difference across a join is no curvature of either piece).
    if smooth.ndim == 1:
        smooth = smooth[:, None]
    fair = bend if every else np.where(smooth, bend, 0.0)
    wide = bend.copy()
    np.maximum(wide[:, 1:], fair[:, :-1], out=wide[:, 1:])
    np.maximum(wide[:, :-1], fair[:, 1:], out=wide[:, :-1])
    rates = signed[1]
    tangent = _tangent_bound(q[:, :, :-1], q[:, :, 1:], rates[:, :, :-1], rates[:, :, 1:],
                             RATE_SAFETY * wide, h)
    if every:
        return np.minimum(reach, tangent, out=reach)
    return np.where(smooth, np.minimum(reach, tangent), reach)


# Where a gap may hold an extreme, nodes at these offsets (grid points) from where it is predicted:
# a few neighbours, then spaced ever wider, so the second-order band proves the rest of the gap.
CHAIN = np.array([0, -1, 1, -2, 2, -3, 3, -4, 4, -8, 8, -16, 16, -36, 36, -108, 108], dtype=np.int64)


def _around_extremes(work, values, rates, below, above, gaps):
    """Nodes strictly inside each gap in `gaps` (bool, len(work) - 1) where below or above (bool,
    (len(work) - 1, k): the gap may hold q's least or greatest value) is set: CHAIN around the
    zero of q's rate interpolated linearly between the gap's nodes (its secant), or around the
    better node where the rate does not change sign the right way. int64, any order."""
    g, k = np.nonzero((below | above) & gaps[:, None])
    if not len(g):
        return np.zeros(0, dtype=np.int64)
    a, b = work[g], work[g + 1]
    sign = np.where(above[g, k], 1.0, -1.0)           # a minimum is the maximum of -q
    qa, qb = sign * values[g, k], sign * values[g + 1, k]
    ra, rb = sign * rates[g, k], sign * rates[g + 1, k]
    with np.errstate(all="ignore"):
        crossing = a + np.rint((b - a) * (ra / (ra - rb)))
    turns = (ra > 0) & (rb < 0) & np.isfinite(crossing)
    centre = np.where(turns, crossing, np.where(qa >= qb, a, b)).astype(np.int64)
    chain = centre[:, None] + CHAIN
    return np.minimum(np.maximum(chain, (a + 1)[:, None]), (b - 1)[:, None]).ravel()


def _band(q: np.ndarray, rate: np.ndarray, curvature: np.ndarray, h: np.ndarray, smooth: np.ndarray,
          second_order: bool = True):
    """(low, high) of each column of q over each gap between consecutive nodes. q, rate, curvature
    (m, k), h (m-1, 1), smooth (k,) or (m-1, k) -> two of shape (m-1, k).

    Every column: q's rate bound L (the nodes' rates, the gap's and its neighbours' secants, and
    h/2 times the nodes' second derivatives, doubled) gives (q_a + q_b)/2 +- L h/2. Where q is
    twice continuously differentiable over the gap (`smooth`), also the second-order bound: C
    the largest second derivative at the gap's nodes and their neighbours, doubled, each end's
    Taylor bound q_a + rate_a s + C s^2/2 (and its mirror images), the smaller of the two at
    each point (_tangent_bound); the band is then the tighter of the two. Near an extreme this
    one flags the gaps beside it alone. second_order False: the first band alone (never tighter).
    The check takes _reach, the same bits in its layout; this is the plain statement it is held to.
    """
    secant = np.abs(q[1:] - q[:-1]) / h
    speed, bent = np.abs(rate), np.abs(curvature)
    steepest = np.maximum(np.maximum(speed[:-1], speed[1:]), secant)
    steepest[1:] = np.maximum(steepest[1:], secant[:-1])
    steepest[:-1] = np.maximum(steepest[:-1], secant[1:])
    # The nodes' second derivatives, and the secant of their rates (some point of the gap has
    # that second derivative: the thrust rates' own, not sampled at the nodes, are bounded so).
    bend = np.maximum(np.maximum(bent[:-1], bent[1:]), np.abs(rate[1:] - rate[:-1]) / h)
    slack = RATE_SAFETY * (steepest + h / 2 * bend) * h / 2
    middle = (q[:-1] + q[1:]) / 2
    low, high = middle - slack, middle + slack
    every = bool(smooth.all())
    if second_order and (every or smooth.any()):
        # The neighbours' nodes too, where the neighbouring gap is C2 as well (a node's second
        # difference across a join is no curvature of either piece).
        fair = bend if every else np.where(smooth, bend, 0.0)
        wide = bend.copy()
        wide[1:] = np.maximum(wide[1:], fair[:-1])
        wide[:-1] = np.maximum(wide[:-1], fair[1:])
        bound = RATE_SAFETY * wide
        # q's columns and -q's side by side: the high of -q is minus q's low.
        k = q.shape[1]
        both, slopes = np.concatenate([q, -q], axis=1), np.concatenate([rate, -rate], axis=1)
        tangent = _tangent_bound(both[:-1], both[1:], slopes[:-1], slopes[1:], np.concatenate([bound, bound], axis=1), h)
        if every:
            high, low = np.minimum(high, tangent[:, :k]), np.maximum(low, -tangent[:, k:])
        else:
            high = np.where(smooth, np.minimum(high, tangent[:, :k]), high)
            low = np.where(smooth, np.maximum(low, -tangent[:, k:]), low)
    return low, high


def _tangent_bound(qa, qb, ra, rb, bound, h):
    """The largest value over [0, h] of min(qa + ra s + bound s^2/2, qb - rb (h - s) + bound
    (h - s)^2/2): q's maximum over a gap where |q''| <= bound. The two parabolas differ by a
    linear function of s, so the minimum is one of them on each side of where they cross, and
    each is convex: its largest value is at the gap's ends or at the crossing."""
    bh = bound * h                      # reused: the same bits as bound * h * h / 2's first product
    slope = ra - rb + bh
    with np.errstate(all="ignore"):
        cross = (qb - qa - rb * h + bh * h / 2) / slope
        inside = (cross > 0) & (cross < h)
        at_cross = qa + ra * cross + bound * cross * cross / 2
    return np.maximum(np.maximum(qa, qb), np.where(inside, at_cross, -np.inf))
