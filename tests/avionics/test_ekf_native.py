"""The EKF exists once per language: numpy's ExtendedKalmanFilter and C's planquad_ekf_* (ekf.c),
bit for bit; and the fixed-order LDLᵀ solve both use is numpy's solve to rounding.

No MuJoCo here: random filters (with and without the gyro bias and the model error, random
nominal vehicles and steps), random estimates and covariances (SPD over many scales, near-
singular, with an exactly known component, and ones a filter ran into), random inputs and
channel sequences (sensors of zero noise among them), at S = 1 and S > 1; every x̂, P and NEES
must carry the same bits (compared as int64 views, so even a zero's sign counts).
"""

import numpy as np
import pytest
from twins import EKF_CHANNEL_ROWS as CHANNEL_ROWS
from twins import bits as _bits
from twins import load_or_skip, random_ekf

from planquad.avionics.estimator import ExtendedKalmanFilter, _quadratic, _solve

native = pytest.importorskip("planquad.sim.native.ekf")


@pytest.fixture(scope="module", autouse=True)
def _native_or_skip():
    load_or_skip(native, "EKF")


def _covariance(rng, n: int, kind: str) -> np.ndarray:
    """One n × n covariance of the kind asked for (symmetric up to the rounding a filter leaves)."""
    scale = 10.0 ** rng.uniform(-5, 1, n)                     # σ per component, 1e-5 to 10
    if kind == "spd":
        G = rng.normal(size=(n, n))
        P = (G @ G.T / n + 0.05 * np.eye(n)) * np.outer(scale, scale)
    elif kind == "near_singular":          # rank n − 1 plus a relative 1e-13: pivots near 0, some < 0
        G = rng.normal(size=(n, n - 1))
        P = G @ G.T * np.outer(scale, scale)
        P = P + rng.normal(0, 1e-13, (n, n)) * np.abs(P).max()
    elif kind == "known":                  # an exactly known component: its row and column are 0
        G = rng.normal(size=(n, n))
        P = (G @ G.T / n + 0.05 * np.eye(n)) * np.outer(scale, scale)
        k = rng.integers(0, n)
        P[k, :], P[:, k] = 0.0, 0.0
    else:                                  # unsymmetric in its last bits, as F P Fᵀ leaves it
        G = rng.normal(size=(n, n))
        P = (G @ G.T / n + 0.05 * np.eye(n)) * np.outer(scale, scale)
        P = P * (1.0 + rng.normal(0, 1e-16, (n, n)))
    return P


def _random_state(rng, f: ExtendedKalmanFilter, kind: str) -> None:
    S, n = f.x.shape
    x = rng.normal(0, 1.0, (S, n))
    x[:, 4] = rng.uniform(-1.5, 1.5, S)                            # θ
    if f.accel is not None:
        x[:, f.accel] = rng.uniform(0.3, 3.0, S)
        x[:, f.accel + 3] = rng.uniform(0.3, 3.0, S)
    P = np.stack([_covariance(rng, n, kind) for _ in range(S)])
    f.set_state({"x": x, "P": P})


def _same(f, c, what: str) -> None:
    assert (_bits(f.x) == _bits(c.x)).all(), f"x after {what}"
    assert (_bits(f.P) == _bits(c.P)).all(), f"P after {what}"


def _one_case(rng, S: int) -> None:
    bias, model_error = bool(rng.random() < 0.5), bool(rng.random() < 0.5)
    f, nominal = random_ekf(rng, S, bias=bias, model_error=model_error)
    _random_state(rng, f, rng.choice(["spd", "near_singular", "known", "run"]))
    c = native.NativeFilter(f)
    hover = nominal.mass * nominal.gravity
    for step in range(int(rng.integers(1, 4))):
        if rng.random() < 0.8:                  # updates straight on the drawn P too
            u = np.column_stack([rng.uniform(0.0, 3.0 * hover, S), rng.normal(0, 0.3 * hover * nominal.arm, S)])
            f.predict(u)
            c.predict(u)
            _same(f, c, f"predict (step {step})")
        for name in rng.permutation(list(CHANNEL_ROWS))[:rng.integers(1, 4)]:
            z = rng.normal(0, 1.0, (CHANNEL_ROWS[name], S))
            f.update(name, z)
            c.update(name, z)
            _same(f, c, f"update {name} (step {step}, bias {bias}, model_error {model_error})")
        x_true = f.x[:, :6] + rng.normal(0, 0.1, (S, 6))
        assert (_bits(f.nees(x_true)) == _bits(c.nees(x_true))).all(), "nees"


@pytest.mark.parametrize("S, cases", [(1, 1500), (37, 60)])
def test_numpy_and_c_filters_agree_bit_for_bit(S, cases):
    """1,500 single samples and 60 batches of 37 (3,720 states): x̂, P, NEES."""
    rng = np.random.default_rng(2500 + S)
    for _ in range(cases):
        _one_case(rng, S)


def test_a_filter_run_stays_bit_for_bit():
    """A filter of 11 states flown 400 steps on its own estimates (P as the recursion makes it)."""
    rng = np.random.default_rng(25)
    S = 8
    f, nominal = random_ekf(rng, S, bias=True, model_error=True)
    c = native.NativeFilter(f)
    for step in range(400):
        u = np.column_stack([rng.uniform(0.5, 1.5, S) * nominal.mass * nominal.gravity, rng.normal(0, 0.01, S)])
        f.predict(u)
        c.predict(u)
        for name in ("position", "attitude", "rate")[:1 + step % 3]:
            z = rng.normal(0, 0.01, (CHANNEL_ROWS[name], S))
            f.update(name, z)
            c.update(name, z)
        _same(f, c, f"step {step}")
        x_true = f.x[:, :6] + rng.normal(0, 0.01, (S, 6))
        assert (_bits(f.nees(x_true)) == _bits(c.nees(x_true))).all()


