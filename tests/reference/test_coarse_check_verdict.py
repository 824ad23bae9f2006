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


def test_the_signed_layout_gives_the_bands_and_flags_of_band_and_near_bit_for_bit():
    """check_coarse works on [-q, q] rows with the nodes last (_at_nodes, _reach, _near_signed:
    no axis-1 concatenations or reductions); its [-low, high] are _band's (low, high), negated
    and transposed, bit for bit, and its flags _near's, on random bands with equal values,
    zeros of both signs, infinities and NaN among them."""
    from planquad.reference.coarse_check import _near_signed, _reach

    rng = np.random.default_rng(34)
    for trial in range(300):
        m, k = int(rng.integers(2, 40)), int(rng.integers(5, 8))
        q, rate, curvature = (rng.normal(scale=s, size=(m, k)) for s in (5.0, 20.0, 100.0))
        for a in (q, rate, curvature):
            hostile = rng.random(a.shape) < 0.05
            a[hostile] = rng.choice([0.0, -0.0, np.inf, -np.inf, np.nan, 1e300, -1e-310], size=hostile.sum())
        q[rng.random(m) < 0.2] = q[0]                       # flat stretches: equal neighbours
        h = rng.uniform(1e-3, 0.2, size=(m - 1, 1))
        smooth = rng.random((m - 1, k)) < 0.6 if trial % 2 else rng.random(k) < 0.7
        signed = np.empty((3, 2, k, m))
        signed[:, 1] = np.array([q, rate, curvature]).transpose(0, 2, 1)
        np.negative(signed[:, 1], out=signed[:, 0])
        for second_order in (False, True):
            with np.errstate(all="ignore"):
                low, high = _band(q, rate, curvature, h, smooth, second_order=second_order)
                reach = _reach(signed, h[:, 0], smooth.T, second_order=second_order)
            for want, got in ((-low.T, reach[0]), (high.T, reach[1])):
                number = ~np.isnan(want)                    # a NaN's sign bit is no number's
                assert np.array_equal(number, ~np.isnan(got))
                assert np.array_equal(want[number].view(np.int64), got[number].view(np.int64))
            limits = ((0.0, None), (float(rng.uniform(0, 3)), float(rng.uniform(3, 10))))
            for low_thrust, thrust_max in limits:
                with np.errstate(all="ignore"):
                    want = _near(low, high, 0, 2, 3, low_thrust, thrust_max)
                    got = _near_signed(reach, 0, 2, 3, low_thrust, thrust_max)
                assert np.array_equal(want, got)
