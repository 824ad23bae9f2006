"""The turbulence filters' all-pole IIR in C (iir.c, iir.h its cdef): scipy.signal.lfilter's
all-pole case, bit for bit, without importing scipy.signal (0.6-1.7 s at a run's start).

Built with the law's helper (planquad.sim.native._build: the same flags, -ffp-contract=off) into
the same cache, keyed by iir.c, iir.h, MuJoCo's, Python's and the platform's versions.
`all_pole` is the native path; planquad.sim.turbulence calls `lfilter`, which takes it where the
library builds and loads and falls back to scipy.signal.lfilter where it does not.
"""

from __future__ import annotations

import functools

import numpy as np

from planquad.errors import NativeUnavailable
from planquad.sim.native import HERE, cached_name, load_cached

IIR_SOURCE, IIR_HEADER = HERE / "iir.c", HERE / "iir.h"

MAX_ORDER = 63   # len(a) - 1 at most: iir.c's buffers


def _module_name() -> str:
    return cached_name("_planquad_iir_", (IIR_SOURCE, IIR_HEADER))


@functools.cache
def load():
    """The compiled IIR (its `lib` and `ffi`). Raises NativeUnavailable."""
    return load_cached(_module_name(), cdef=IIR_HEADER.read_text(), source=IIR_SOURCE.read_text(),
                       what=IIR_SOURCE.name)


@functools.cache
def not_native_because() -> str | None:
    """Why `lfilter` falls back to scipy here (None: it runs in C). Asked once a process."""
    try:
        load()
    except NativeUnavailable as error:
        return str(error)
    return None


def all_pole(a, x, zi) -> tuple[np.ndarray, np.ndarray]:
    """scipy.signal.lfilter([1.0], a, x, zi=zi) in C: a (m + 1,) with a[0] != 0, 1 <= m <= 63,
    x (n,), zi (m,), all float64. Returns (y (n,), zf (m,)), new arrays. Raises NativeUnavailable."""
    module = load()
    a = np.ascontiguousarray(a, dtype=np.float64)
    x = np.ascontiguousarray(x, dtype=np.float64)
    z = np.array(zi, dtype=np.float64, order="C")     # a copy: the C writes the state in place
    if a.ndim != 1 or not 2 <= len(a) <= MAX_ORDER + 1 or x.ndim != 1 or z.shape != (len(a) - 1,):
        raise ValueError(f"all_pole: expected a (m + 1,) with 1 <= m <= {MAX_ORDER}, x (n,) and zi (m,), "
                         f"got a {a.shape}, x {x.shape}, zi {z.shape}")
    if a[0] == 0:
        raise ValueError("all_pole: a[0] must be nonzero")
    y = np.empty(len(x))
    cast = module.ffi.cast
    module.lib.planquad_iir_all_pole(cast("double *", a.ctypes.data), len(a), cast("double *", x.ctypes.data),
                                     len(x), cast("double *", y.ctypes.data), cast("double *", z.ctypes.data))
    return y, z


def lfilter(a, x, zi) -> tuple[np.ndarray, np.ndarray]:
    """scipy.signal.lfilter([1.0], a, x, zi=zi): in C where the library is available, else scipy's."""
    if not_native_because() is None:
        return all_pole(a, x, zi)
    import scipy.signal

    return scipy.signal.lfilter([1.0], a, x, zi=zi)
