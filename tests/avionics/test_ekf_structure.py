"""The predict's products over A's structural non-zeros (planquad 0.7.0) against the full ones
(0.6.0 and earlier, still flown for their logs: numpy_solve, planquad.version.BEFORE_FIXED_SOLVE).

Leaving out a term a_il · b_lj whose a_il is a structural zero changes nothing where b_lj is
finite (the term is ±0, and x + ±0 = x for x ≠ 0) except the sign of a zero total (−0 + +0 is
+0, −0 alone stays −0); where b_lj is ±inf or NaN the full sum gets 0 · inf = NaN and the new one
does not. So: F and F P Fᵀ equal the full products as values (== , which takes −0 == +0) for
finite P, and the one place they differ is shown (an infinite P entry). The C twin is held to the
new products bit for bit on the edge inputs that make structural non-zeros numerically zero.
"""

import numpy as np
import pytest

from planquad.avionics.estimator import (EstimatorOptions, ExtendedKalmanFilter, _matmul, _matmul_rows,
                                         _matmul_rows_t, jacobian_structure, predict_rows)
from planquad.vehicle.params import Vehicle

NOMINAL = Vehicle(mass=0.8, gravity=9.81, inertia=0.02, arm=0.2)
STD = {"position": np.full((2, 1), 0.01), "attitude": np.full((1, 1), 0.01), "rate": np.full((1, 1), 0.01)}


def _filter(S: int, *, bias: bool, model_error: bool, numpy_solve: bool = False, seed: int = 0):
    rng = np.random.default_rng(seed)
    options = EstimatorOptions(model_error=model_error, numpy_solve=numpy_solve)
    std = {k: np.repeat(v, S, axis=1) for k, v in STD.items()}
    f = ExtendedKalmanFilter(options, NOMINAL, 1e-3, rng.normal(0, 1, (S, 6)), std,
                             gyro_walk=np.full(S, 1e-3) if bias else None)
    n = f.x.shape[1]
    x = rng.normal(0, 1, (S, n))
    if f.accel is not None:
        x[:, f.accel], x[:, f.accel + 3] = rng.uniform(0.3, 3, S), rng.uniform(0.3, 3, S)
    G = rng.normal(size=(S, n, n))
    f.set_state({"x": x, "P": G @ np.swapaxes(G, 1, 2) + 0.1 * np.eye(n)})
    return f, rng


def _inputs(rng, S: int) -> np.ndarray:
    u = np.column_stack([rng.uniform(0, 20, S), rng.normal(0, 0.5, S)])
    u[::4] = 0.0                          # no thrust, no torque: structural non-zeros that are 0
    u[1::4, 1] = -0.0
    return u


def _full_and_new(f, u):
    """F P Fᵀ by the full products and by the structural ones, from the same A h."""
    a = f.accel
    x = f.x[:, :6]
    scaled = u if a is None else np.stack((f.x[:, a] * u[:, 0], f.x[:, a + 3] * u[:, 1]), axis=1)
    Ah = f.jacobian(x, scaled, u) * f.h
    n = Ah.shape[-1]
    A2 = _matmul(Ah, Ah)
    F_full = np.eye(n) + Ah + A2 / 2 + _matmul(A2, Ah) / 6 + _matmul(A2, A2) / 24
    rows_A, rows_A2, rows_F = predict_rows(n, f.gyro, f.accel)
    B2 = _matmul_rows(Ah, Ah, rows_A)
    F_new = np.eye(n) + Ah + B2 / 2 + _matmul_rows(B2, Ah, rows_A2) / 6 + _matmul_rows(B2, B2, rows_A2) / 24
    full = _matmul(_matmul(F_full, f.P), np.swapaxes(F_full, 1, 2))
    new = _matmul_rows_t(_matmul_rows(F_new, f.P, rows_F), F_new, rows_F)
    return Ah, F_full, F_new, full, new, rows_F


