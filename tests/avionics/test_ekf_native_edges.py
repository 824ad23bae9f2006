"""ekf.c's shortcuts (planquad 0.8.0+: F formed at its structural entries only, the Joseph
products over I − K H's non-zero columns with a zero total summed again in full, k1's sine and
cosine shared with the Jacobian) against the numpy reference on the inputs that could catch
them out: signed zeros, huge values whose products overflow, inf and NaN in x̂, P and u, exact
zeros in P (a known component), at n = 6, 7 (gyro bias), 10 (model error) and 11 (both).

Bits must be equal (int64 views) wherever the reference's entry is not NaN; where it is NaN the C
entry must be NaN too. Which NaN comes out where two NaNs of different sign or payload meet in
one addition or product is the compiler's choice of operand order (C does not fix it), so it is
not held; no filter that a run logs holds a NaN (the flight computer stops on a non-finite one).
"""

import numpy as np
import pytest
from twins import EKF_CHANNEL_ROWS as CHANNEL_ROWS
from twins import load_or_skip, random_ekf

pytestmark = pytest.mark.filterwarnings("ignore::RuntimeWarning")   # the reference warns on inf and NaN
native = pytest.importorskip("planquad.sim.native.ekf")
SPECIAL = np.array([0.0, -0.0, 1e300, -1e300, 1e155, -1e-310, np.inf, -np.inf, np.nan])


@pytest.fixture(scope="module", autouse=True)
def _native_or_skip():
    load_or_skip(native, "EKF")


def _same_or_both_nan(reference, mine, what: str) -> None:
    reference, mine = np.asarray(reference, dtype=np.float64), np.asarray(mine, dtype=np.float64)
    nan = np.isnan(reference)
    assert (np.isnan(mine) == nan).all(), f"{what}: NaN in one only"
    assert (reference[~nan].view(np.int64) == mine[~nan].view(np.int64)).all(), what


def _salted(rng, a: np.ndarray, share: float) -> np.ndarray:
    """a with a share of its entries replaced by special values (signed zeros, huge, inf, NaN)."""
    a = a.copy()
    where = rng.random(a.shape) < share
    a[where] = rng.choice(SPECIAL, int(where.sum()))
    return a


def _filter(rng, S: int, bias: bool, model_error: bool):
    """A random filter (twins.random_ekf) at g = 9.81, every sensor noisy."""
    return random_ekf(rng, S, bias=bias, model_error=model_error, gravity=9.81, zero_noise=0.0)


@pytest.mark.parametrize("bias, model_error", [(False, False), (True, False), (False, True), (True, True)])
def test_the_shortcuts_keep_the_references_bits_on_special_values(bias, model_error):
    rng = np.random.default_rng(31 + 2 * bias + model_error)
    S = 16
    for case in range(60):
        f, nominal = _filter(rng, S, bias, model_error)
        n = f.x.shape[1]
        share = (0.0, 0.02, 0.1)[case % 3]
        G = rng.normal(size=(S, n, n))
        P = np.einsum("sij,skj->sik", G, G) / n + 0.05 * np.eye(n)
        if case % 4 == 0:                               # a known component: its row and column 0
            k = rng.integers(0, n)
            P[:, k, :] = P[:, :, k] = 0.0
        if case % 5 == 0:                               # negative zeros and exact zeros off the diagonal
            P[rng.random(P.shape) < 0.2] = -0.0
        x = rng.normal(0, 1.0, (S, n))
        if f.accel is not None:
            x[:, f.accel], x[:, f.accel + 3] = rng.uniform(0.3, 3.0, S), rng.uniform(0.3, 3.0, S)
        f.set_state({"x": _salted(rng, x, share), "P": _salted(rng, P, share)})
        c = native.NativeFilter(f)
        hover = nominal.mass * nominal.gravity
        for step in range(3):
            u = np.column_stack([rng.uniform(0.0, 3.0 * hover, S), rng.normal(0, 0.3 * hover * nominal.arm, S)])
            u = _salted(rng, u, share / 2)
            f.predict(u)
            c.predict(u)
            _same_or_both_nan(f.x, c.x, f"x after predict (case {case}, step {step}, n {n})")
            _same_or_both_nan(f.P, c.P, f"P after predict (case {case}, step {step}, n {n})")
            for name in rng.permutation(list(CHANNEL_ROWS))[:rng.integers(1, 4)]:
                z = _salted(rng, rng.normal(0, 1.0, (CHANNEL_ROWS[name], S)), share / 2)
                f.update(name, z)
                c.update(name, z)
                _same_or_both_nan(f.x, c.x, f"x after update {name} (case {case}, step {step}, n {n})")
                _same_or_both_nan(f.P, c.P, f"P after update {name} (case {case}, step {step}, n {n})")


def test_a_zero_total_is_the_full_sums_zero():
    """(I − K H) P and its product with (I − K H)ᵀ where most of P's entries are zeros of either
    sign: a full sum's zero is +0 unless every term is −0, so leaving out the (+0) P_lj terms of
    I − K H's zero columns changes a zero's sign (−0 where the full sum gives +0); the C filter
    sums such an entry again in full. Fails with that re-summing taken out."""
    rng = np.random.default_rng(7)
    S, signs = 32, 0
    for bias, model_error in ((False, False), (True, False), (False, True), (True, True)):
        for _ in range(10):
            f, _ = _filter(rng, S, bias, model_error)
            n = f.x.shape[1]
            P = np.abs(rng.normal(size=(S, n, n)))
            zero = rng.random(P.shape) < 0.6
            P[zero] = np.where(rng.random(int(zero.sum())) < 0.5, 0.0, -0.0)
            P[:, np.arange(n), np.arange(n)] = np.abs(P[:, np.arange(n), np.arange(n)]) + 0.1
            f.set_state({"x": rng.normal(0, 1.0, (S, n)), "P": P})
            c = native.NativeFilter(f)
            for name in rng.permutation(list(CHANNEL_ROWS)):
                z = rng.normal(0, 1.0, (CHANNEL_ROWS[name], S))
                f.update(name, z)
                c.update(name, z)
                assert (f.P.view(np.int64) == c.P.view(np.int64)).all(), name
                assert (f.x.view(np.int64) == c.x.view(np.int64)).all(), name
                signs += int(((f.P == 0) & ~np.signbit(f.P)).sum())
    assert signs > 0                                  # +0 totals were there to get right
