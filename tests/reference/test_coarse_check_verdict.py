"""The verdict's shortcut (planquad.reference.coarse_check): the first-order band first, the
second-order one only where that flags a gap. It holds because the tighter band lies inside the
first-order one, gap by gap and column by column, so it can only clear gaps the first flags."""

from __future__ import annotations

import numpy as np

from planquad.reference.coarse_check import _band, _near


def test_the_second_order_band_lies_inside_the_first_order_one():
    rng = np.random.default_rng(3)
    for trial in range(200):
        m, k = int(rng.integers(2, 40)), int(rng.integers(1, 8))
        q, rate, curvature = (rng.normal(scale=s, size=(m, k)) for s in (5.0, 20.0, 100.0))
        h = rng.uniform(1e-3, 0.2, size=(m - 1, 1))
        smooth = rng.random((m - 1, k)) < 0.6 if trial % 2 else rng.random(k) < 0.7
        low1, high1 = _band(q, rate, curvature, h, smooth, second_order=False)
        low2, high2 = _band(q, rate, curvature, h, smooth)
        assert (low2 >= low1).all() and (high2 <= high1).all()
        if k >= 5:
            for thrust_max in (None, float(rng.uniform(0, 10))):
                first = _near(low1, high1, 0, 2, 3, -1.0, thrust_max)
                second = _near(low2, high2, 0, 2, 3, -1.0, thrust_max)
                assert not (second & ~first).any()        # the second flags a subset of the first's
