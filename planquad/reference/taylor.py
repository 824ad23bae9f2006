"""Truncated Taylor series in time ("jets"): exact higher time derivatives of a formula.

A jet of f at t is the array of its normalised Taylor coefficients c_k = f^(k)(t) / k!,
k = 0..n−1, along the first axis: shape (n, ...), each coefficient a contiguous array.
Sums, products, quotients, square roots
and angles of jets are jets (the recurrences below, as in automatic differentiation
of Taylor series, Griewank & Walther ch. 13), so a formula written with these functions
gives every time derivative of its result exactly to rounding, with no finite
difference and no nesting of complex steps. A product of jets of lengths n and n' has
length min(n, n'): a coefficient is known only as far as all its inputs are.

Coefficients may be complex: the complex step of planquad.reference.inversion then runs
through a jet formula unchanged (every function here is complex-analytic).
"""

from __future__ import annotations

import math

import numpy as np


def from_derivatives(derivatives: np.ndarray) -> np.ndarray:
    """Derivatives 0..n−1 along the last axis, shape (..., n) → a jet (n, ...) (divided by k!)."""
    derivatives = np.moveaxis(np.asarray(derivatives), -1, 0)
    n = len(derivatives)
    factorials = np.array([math.factorial(k) for k in range(n)], dtype=float)
    return np.ascontiguousarray(derivatives / factorials.reshape((n,) + (1,) * (derivatives.ndim - 1)))


def derivative(jet: np.ndarray, k: int) -> np.ndarray:
    """The k-th time derivative at t from a jet: k! c_k. Shape jet.shape[1:]."""
    return math.factorial(k) * jet[k]


def rate(jet: np.ndarray) -> np.ndarray:
    """The jet of the time derivative: coefficients (k+1) c_{k+1}, one shorter. Shape (n−1, ...)."""
    n = len(jet)
    return jet[1:] * np.arange(1, n, dtype=float).reshape((n - 1,) + (1,) * (jet.ndim - 1))


def _trim(*jets: np.ndarray) -> tuple[np.ndarray, ...]:
    n = min(len(j) for j in jets)
    return tuple(j[:n] for j in jets)


def add(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    a, b = _trim(a, b)
    return a + b


def sub(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    a, b = _trim(a, b)
    return a - b


def mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The Cauchy product: (ab)_k = Σ_{j≤k} a_j b_{k−j}. Shape (min(n_a, n_b), ...)."""
    a, b = _trim(a, b)
    out = np.empty(np.broadcast_shapes(a.shape, b.shape), dtype=np.result_type(a, b))
    for k in range(len(a)):
        total = a[0] * b[k]
        for j in range(1, k + 1):
            total += a[j] * b[k - j]
        out[k] = total
    return out


def div(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a / b: c_k = (a_k − Σ_{j=1..k} b_j c_{k−j}) / b_0."""
    a, b = _trim(a, b)
    out = np.empty(np.broadcast_shapes(a.shape, b.shape), dtype=np.result_type(a, b))
    for k in range(len(a)):
        total = a[k].copy()
        for j in range(1, k + 1):
            total -= b[j] * out[k - j]
        out[k] = total / b[0]
    return out


def sqrt(a: np.ndarray) -> np.ndarray:
    """√a: s_0 = √a_0, s_k = (a_k − Σ_{j=1..k−1} s_j s_{k−j}) / (2 s_0)."""
    out = np.empty_like(a)
    out[0] = np.sqrt(a[0])
    for k in range(1, len(a)):
        total = a[k].copy()
        for j in range(1, k):
            total -= out[j] * out[k - j]
        out[k] = total / (2.0 * out[0])
    return out


def angle(y: np.ndarray, x: np.ndarray) -> np.ndarray:
    """atan2(y, x) as a jet, with θ' = (x y' − y x') / (x² + y²).

    c_0 by atan2 for real jets; for complex ones (a complex step) by atan(y/x), which is
    analytic and equal to atan2 where x > 0 (|θ| < 90°, the inversion's own domain).
    """
    y, x = _trim(y, x)
    n = len(y)
    out = np.empty(np.broadcast_shapes(y.shape, x.shape), dtype=np.result_type(y, x))
    if np.iscomplexobj(out):
        out[0] = np.arctan(y[0] / x[0])
    else:
        out[0] = np.arctan2(y[0], x[0])
    if n > 1:
        slope = div(mul(x, rate(y)) - mul(y, rate(x)), (mul(x, x) + mul(y, y))[:-1])
        out[1:] = slope / np.arange(1, n, dtype=float).reshape((n - 1,) + (1,) * (out.ndim - 1))
    return out
