"""Turbulence spectra and variances over many seeds, with their scatter: Dryden [u, w, q_g]
and von Kármán [u, w, q_g] against MIL-F-8785C's formulas (aliased as the sampled sequence
is), and q_g against its definition, −∂w_Z/∂X of the frozen field.

The figures docs/aerodynamics.md quotes are those these tests print (`pytest -s`)."""

import itertools
import math

import numpy as np
import pytest
import scipy.integrate
import scipy.signal

from planquad.sim.turbulence import Dryden, VonKarman

SEEDS = range(50)
# A short-correlation configuration (L/V = 0.1 s and 0.05 s; q_g's span filter τ = kb/V at
# 0.064 s (Dryden) and 0.067 s (von Kármán)) at 100 Hz, 300 s a seed: 3000 correlation times.
CONFIG = {"intensity": (1.0, 0.8), "scale_lengths": (2.0, 1.0), "airspeed": 20.0, "span": 1.0,
          "sample_time": 0.01}
POINTS = 30_000
NPERSEG = 1024
ALIASES = 2000        # aliases summed explicitly; the rest by the integral of the tail
BAND_TOL = 0.03       # the 50-seed mean PSD against the formula, per octave band (0.13 dB)
MODEL_TOL = 0.05      # von Kármán's generated PSD against the *exact* spectrum (approximation + 0.09 dB)


def aliased(psd, f, fs):
    """Σ_k Φ(|f + k fs|), |k| ≤ ALIASES, plus (2/fs) ∫ Φ beyond (ALIASES + ½) fs. Shape (n, c)."""
    total = sum(psd(np.abs(f + k * fs)) for k in range(-ALIASES, ALIASES + 1))
    edge = (ALIASES + 0.5) * fs
    x = edge * np.logspace(0, 8, 4001)   # beyond 1e8 × edge: < 1e-5 of the tail (f^(-5/3) at worst)
    tail = np.trapezoid(psd(x) * x[:, None], np.log(x), axis=0)
    return total + 2 / fs * tail


def bands(f, measured, expected, low, high):
    """Octave-band averages of measured / expected − 1 from low to high Hz. Shape (bands, c)."""
    edges = low * 2.0 ** np.arange(40)
    edges = np.append(edges[edges < high], high)
    return np.array([measured[(f >= a) & (f < b)].mean(0) / expected[(f >= a) & (f < b)].mean(0) - 1
                     for a, b in itertools.pairwise(edges)])


def records(make):
    """[u, w, q_g] on the grid for every seed: Shape (seeds, POINTS, 3)."""
    return np.stack([make(seed) for seed in SEEDS])


@pytest.fixture(scope="module")
def dryden():
    t = np.arange(POINTS) * CONFIG["sample_time"]
    return records(lambda seed: Dryden(seed=seed, **CONFIG).air(t))


@pytest.fixture(scope="module")
def von_karman():
    return records(lambda seed: VonKarman(seed=seed, **CONFIG).grid(POINTS))


def spread(x):
    """(mean, 2.5 %, 97.5 %) over seeds, per column."""
    return x.mean(0), np.percentile(x, 2.5, axis=0), np.percentile(x, 97.5, axis=0)


def check_spectra(series, psd, name, tol=BAND_TOL):
    fs = 1 / CONFIG["sample_time"]
    f, p = scipy.signal.welch(series, fs=fs, window="hann", nperseg=NPERSEG, axis=1)
    low = 8 * fs / NPERSEG
    expected = aliased(psd, f, fs)
    per_seed = np.stack([bands(f, p[s], expected, low, 0.45 * fs) for s in range(len(p))])
    mean = bands(f, p.mean(0), expected, low, 0.45 * fs)
    scatter = per_seed.std(0)   # one seed's band error, seed to seed
    print(f"\n{name}: octave bands {low:.3g} .. {0.45 * fs:g} Hz, 50-seed mean error per band "
          f"(u, w, q):\n{np.array2string(mean, precision=4)}\n one seed's scatter (1 sd):\n"
          f"{np.array2string(scatter, precision=4)}")
    assert len(mean) >= 5
    # The mean of 50 seeds: within tol, and within 4 standard errors of zero (no bias).
    assert np.abs(mean).max() < tol, mean
    assert (np.abs(mean) < 4 * scatter / math.sqrt(len(p)) + 0.01).all(), (mean, scatter)
    return f, p, expected


def check_variances(series, sigma2, name):
    mean, lo, hi = spread(series.var(axis=1))
    print(f"\n{name} variance / σ² over {len(series)} seeds (u, w, q): mean {np.round(mean / sigma2, 4)}, "
          f"95 % range {np.round(lo / sigma2, 4)} .. {np.round(hi / sigma2, 4)}")
    se = series.var(axis=1).std(0) / math.sqrt(len(series))
    assert (np.abs(mean - sigma2) < 4 * se).all(), (mean, sigma2, se)
    assert ((lo < sigma2) & (sigma2 < hi)).all()


def test_dryden_spectra_over_seeds(dryden):
    d = Dryden(**CONFIG)
    check_spectra(dryden, d.psd_air, "Dryden")


def test_dryden_variances_over_seeds(dryden):
    d = Dryden(**CONFIG)
    sigma_q2 = scipy.integrate.quad(lambda f: d.psd_air(np.array([f]))[0, 2], 0, np.inf, limit=200)[0]
    check_variances(dryden, np.array([*np.square(d.intensities()), sigma_q2]), "Dryden")


