"""Dryden turbulence: the MIL-F-8785C spectra, their realisation, and bit-for-bit replay."""

import itertools
import math
import pickle

import numpy as np
import pytest
import scipy.integrate
import scipy.signal

from planquad.sim.turbulence import Dryden, _normals

BAND_TOL = 0.10      # 10 % of the PSD = 0.41 dB (and −10 % = −0.46 dB)
VARIANCE_TOL = 0.05
# A short-correlation configuration (L/V = 0.1 s and 0.05 s, corners at 1.6 and 3.2 Hz), so a
# 20000 s record has thousands of correlation times: the statistical scatter of the octave
# bands (about 2 % in the lowest) and of the variance (0.3 %) stays well inside the tolerances.
SPECTRAL = {"intensity": (1.0, 0.8), "scale_lengths": (2.0, 1.0), "airspeed": 20.0, "seed": 1,
            "sample_time": 0.01}
RECORD = 20000.0     # s
NPERSEG = 8192


def phi_omega(sigma, scale, v, omega):
    """The one-sided spectra per rad/s of MIL-F-8785C, written out again: [Φ_u, Φ_w]."""
    (su, sw), (lu, lw) = sigma, scale
    xu, xw = (lu * omega / v) ** 2, (lw * omega / v) ** 2
    return np.array([su**2 * 2 * lu / (math.pi * v) / (1 + xu),
                     sw**2 * lw / (math.pi * v) * (1 + 3 * xw) / (1 + xw) ** 2])


def test_spectra_integrate_to_the_variance_and_the_formulas_at_100_ft():
    d = Dryden(severity="moderate", altitude=100 * 0.3048, airspeed=7.0)
    # h = 100 ft, W20 = 30 kn: 0.177 + 0.0823 = 0.2593.
    sigma_w = 0.1 * 30 * 1852 / 3600
    sigma_u = sigma_w / 0.2593**0.4
    l_u = 100 / 0.2593**1.2 * 0.3048
    assert d.intensities() == pytest.approx((sigma_u, sigma_w), rel=1e-12)
    assert d.scales() == pytest.approx((l_u, 30.48), rel=1e-12)
    assert d.intensities() == pytest.approx((2.6481, 1.5433), rel=1e-4)   # by hand
    assert d.scales() == pytest.approx((153.98, 30.48), rel=1e-4)

    f = np.linspace(0, 3, 31)
    np.testing.assert_allclose(d.psd(f), 2 * math.pi * phi_omega(d.intensities(), d.scales(), 7.0,
                                                                   2 * math.pi * f).T, rtol=1e-12)
    for i in range(2):
        per_rad = scipy.integrate.quad(lambda w, i=i: phi_omega(d.intensities(), d.scales(), 7.0, w)[i],
                                       0, np.inf, epsabs=0, epsrel=1e-10)[0]
        per_hz = scipy.integrate.quad(lambda f, i=i: d.psd(np.array([f]))[0, i], 0, np.inf,
                                      epsabs=0, epsrel=1e-10)[0]
        assert per_rad == pytest.approx(d.intensities()[i] ** 2, rel=1e-7)
        assert per_hz == pytest.approx(d.intensities()[i] ** 2, rel=1e-7)


def test_altitude_is_clamped_to_the_low_altitude_range():
    assert Dryden(altitude=1.0).scales() == Dryden(altitude=10 * 0.3048).scales()
    assert Dryden(altitude=1.0).intensities() == Dryden(altitude=10 * 0.3048).intensities()
    # At 1000 ft, 0.177 + 0.000823 h = 1: L_u = L_w = h, σ_u = σ_w.
    assert Dryden(altitude=5000.0).scales() == pytest.approx((304.8, 304.8), rel=1e-12)
    assert Dryden(altitude=5000.0).intensities() == pytest.approx((0.77167, 0.77167), rel=1e-4)
    assert Dryden(altitude=500.0).scales() != Dryden(altitude=300.0).scales()


def _bands(f, measured, expected, low, high):
    """Octave-band averages of measured / expected − 1 from `low` up to `high` Hz. Shape (bands, 2)."""
    edges = low * 2.0 ** np.arange(40)
    edges = np.append(edges[edges < high], high)
    return np.array([measured[(f >= a) & (f < b)].mean(0) / expected[(f >= a) & (f < b)].mean(0) - 1
                     for a, b in itertools.pairwise(edges)])


def test_generated_spectrum_and_variance_match_the_analytic_ones():
    d = Dryden(**SPECTRAL)
    fs, n = 1 / d.sample_time, int(RECORD / d.sample_time)
    v = d.velocity(np.arange(n) * d.sample_time)   # grid times: no interpolation
    np.testing.assert_array_equal(v, d.grid(n))
    f, p = scipy.signal.welch(v, fs=fs, window="hann", nperseg=NPERSEG, axis=0)
    low = 8 * fs / NPERSEG   # 8 cycles of a Welch segment: above the window's leakage at DC

    # The sampled sequence has the aliased spectrum, which the exact discretisation reproduces.
    aliased = sum(d.psd(np.abs(f + k * fs)) for k in range(-200, 201))
    errors = _bands(f, p, aliased, low, 0.45 * fs)
    assert len(errors) >= 8
    assert np.abs(errors).max() < BAND_TOL, errors
    # Aliasing matters near fs/2 here (u falls as f⁻² only): the test can tell an inexact one.
    top = (f >= 0.3 * fs) & (f < 0.45 * fs)
    assert (aliased[top].mean(0) / d.psd(f[top]).mean(0) > 1.5).all()
    # Well below fs/2 the aliases are negligible: against the continuous spectrum itself.
    assert np.abs(_bands(f, p, d.psd(f), low, fs / 20)).max() < BAND_TOL

    variance = v.var(axis=0)
    np.testing.assert_allclose(variance, np.square(d.intensities()), rtol=VARIANCE_TOL)


