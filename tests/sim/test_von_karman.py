"""Von Kármán turbulence, Dryden's q_g and the 1 − cos gust: formulas, realisation, determinism."""

import itertools
import math
import pickle

import numpy as np
import pytest

from planquad.sim.gusts import CosineGust
from planquad.sim.turbulence import VON_KARMAN_BAND, VON_KARMAN_TERMS, Dryden, VonKarman, _normals_tagged

A = 1.339


def test_the_approximation_against_the_exact_von_karman_spectra_in_db():
    # The exact formulas of MIL-F-8785C written out again, in x = L ω / V.
    x = np.logspace(math.log10(VON_KARMAN_BAND[0]), math.log10(VON_KARMAN_BAND[1]), 20001)
    exact_u = 2 / math.pi / (1 + (A * x) ** 2) ** (5 / 6)
    exact_w = (1 + 8 / 3 * (A * x) ** 2) / (1 + (A * x) ** 2) ** (11 / 6) / math.pi
    v = VonKarman(intensity=(1.0, 1.0), scale_lengths=(1.0, 1.0), airspeed=1.0, span=1.0)
    f = x / (2 * math.pi)
    model = v.model_psd(f) / (2 * math.pi)
    db = 10 * np.log10(model[:, :2] / np.stack([exact_u, exact_w], axis=1))
    print(f"\napproximation error over L ω / V in {VON_KARMAN_BAND}: u {db[:, 0].min():+.3f} .. "
          f"{db[:, 0].max():+.3f} dB, w {db[:, 1].min():+.3f} .. {db[:, 1].max():+.3f} dB")
    assert np.abs(db).max() < 0.09
    np.testing.assert_allclose(v.psd(f)[:, :2] / (2 * math.pi), np.stack([exact_u, exact_w], axis=1), rtol=1e-12)
    # q is w through the same factor in both: the same error.
    np.testing.assert_allclose(model[:, 2] / model[:, 1], v.psd(f)[:, 2] / v.psd(f)[:, 1], rtol=1e-12)
    # Unit variance exactly, and positive weights.
    assert sum(w for _, w in VON_KARMAN_TERMS) == pytest.approx(1.0, rel=1e-14)
    assert all(w > 0 for _, w in VON_KARMAN_TERMS)


def test_von_karman_is_the_same_however_it_is_asked():
    half = np.arange(8001) * 0.00125
    whole = VonKarman(seed=7, span=0.2).air(half)
    cuts = [0, 5, 333, 334, 2900, 4100, 7999, len(half)]
    v = VonKarman(seed=7, span=0.2)
    backwards = {i: v.air(half[a:b]) for i, (a, b) in reversed(list(enumerate(itertools.pairwise(cuts))))}
    assert np.array_equal(np.concatenate([backwards[i] for i in range(len(cuts) - 1)]), whole)
    assert np.array_equal(pickle.loads(pickle.dumps(v)).air(half), whole)
    assert not np.array_equal(VonKarman(seed=8, span=0.2).air(half), whole)
    assert np.array_equal(v.velocity(half), whole[:, :2])


def test_dryden_air_keeps_the_legacy_bits_and_adds_q():
    t = np.arange(20001) * 0.0005
    legacy = Dryden(seed=3).at(t)
    d = Dryden(seed=3, span=0.2)
    air = d.air(t)
    assert np.array_equal(air[:, :2], Dryden(seed=3).velocity(t))
    assert np.array_equal(d.at(t), legacy)            # the force model: unchanged by span / air
    assert np.array_equal(Dryden(seed=3, span=0.2).at(t), legacy)
    assert np.array_equal(pickle.loads(pickle.dumps(d)).air(t), air)
    with pytest.raises(ValueError, match="span"):
        Dryden(seed=3).air(t)


def test_dryden_q_is_the_exact_state_space_recursion():
    # Step the joint (w, q) discretisation itself over chunk boundaries and compare.
    d = Dryden(seed=3, span=0.5)
    n = 10000
    z = _normals_tagged(3, 0, 0, n)
    fq = d._rotation.parts[0][1][0]
    x = fq.start_factor @ z[0, 1:4]
    expect = np.zeros(n)
    for k in range(n):
        if k:
            x = fq.transition @ x + fq.step_factor @ z[k, 1:4]
        expect[k] = x[2]
    np.testing.assert_allclose(d.rotation(np.arange(n) * d.sample_time), expect * d.intensities()[1],
                               rtol=0, atol=1e-9)


@pytest.mark.parametrize("field, value", [
    ("severity", "extreme"), ("intensity", (-0.1, 1.0)), ("scale_lengths", (0.0, 1.0)), ("airspeed", 0.0),
    ("sample_time", 5e-5), ("seed", -1), ("span", 0.0), ("span", math.nan), ("span", True),
])
def test_bad_von_karman_parameters(field, value):
    with pytest.raises(ValueError, match=field):
        VonKarman(**{field: value})
    if field == "span":
        with pytest.raises(ValueError, match=field):
            Dryden(**{field: value})


def test_von_karman_filters_outside_their_range_are_refused():
    with pytest.raises(ValueError, match="moves too little"):
        VonKarman(scale_lengths=(1e9, 1e9), airspeed=1e-3, sample_time=1e-4)


def test_cosine_gust_is_the_mil_formula():
    g = CosineGust(amplitude=(2.0, -1.0), start=1.0, length=10.0, airspeed=5.0, rate=0.3)
    t = np.linspace(0, 5, 501)
    x = 5.0 * (t - 1.0)   # distance flown into the gust
    shape = np.where(x < 0, 0, np.where(x <= 10, 0.5 * (1 - np.cos(np.pi * x / 10)), 1.0))
    np.testing.assert_allclose(g.air(t), shape[:, None] * [2.0, -1.0, 0.3], rtol=0, atol=1e-15)
    p = CosineGust(amplitude=(1.0, 0.0), start=0.5, duration=2.0, shape="pulse")
    tp = np.array([0.0, 0.5, 1.5, 2.5, 3.5, 4.5, 100.0])
    np.testing.assert_allclose(p.air(tp)[:, 0], [0, 0, 0.5, 1.0, 0.5, 0.0, 0.0], atol=1e-15)
    # A pure function of time: any order, any blocks.
    assert np.array_equal(np.concatenate([g.air(t[:200]), g.air(t[200:])]), g.air(t))


@pytest.mark.parametrize("settings, match", [
    ({"amplitude": (1.0, 0.0)}, "length"), ({"amplitude": (1.0, 0.0), "length": 3.0}, "airspeed"),
    ({"amplitude": (1.0, 0.0), "duration": 1.0, "length": 2.0}, "one of them"),
    ({"amplitude": (1.0, 0.0), "duration": 0.0}, "duration"), ({"amplitude": (1.0,), "duration": 1.0}, "amplitude"),
    ({"amplitude": (1.0, 0.0), "duration": 1.0, "shape": "square"}, "shape"),
    ({"amplitude": (1.0, 0.0), "duration": 1.0, "start": -1.0}, "start"),
    ({"amplitude": (math.inf, 0.0), "duration": 1.0}, "amplitude"),
])
def test_bad_gusts(settings, match):
    with pytest.raises(ValueError, match=match):
        CosineGust(**settings)