def test_von_karman_spectra_over_seeds(von_karman):
    v = VonKarman(**CONFIG)
    # The generated process: tight, like Dryden's.
    f, p, _ = check_spectra(von_karman, v.model_psd, "von Karman (its 12-term model)")
    # The exact von Kármán spectra: the approximation's error (≤ 0.09 dB in its band) on top.
    fs = 1 / CONFIG["sample_time"]
    exact = aliased(v.psd, f, fs)
    mean = bands(f, p.mean(0), exact, 8 * fs / NPERSEG, 0.45 * fs)
    print(f"\nvon Karman against the exact spectra: 50-seed mean error per band (u, w, q):\n"
          f"{np.array2string(mean, precision=4)}")
    assert np.abs(mean).max() < MODEL_TOL, mean


def test_von_karman_variances_over_seeds(von_karman):
    v = VonKarman(**CONFIG)
    f = np.logspace(-6, 9, 300_001)   # ∫ Φ_q of the exact spectrum: it falls as f^(-5/3) only
    sigma_q2 = np.trapezoid(v.psd(f)[:, 2] * f, np.log(f))
    check_variances(von_karman, np.array([*np.square(v.intensities()), sigma_q2]), "von Karman")


def test_q_is_minus_dw_dx_of_the_frozen_field_through_the_span_filter(dryden, von_karman):
    """The field is carried along +X at V: w_Z(X, t) = g(X − V t), so at the vehicle
    −∂w_Z/∂X = (1/V) ∂w_Z/∂t, and MIL-F-8785C's q_g is that through 1/(1 + τ s), τ = k b / V
    (k = 4/π Dryden, 4/3 von Kármán): H(iω) = (iω/V)/(1 + iωτ), Φ_q = |H|² Φ_w. Measured: the
    transfer w → q_g from cross-spectra over the 50 seeds, sign and phase included, against the
    sampled sequences' own, Σ_k H Φ_w (f + k fs) / Σ_k Φ_w (f + k fs): at high frequency H Φ_w
    is real (Φ_w / (Vτ)), and its aliases turn the phase by −0.023 rad at 1 Hz here."""
    fs, v = 1 / CONFIG["sample_time"], CONFIG["airspeed"]
    for series, k, model in ((dryden, 4 / math.pi, Dryden(**CONFIG)), (von_karman, 4 / 3, VonKarman(**CONFIG))):
        tau = k * CONFIG["span"] / v
        f, s_wq = scipy.signal.csd(series[..., 1], series[..., 2], fs=fs, nperseg=NPERSEG, axis=1)
        _, s_ww = scipy.signal.welch(series[..., 1], fs=fs, nperseg=NPERSEG, axis=1)
        band = (f >= 8 * fs / NPERSEG) & (f < fs / 20)
        h = s_wq.mean(0)[band] / s_ww.mean(0)[band]       # estimate of H, q = H w

        def transfer(x):
            return (2j * math.pi * x / v) / (1 + 2j * math.pi * x * tau)

        fb = f[band]
        folded = [fb + j * fs for j in range(-20 * ALIASES, 20 * ALIASES + 1)]
        cross = sum(transfer(x) * model.psd(np.abs(x))[:, 1] for x in folded)
        power = sum(model.psd(np.abs(x))[:, 1] for x in folded)
        ratio = h / (cross / power)
        unaliased = h / transfer(fb)
        print(f"\nq/w transfer (k = {k:.4g}), {fb[0]:.2g} .. {fb[-1]:.2g} Hz, against the aliased "
              f"(iω/V)/(1 + iωτ): |ratio| {np.abs(ratio).min():.4f} .. {np.abs(ratio).max():.4f}, "
              f"phase {np.angle(ratio).min():+.4f} .. {np.angle(ratio).max():+.4f} rad "
              f"(unaliased: phase {np.angle(unaliased).min():+.4f} .. {np.angle(unaliased).max():+.4f})")
        np.testing.assert_allclose(np.abs(ratio), 1, atol=0.02)
        np.testing.assert_allclose(np.angle(ratio), 0, atol=0.01)
        # The opposite sign (q = +∂w/∂X) is a phase of π: the test tells it.
        assert np.abs(np.angle(-ratio)).min() > 3


def test_q_satisfies_its_differential_equation_step_by_step():
    # τ q̇ + q = ẇ / V, integrated over each grid step (trapezoid): on a fine grid the
    # residual is a small fraction of (w_k − w_{k−1}) / V, and its sign would flip with q's.
    d = Dryden(intensity=(1.0, 1.0), scale_lengths=(10.0, 10.0), airspeed=10.0, span=2.0,
               sample_time=1e-4, seed=5)
    t = np.arange(200_000) * d.sample_time
    w, q = d.air(t)[:, 1], d.air(t)[:, 2]
    tau = 4 / math.pi * d.span / d.airspeed
    dw = np.diff(w) / d.airspeed
    residual = tau * np.diff(q) + d.sample_time * (q[1:] + q[:-1]) / 2 - dw
    ratio = np.sqrt(np.mean(residual**2) / np.mean(dw**2))
    print(f"\nq's step residual / (Δw / V), RMS: {ratio:.3g}")
    assert ratio < 0.02
    flipped = tau * np.diff(-q) + d.sample_time * (-q[1:] - q[:-1]) / 2 - dw
    assert np.sqrt(np.mean(flipped**2) / np.mean(dw**2)) > 1.5
