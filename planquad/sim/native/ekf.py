"""The EKF's native twin: ekf.c compiled with cffi (ekf.h its cdef) and driven over S samples.

The C API (ekf.h) takes one sample a call, for the flight computer's native loop; `NativeFilter`
here holds S samples' x̂ (S, n) and P (S, n, n) like planquad.avionics.estimator's
ExtendedKalmanFilter, from whose constants it is made, and steps them through the batch entries
(for tests/avionics/test_ekf_native.py and bench/bench_ekf.py). Built with the law's helper
(planquad.sim.native._build: the same flags, -ffp-contract=off) into the same cache, keyed by
ekf.c, ekf.h, MuJoCo's, Python's and the platform's versions.
"""

from __future__ import annotations

import functools

import numpy as np

from planquad.avionics.sensors import CHANNELS
from planquad.sim.native import HERE, cached_name, load_cached

EKF_SOURCE, EKF_HEADER = HERE / "ekf.c", HERE / "ekf.h"
MAX_STATES = 11


def _module_name() -> str:
    return cached_name("_planquad_ekf_", (EKF_SOURCE, EKF_HEADER))


@functools.cache
def load():
    """The compiled EKF (its `lib` and `ffi`). Raises NativeUnavailable."""
    return load_cached(_module_name(), cdef=EKF_HEADER.read_text(), source=EKF_SOURCE.read_text(),
                       what=EKF_SOURCE.name)


def set_filter(target, reference, i: int) -> None:
    """Copy sample i's constants of an ExtendedKalmanFilter into a planquad_ekf struct."""
    n = reference.x.shape[1]
    target.n, target.h = n, float(reference.h)
    target.bias = -1 if reference.gyro is None else reference.gyro
    target.accel = -1 if reference.accel is None else reference.accel
    v = reference.nominal
    target.mass, target.gravity, target.inertia = float(v.mass), float(v.gravity), float(v.inertia)
    Qd = reference.Qd if reference.Qd.ndim == 2 else reference.Qd[i]
    target.Qd = [float(q) for q in np.asarray(Qd, dtype=np.float64).ravel()] + [0.0] * (121 - n * n)


class NativeFilter:
    """S samples' filters in C, with an ExtendedKalmanFilter's constants, x̂ and P (copied);
    the same methods (predict, update, nees) and arrays (x (S, n), P (S, n, n), R)."""

    def __init__(self, reference):
        if not reference.fixed:
            raise ValueError("the C filter has the fixed-order solve only (a 0.6.0 log's numpy_solve has no twin)")
        self.module = load()
        ffi = self.module.ffi
        self.S, n = reference.x.shape
        self.n, self.bias = n, reference.bias
        self.filters = ffi.new("planquad_ekf[]", self.S)
        for i in range(self.S):
            set_filter(self.filters[i], reference, i)
        self.x = np.ascontiguousarray(reference.x, dtype=np.float64).copy()
        self.P = np.ascontiguousarray(reference.P, dtype=np.float64).copy()
        self.R = {name: np.ascontiguousarray(r, dtype=np.float64) for name, r in reference.R.items()}   # (S, c)

    def _ptr(self, array: np.ndarray, ctype: str = "double *"):
        assert array.flags.c_contiguous and array.dtype in (np.float64, np.int32)
        return self.module.ffi.cast(ctype, array.ctypes.data)

    def predict(self, u: np.ndarray) -> None:
        """u (S, 2) [F, M] held over the step."""
        u = np.ascontiguousarray(u, dtype=np.float64)
        self.module.lib.planquad_ekf_predict_batch(self.filters, self.S, self._ptr(u), self._ptr(self.x),
                                                   self._ptr(self.P))

    def update(self, name: str, z: np.ndarray) -> None:
        """Channel `name`'s measurement z (c, S)."""
        rows = np.array(CHANNELS[name], dtype=np.int32)
        bias_row = 6 if (self.bias and name == "rate") else -1
        z = np.ascontiguousarray(np.asarray(z, dtype=np.float64).T)
        self.module.lib.planquad_ekf_update_batch(self.filters, self.S, len(rows), self._ptr(rows, "int *"),
                                                  bias_row, self._ptr(z), self._ptr(self.R[name]),
                                                  self._ptr(self.x), self._ptr(self.P))

    def nees(self, x_true: np.ndarray) -> np.ndarray:
        """x_true (S, 6) → (S,)."""
        x_true = np.ascontiguousarray(x_true, dtype=np.float64)
        out = np.empty(self.S)
        self.module.lib.planquad_ekf_nees_batch(self.filters, self.S, self._ptr(self.x), self._ptr(self.P),
                                                self._ptr(x_true), self._ptr(out))
        return out


def solve(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, int]:
    """planquad_ekf_solve for one system: a (k, k), b (k, m) → (a⁻¹ b (k, m), pivots given no weight)."""
    a, b = (np.ascontiguousarray(v, dtype=np.float64) for v in (a, b))
    if a.ndim != 2 or b.ndim != 2 or a.shape != (len(a), len(a)) or len(b) != len(a) or not 1 <= len(a) <= MAX_STATES:
        raise ValueError(f"solve: expected a (k, k) with 1 <= k <= {MAX_STATES} and b (k, m), got a "
                         f"{a.shape} and b {b.shape}")
    module = load()
    k, m = b.shape
    out = np.empty((k, m))
    cast = module.ffi.cast
    dropped = module.lib.planquad_ekf_solve(k, cast("double *", a.ctypes.data), a.shape[1], m,
                                            cast("double *", b.ctypes.data), m, cast("double *", out.ctypes.data))
    return out, int(dropped)
