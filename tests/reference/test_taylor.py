"""Taylor jets: each operation against a series known in closed form."""

import math

import numpy as np

from planquad.reference import taylor as jet

N = 7


def _t(t0=0.3):
    """The jet of t itself at t0: (t0, 1, 0, ...)."""
    return jet.from_derivatives(np.array([t0, 1.0] + [0.0] * (N - 2)))


def _sin_cos(t0):
    d = [math.sin(t0), math.cos(t0), -math.sin(t0), -math.cos(t0)]
    return (jet.from_derivatives(np.array([d[k % 4] for k in range(N)])),
            jet.from_derivatives(np.array([d[(k + 1) % 4] for k in range(N)])))


def test_from_and_to_derivatives_round_trip():
    d = np.arange(1.0, N + 1)
    c = jet.from_derivatives(d)
    assert [jet.derivative(c, k) for k in range(N)] == list(d)
    np.testing.assert_array_equal(jet.rate(c), jet.from_derivatives(d[1:]))


def test_product_quotient_and_root_of_polynomials():
    t = _t(0.0)
    one = jet.from_derivatives(np.array([1.0] + [0.0] * (N - 1)))
    np.testing.assert_allclose(jet.mul(one + t, one - t), [1, 0, -1, 0, 0, 0, 0], atol=1e-16)
    np.testing.assert_allclose(jet.div(one, one - t), np.ones(N), rtol=1e-15)      # geometric series
    np.testing.assert_allclose(jet.sqrt(jet.mul(one + t, one + t)), [1, 1, 0, 0, 0, 0, 0], atol=1e-15)
    # √(1 + t) = Σ binom(1/2, k) t^k
    np.testing.assert_allclose(jet.sqrt(one + t), [math.comb(1, 0)] + [
        np.prod([0.5 - j for j in range(k)]) / math.factorial(k) for k in range(1, N)], rtol=1e-14)


def test_angle_of_a_turning_vector_is_the_time():
    """atan2(r sin t, r cos t) = t for any r(t) > 0, every coefficient."""
    for t0 in (0.3, 2.5, -2.9):
        s, c = _sin_cos(t0)
        r = jet.add(jet.from_derivatives(np.array([2.0] + [0.0] * (N - 1))), _t(t0) * 0.5)
        theta = jet.angle(jet.mul(r, s), jet.mul(r, c))
        np.testing.assert_allclose(theta, [t0, 1, 0, 0, 0, 0, 0], atol=2e-15)


def test_complex_coefficients_run_through_unchanged():
    """The complex step of a jet formula: d/dp of √(p + t) at p = 1 is 1/(2√(1 + t)), as a jet."""
    t = _t(0.0)
    h = 1e-30
    shifted = t.astype(complex)
    shifted[0] += 1.0 + 1j * h
    got = jet.sqrt(shifted).imag / h
    one_plus_t = jet.from_derivatives(np.array([1.0, 1.0] + [0.0] * (N - 2)))
    want = jet.div(0.5 * jet.from_derivatives(np.array([1.0] + [0.0] * (N - 1))), jet.sqrt(one_plus_t))
    np.testing.assert_allclose(got, want, rtol=1e-14)
    y, x = shifted, 2.0 + t
    assert np.iscomplexobj(jet.angle(y, x)) and abs(jet.angle(y, x)[0].real - math.atan(0.5)) < 1e-16