def test_realisation_is_the_exact_state_space_recursion():
    # The series is computed by lfilter in chunks; step the discretised state space itself
    # over several chunk boundaries (4096 points each) and compare.
    d = Dryden(seed=3)
    n = 10000
    z = _normals(3, 0, n)
    fu, fw = d._series.filters
    xu, xw = fu.start_factor @ z[0, :1], fw.start_factor @ z[0, 1:3]
    expect = np.zeros((n, 2))
    for k in range(n):
        if k:
            xu = fu.transition @ xu + fu.step_factor @ z[k, :1]
            xw = fw.transition @ xw + fw.step_factor @ z[k, 1:3]
        expect[k] = fu.output @ xu, fw.output @ xw
    expect *= d.intensities()
    np.testing.assert_allclose(d.grid(n), expect, rtol=0, atol=1e-9)
    # Stationary from t = 0: the start covariance is the continuous one, C P Cᵀ = 1.
    for f in (fu, fw):
        cov = f.start_factor @ f.start_factor.T
        assert f.output @ cov @ f.output == pytest.approx(1.0, rel=1e-9)


@pytest.mark.parametrize("sample_time", [0.002, 3e-4])
def test_at_is_the_same_however_it_is_asked(sample_time):
    h = 0.0025   # a step that is not a multiple of the sample time: interpolation is exercised
    half = np.arange(round(10 / h) * 2 + 1) * (h / 2)   # the half-step grid over 0 .. 10 s
    whole = Dryden(sample_time=sample_time, seed=7).at(half)

    cuts = [0, 5, 333, 334, 2900, 4100, 7999, len(half)]   # 7 uneven blocks
    blocks = [slice(a, b) for a, b in itertools.pairwise(cuts)]
    d = Dryden(sample_time=sample_time, seed=7)
    assert np.array_equal(np.concatenate([d.at(half[b]) for b in blocks]), whole)
    d = Dryden(sample_time=sample_time, seed=7)
    backwards = {i: d.at(half[b]) for i, b in reversed(list(enumerate(blocks)))}
    assert np.array_equal(np.concatenate([backwards[i] for i in range(len(blocks))]), whole)

    # The continuous engine: RK4 stages t, t+h/2, t+h/2, t+h, a block of steps at a time.
    d = Dryden(sample_time=sample_time, seed=7)
    for first in range(0, len(half) // 2, 1000):
        steps = np.arange(first, min(first + 1000, len(half) // 2))
        stages = np.stack([2 * steps, 2 * steps + 1, 2 * steps + 1, 2 * steps + 2], axis=1).ravel()
        assert np.array_equal(d.at(half[stages]), whole[stages])
    # The sampled engine: step starts only.
    assert np.array_equal(Dryden(sample_time=sample_time, seed=7).at(half[::2]), whole[::2])
    # A copy (pickled: parameters only, a fresh cache) replays it too.
    assert np.array_equal(pickle.loads(pickle.dumps(d)).at(half), whole)


def test_seeds():
    t = np.linspace(0, 10, 1001)
    a, b = Dryden(seed=1).at(t), Dryden(seed=2).at(t)
    assert np.array_equal(a, Dryden(seed=1).at(t))
    assert not np.isclose(a, b).any(axis=1).all()
    assert np.corrcoef(a[:, 0], b[:, 0])[0, 1] < 0.9


def test_force_is_drag_times_velocity_and_the_default():
    d = Dryden(drag=(0.3, 0.05), seed=4)
    t = np.linspace(0, 5, 777)
    np.testing.assert_array_equal(d.at(t), d.velocity(t) * np.array([0.3, 0.05]))
    assert np.abs(d.at(t)).min(axis=0).tolist() != [0, 0]
    assert Dryden(drag=(0.0, 0.0)).at(t).tolist() == np.zeros((777, 2)).tolist()
    assert d.at(np.array([])).shape == (0, 2)

    # The default: light (W20 = 15 kn) at 10 m = 32.808 ft.
    h = 10 / 0.3048
    sigma_w = 0.1 * 15 * 1852 / 3600
    assert Dryden().intensities() == pytest.approx((sigma_w / (0.177 + 0.000823 * h) ** 0.4, sigma_w),
                                                   rel=1e-12)
    assert Dryden().intensities() == pytest.approx((1.4574, 0.77167), rel=1e-4)   # by hand
    assert Dryden(intensity=(0.5, 0.25), severity="severe").intensities() == (0.5, 0.25)


@pytest.mark.parametrize("field, value", [
    ("severity", "extreme"), ("severity", None), ("intensity", (-0.1, 1.0)), ("intensity", (1.0,)),
    ("scale_lengths", (0.0, 1.0)), ("scale_lengths", (10.0, math.inf)), ("airspeed", 0.0),
    ("airspeed", math.nan), ("sample_time", 0.0), ("sample_time", 5e-5), ("drag", (-0.1, 0.0)),
    ("altitude", 0.0), ("altitude", -3.0), ("seed", -1), ("seed", 1.5),
])
def test_bad_parameters(field, value):
    with pytest.raises(ValueError, match=field):
        Dryden(**{field: value})


def test_bad_times_and_the_cache_limit():
    d = Dryden(sample_time=1e-4)
    with pytest.raises(ValueError, match="t must"):
        d.at(np.array([-1.0]))
    with pytest.raises(ValueError, match="t must"):
        d.at(np.array([np.nan]))
    with pytest.raises(ValueError, match="limit"):   # 1.0001e7 points: refused before any is made
        d.at(np.array([1000.0]))
    assert d._series.n == 0
