"""The turbulence filters' all-pole IIR in C (planquad/sim/native/iir.c) against
scipy.signal.lfilter([1.0], a, x, zi=zi), bit for bit (int64 views; NaN where both give NaN
counts as equal), and the turbulence series it makes against the scipy path's (issue 25,
item 3: a turbulence run no longer imports scipy.signal)."""

import numpy as np
import pytest
import scipy.signal

from planquad.errors import NativeUnavailable
from planquad.sim.native import iir
from planquad.sim.turbulence import Dryden, VonKarman

try:
    iir.load()
except NativeUnavailable as error:     # no C compiler: turbulence runs on scipy's lfilter
    pytest.skip(f"no native IIR: {error}", allow_module_level=True)

SPECIAL = np.array([0.0, -0.0, 5e-324, -5e-324, 2.2e-308, -1e-310, np.inf, -np.inf, np.nan, 1e308, -1e308])


def same_bits(a: np.ndarray, b: np.ndarray) -> bool:
    """Equal as int64 views, every NaN equal to every NaN."""
    a, b = np.ascontiguousarray(a, dtype=np.float64), np.ascontiguousarray(b, dtype=np.float64)
    if a.shape != b.shape:
        return False
    both_nan = np.isnan(a) & np.isnan(b)
    return bool(np.all((a.view(np.int64) == b.view(np.int64)) | both_nan))


def stable_den(rng, m: int) -> np.ndarray:
    """A monic den with its poles (real, or conjugate pairs) inside the unit circle."""
    poles = []
    while len(poles) < m:
        if m - len(poles) >= 2 and rng.random() < 0.5:
            p = rng.uniform(0, 0.999) * np.exp(1j * rng.uniform(0, np.pi))
            poles += [p, np.conj(p)]
        else:
            poles.append(rng.uniform(-0.999, 0.999))
    return np.real(np.poly(poles))


def check(a, x, zi):
    want_y, want_z = scipy.signal.lfilter([1.0], a, x, zi=zi)
    zi_before = np.array(zi, copy=True)
    got_y, got_z = iir.all_pole(a, x, zi)
    assert same_bits(got_y, want_y), (a, x[:8], zi)
    if len(x) == 0:
        # scipy's zf for an empty x is memory it never writes (1.17.1: its loop over x's other
        # axes runs zero times, so zi is not copied in or out); the twin's is zi, the state
        # after no steps. Turbulence never filters an empty chunk.
        assert same_bits(got_z, zi)
    else:
        assert same_bits(got_z, want_z), (a, zi)
    assert same_bits(zi, zi_before)          # the caller's state is not written


@pytest.mark.parametrize("m", [1, 2, 3, 4, 5, 7, 12])
def test_all_pole_is_scipy_lfilter_bit_for_bit(m):
    rng = np.random.default_rng(1000 + m)
    for trial in range(60):
        a = stable_den(rng, m) if trial % 3 else rng.normal(size=m + 1) * 2.0   # unstable too
        scale = [1.0, -1.0, 3.7, -0.3, 1e-3, 2.0 ** 40][trial % 6]               # a[0] != 1
        a = a * scale
        n = [0, 1, 2, 7, 513, 4096][trial % 6]
        x = rng.normal(size=n) * 10.0 ** rng.integers(-3, 4)
        zi = rng.normal(size=m)
        check(a, x, zi)


@pytest.mark.parametrize("m", [1, 2, 3])
def test_all_pole_keeps_the_bits_of_signed_zeros_subnormals_infinities_and_nans(m):
    rng = np.random.default_rng(7 + m)
    for trial in range(200):
        a = stable_den(rng, m) * rng.choice([1.0, -1.0, 0.5, -2.5])
        n = int(rng.integers(0, 40))
        x = rng.normal(size=n) * rng.choice([1.0, 1e-300, 1e300])
        zi = rng.normal(size=m)
        hit = rng.random(n) < 0.3
        x[hit] = rng.choice(SPECIAL, size=int(hit.sum()))
        hit = rng.random(m) < 0.4
        zi[hit] = rng.choice(SPECIAL, size=int(hit.sum()))
        if trial % 4 == 0:                  # the den's taps special too (a[0] kept nonzero)
            hit = rng.random(m) < 0.5
            a[1:][hit] = rng.choice(SPECIAL, size=int(hit.sum()))
        if trial % 5 == 0:
            a[0] = rng.choice([5e-324, -1e-310, 1e300, -np.inf, np.inf])
        check(a, x, zi)
    # All zeros in, signs of zero out: y = z0 + b0 x and the zero taps' products.
    for a0 in (1.0, -1.0):
        check(np.array([a0, -0.0, 0.0]), np.array([-0.0, 0.0, -0.0]), np.array([-0.0, -0.0]))


def test_all_pole_refuses_what_scipy_would_not_filter_this_way():
    with pytest.raises(ValueError, match="a\\[0\\] must be nonzero"):
        iir.all_pole(np.array([0.0, 1.0]), np.ones(3), np.zeros(1))
    with pytest.raises(ValueError, match="zi"):
        iir.all_pole(np.array([1.0, 0.5]), np.ones(3), np.zeros(2))
    with pytest.raises(ValueError, match="1 <= m"):
        iir.all_pole(np.array([1.0]), np.ones(3), np.zeros(0))


def _scipy_path(monkeypatch):
    """planquad.sim.turbulence's chunks on scipy.signal.lfilter (the fallback, and main's path)."""
    monkeypatch.setattr(iir, "not_native_because", lambda: "forced by the test")


@pytest.mark.parametrize("make", [
    lambda: Dryden(severity="moderate", altitude=10.0, airspeed=5.0, span=0.34, seed=4),
    lambda: Dryden(intensity=(1.0, 0.8), scale_lengths=(2.0, 1.0), airspeed=20.0, span=2.0, seed=9,
                   sample_time=0.01),
    lambda: VonKarman(severity="light", altitude=2.0, airspeed=5.0, span=0.34, seed=3),
], ids=["dryden", "dryden_short", "von_karman"])
def test_the_turbulence_fields_are_the_scipy_paths_bit_for_bit(make, monkeypatch):
    rng = np.random.default_rng(25)
    native = make()
    t = np.concatenate([np.sort(rng.uniform(0.0, 45.0, 20_000)), np.arange(0.0, 45.0, 0.0005)[:2000]])
    got = native.air(t)
    got_at = native.at(t) if isinstance(native, Dryden) else None
    _scipy_path(monkeypatch)
    reference = make()
    assert same_bits(got, reference.air(t)) and not np.any(np.isnan(got))
    if got_at is not None:
        assert same_bits(got_at, reference.at(t))
    n = native._bank.n if isinstance(native, VonKarman) else native._series.n
    assert n >= 45.0 / native.sample_time   # several chunks (CHUNK points each), carried between