@pytest.mark.parametrize("bias, model_error", [(False, False), (True, False), (False, True), (True, True)])
def test_the_structure_holds_every_non_zero_of_A_and_F(bias, model_error):
    f, rng = _filter(64, bias=bias, model_error=model_error)
    Ah, F_full, _, _, _, rows_F = _full_and_new(f, _inputs(rng, 64))
    n = Ah.shape[-1]
    structure = jacobian_structure(n, f.gyro, f.accel)
    assert not (Ah[:, ~structure] != 0).any()           # nothing outside it, for any state and input
    assert (Ah[:, structure] != 0).any(axis=0).all()    # and each entry it names is used
    in_F = np.zeros((n, n), dtype=bool)
    for i, columns in enumerate(rows_F):
        in_F[i, list(columns)] = True
    assert not (F_full[:, ~in_F] != 0).any()


@pytest.mark.parametrize("bias, model_error", [(False, False), (True, False), (False, True), (True, True)])
def test_the_structural_products_equal_the_full_ones_where_P_is_finite(bias, model_error):
    f, rng = _filter(200, bias=bias, model_error=model_error, seed=1)
    _, F_full, F_new, full, new, _ = _full_and_new(f, _inputs(rng, 200))
    assert (F_new == F_full).all()             # as values: −0 == +0
    assert (new == full).all()
    # and bit for bit wherever the value is not zero (only a zero's sign may differ)
    nonzero = full != 0
    assert (new.view(np.int64)[nonzero] == full.view(np.int64)[nonzero]).all()


def test_where_they_differ_an_infinite_covariance_entry():
    """0 · inf = NaN in the full sum; the structural one leaves the zero term out."""
    f, rng = _filter(1, bias=False, model_error=False, seed=2)
    P = f.P.copy()
    P[0, 0, 0] = np.inf                   # X's variance: only F's row 0 reaches column 0
    f.set_state({"x": f.x, "P": P})
    with np.errstate(invalid="ignore"):                # the full sum's 0 · inf, the point here
        _, _, _, full, new, _ = _full_and_new(f, np.array([[10.0, 0.1]]))
    assert np.isinf(full[0, 0, 0]) and np.isinf(new[0, 0, 0])
    assert np.isnan(full[0, 1, 1]) and np.isfinite(new[0, 1, 1])       # Ẋ's: F_10 = 0 times inf
    assert np.isnan(full).sum() > np.isnan(new).sum()


def test_a_0_6_0_filter_keeps_the_full_products():
    """numpy_solve (the logs of 0.6.0 and earlier) predicts with every term, zeros included."""
    for numpy_solve in (True, False):
        f, rng = _filter(16, bias=True, model_error=True, numpy_solve=numpy_solve, seed=3)
        u = _inputs(rng, 16)
        _, _, _, full, new, _ = _full_and_new(f, u)
        Qd = f.Qd
        f.predict(u)
        expected = (full if numpy_solve else new) + Qd
        assert (f.P.view(np.int64) == expected.view(np.int64)).all(), numpy_solve


def test_the_c_predict_is_the_structural_one_bit_for_bit_on_zero_inputs():
    native = pytest.importorskip("planquad.sim.native.ekf")
    from planquad.errors import NativeUnavailable

    try:
        native.load()
    except NativeUnavailable as error:
        pytest.skip(f"no native EKF here: {error}")
    for seed, (bias, model_error) in enumerate([(False, False), (True, False), (False, True), (True, True)]):
        f, rng = _filter(40, bias=bias, model_error=model_error, seed=10 + seed)
        x = f.x.copy()
        x[::3, 4] = 0.0                          # sin θ = 0
        x[1::3, 4] = -0.0
        if f.accel is not None:
            x[2::5, f.accel] = 0.0               # ρ_F = 0: no thrust in A
        f.set_state({"x": x, "P": f.P})
        c = native.NativeFilter(f)
        for _ in range(3):
            u = _inputs(rng, 40)
            f.predict(u)
            c.predict(u)
            assert (f.x.view(np.int64) == c.x.view(np.int64)).all()
            assert (f.P.view(np.int64) == c.P.view(np.int64)).all()