@pytest.mark.parametrize("k", [1, 2, 6, 11])
def test_the_c_solve_is_the_python_solve_bit_for_bit(k):
    rng = np.random.default_rng(k)
    for kind in ("spd", "near_singular", "known", "run"):
        for _ in range(50 if k > 1 or kind != "near_singular" else 0):
            a = _covariance(rng, k, kind)
            b = rng.normal(size=(k, int(rng.integers(1, 12))))
            mine, dropped = native.solve(a, b)
            reference = _solve(a[None], b[None])[0]
            assert (_bits(mine) == _bits(reference)).all(), kind
            if kind == "known":
                assert dropped >= 1


@pytest.mark.parametrize("k", [1, 2, 6])
def test_the_fixed_solve_is_numpys_to_rounding(k):
    """On well-conditioned SPD matrices (condition ≤ 1e3), the LDLᵀ solve and eᵀ a⁻¹ e agree with
    numpy's LAPACK solve to 1e-12 relative."""
    rng = np.random.default_rng(100 + k)
    S = 2000
    Q = np.linalg.qr(rng.normal(size=(S, k, k)))[0]
    eigen = 10.0 ** rng.uniform(0, 3, (S, k))
    scale = 10.0 ** rng.uniform(-10, 2, S)               # the magnitude does not matter, the condition does
    a = np.einsum("sij,sj,skj->sik", Q, eigen, Q) * scale[:, None, None]
    b = rng.normal(size=(S, k, 7))
    ours, theirs = _solve(a, b), np.linalg.solve(a, b)
    error = np.abs(ours - theirs).max(axis=(1, 2)) / np.abs(theirs).max(axis=(1, 2))
    assert error.max() < 1e-12, error.max()
    e = b[:, :, 0]
    q_ours, q_theirs = _quadratic(a, e), _quadratic(a, e, fixed=False)
    assert np.max(np.abs(q_ours - q_theirs) / q_theirs) < 1e-12
    print(f"k = {k}: solve {error.max():.2e}, quadratic {np.max(np.abs(q_ours - q_theirs) / q_theirs):.2e} relative")


def test_an_exactly_known_component_gets_no_weight_as_the_pseudo_inverse_gave():
    """A zero row and column (an initial σ whose square underflows, a sensor of zero noise):
    the component's pivot is 0, it adds nothing to eᵀ P⁻¹ e and the others are weighed as the
    pseudo-inverse (the old fallback) weighs them; a zero-noise channel on it gets no gain."""
    rng = np.random.default_rng(3)
    for _ in range(200):
        G, k = rng.normal(size=(6, 6)), int(rng.integers(0, 6))
        P = G @ G.T / 6 + 0.05 * np.eye(6)
        P[k, :], P[:, k] = 0.0, 0.0
        e = rng.normal(size=6)
        mine = _quadratic(P[None], e[None])[0]
        pinv = e @ np.linalg.pinv(P) @ e
        assert mine == pytest.approx(pinv, rel=1e-9)
        e[k] += 1e6                                   # its error is not weighed at all
        assert _quadratic(P[None], e[None])[0] == mine
        rows = np.array([[0.0]])                      # S = H P Hᵀ + R = 0: no gain, no NaN
        gain = _solve(rows[None], P[None, k:k + 1, :])[0]
        assert (gain == 0.0).all()
    a = np.array([[[-1e-18]]])                        # a pivot rounding made negative: no weight
    assert _solve(a, np.ones((1, 1, 3)))[0].tolist() == [[0.0, 0.0, 0.0]]
    assert _quadratic(np.zeros((1, 6, 6)), np.ones((1, 6)))[0] == 0.0


def test_the_c_filter_refuses_a_0_6_0_logs_numpy_solve():
    f, _ = random_ekf(np.random.default_rng(0), 1, bias=False, model_error=False)
    f.fixed = False
    with pytest.raises(ValueError, match="numpy_solve"):
        native.NativeFilter(f)


@pytest.mark.parametrize("a, b", [(np.eye(12), np.ones((12, 2))), (np.eye(40), np.ones((40, 1))),
                                  (np.eye(3), np.ones((2, 1))), (np.ones((3, 2)), np.ones((3, 1))),
                                  (np.eye(0), np.ones((0, 1)))])
def test_a_system_the_c_solve_cannot_hold_is_refused_not_a_segfault(a, b):
    """planquad_ekf_solve's work arrays are on the stack, 11 × 11: k = 12 through native.solve wrote
    past them (the process died, SIGSEGV); a b shorter than a was read past its end."""
    with pytest.raises(ValueError, match="expected a"):
        native.solve(a, b)
    lib, ffi = native.load().lib, native.load().ffi
    big = np.eye(12)
    out = np.full((12, 1), 7.0)
    assert lib.planquad_ekf_solve(12, ffi.cast("double *", big.ctypes.data), 12, 1,
                                  ffi.cast("double *", big.ctypes.data), 1, ffi.cast("double *", out.ctypes.data)) == -1
    assert (out == 7.0).all()
