"""MinimumSnap's piecewise evaluation (waypoints._evaluate, every power's rows gathered at once)
against a scalar Horner in Python floats, bit for bit (no fused multiply-add either way)."""

from __future__ import annotations

import numpy as np

from planquad.reference import waypoints
from planquad.reference.waypoints import MinimumSnap


def _scalar(t, order, knots, table, first, last):
    n = len(knots) - 1
    out = np.zeros((len(t), 2, order + 1))
    for i, ti in enumerate(t):
        if ti < knots[0] or ti > knots[-1]:
            out[i, :, 0] = first if ti < knots[0] else last
            continue
        seg = min(max(int(np.searchsorted(knots, ti, side="right")) - 1, 0), n - 1)
        tau = min(max((ti - knots[seg]) / (knots[seg + 1] - knots[seg]), 0.0), 1.0)
        for axis in range(2):
            for k in range(order + 1):
                value = 0.0
                for power in range(table.shape[0] - 1, -1, -1):
                    value = value * tau + float(table[power, seg, axis, k])
                out[i, axis, k] = value
    return out


def test_the_evaluation_is_a_scalar_horners_bit_for_bit():
    rng = np.random.default_rng(25)
    for _ in range(4):
        points = rng.uniform(-3, 3, size=(int(rng.integers(3, 7)), 2))
        times = np.cumsum(np.concatenate([[0.0], rng.uniform(0.5, 3.0, size=len(points) - 1)]))
        reference = MinimumSnap(times=tuple(times), points=tuple(map(tuple, points)))
        t = np.concatenate([rng.uniform(-1, times[-1] + 1, 300), times, [times[-1] + 0.25]])
        for order in range(5):
            got = reference.flat(t, order)
            want = _scalar(t, order, np.asarray(times), reference._table, points[0], points[-1])
            assert np.array_equal(got.view(np.int64), want.view(np.int64))
    empty = waypoints._evaluate(np.array([]), 4, np.asarray(times), reference._table, points[0], points[-1])
    assert empty.shape == (0, 2, 5)
