"""The numerics a log's bits depend on: pinned at import, described for the log.

numpy and OpenBLAS choose their kernels by the CPU they find. Two of those choices
change the last bits of what planquad computes (measured here, numpy 2.4.6,
scipy 1.17.1): numpy's AVX-512 float64 kernels for arctan2, exp, log, power, tan
(sin, cos, sqrt and the reductions are the same bits on every level), and
OpenBLAS's SkylakeX kernels for the LAPACK calls of the gain schedule (eig, solve).
A log written on an AVX-512 Xeon then fails to verify on an AVX2 EPYC from step 42.

`pin` fixes both to what every x86-64-v3 CPU (AVX2 + FMA, 2013 on) has: numpy's
AVX-512 dispatch disabled and OpenBLAS on its Haswell kernels. Both libraries read
their environment variable once, when they load, so `pin` must run before numpy is
imported (planquad/__init__.py calls it first); a variable the user set is kept.
`describe` says what is in effect, for the log's metadata and for verify.
`PLANQUAD_NUMERICS=native` leaves the libraries to choose (faster on AVX-512, and
logs that verify only on a CPU like this one).
"""

from __future__ import annotations

import os
import platform
import sys

# numpy >= 2.4's dispatch targets above x86-64-v3; disabling them leaves the AVX2 kernels.
NUMPY_ABOVE_V3 = ("X86_V4", "AVX512_ICL", "AVX512_SPR")
OPENBLAS_CORE = "Haswell"
# The CPU features the libraries' and libm's choices depend on (x86-64-v3 and v4).
V3_FLAGS = ("avx", "avx2", "fma", "bmi1", "bmi2", "f16c", "movbe")
V4_FLAGS = ("avx512f", "avx512bw", "avx512cd", "avx512dq", "avx512vl")


def cpu_flags() -> frozenset[str]:
    """The CPU's feature flags as Linux lists them (empty where /proc/cpuinfo is absent)."""
    try:
        with open("/proc/cpuinfo", encoding="ascii", errors="replace") as cpuinfo:
            for line in cpuinfo:
                if line.startswith("flags"):
                    return frozenset(line.partition(":")[2].split())
    except OSError:
        pass
    return frozenset()


# Whether planquad/__init__.py, not the user, set MUJOCO_GL (to egl) before MuJoCo loaded.
gl_chosen_here = False


def cpu_level(flags: frozenset[str] | None = None) -> str:
    """The x86-64 micro-architecture level the CPU provides: 'x86-64-v4', 'x86-64-v3', or
    'below x86-64-v3' (and the machine's name off x86-64)."""
    if platform.machine() not in ("x86_64", "AMD64"):
        return platform.machine() or "unknown"
    flags = cpu_flags() if flags is None else flags
    if not all(f in flags for f in V3_FLAGS):
        return "below x86-64-v3"
    return "x86-64-v4" if all(f in flags for f in V4_FLAGS) else "x86-64-v3"


def pin() -> bool:
    """Pin numpy's dispatch and OpenBLAS's kernels to x86-64-v3 in this process and its
    children, where neither library is loaded yet and the CPU has x86-64-v3. Whether it pinned."""
    if os.environ.get("PLANQUAD_NUMERICS") == "native" or "numpy" in sys.modules:
        return False
    if cpu_level() not in ("x86-64-v3", "x86-64-v4"):
        return False
    os.environ.setdefault("NPY_DISABLE_CPU_FEATURES", " ".join(NUMPY_ABOVE_V3))
    os.environ.setdefault("OPENBLAS_CORETYPE", OPENBLAS_CORE)
    return True


def warn_if_unpinned() -> None:
    """Warn once (NumericsWarning) where numpy was loaded before planquad with its AVX-512
    kernels: this process's logs then verify bit for bit only where those kernels run."""
    if os.environ.get("PLANQUAD_NUMERICS") == "native" or "numpy" not in sys.modules:
        return
    if numpy_level() == "x86-64-v4":
        import warnings

        from planquad.errors import NumericsWarning

        warnings.warn(NumericsWarning(
            "numpy was imported before planquad, with its AVX-512 kernels: logs written in this process "
            "verify bit for bit only on AVX-512 CPUs (and with PLANQUAD_NUMERICS=native); to write logs "
            f"that verify on any x86-64-v3 CPU, {how_to_pin()}"), stacklevel=3)


def numpy_level() -> str:
    """The highest x86-64 level of numpy's dispatched kernels in effect ('x86-64-v3', …)."""
    import numpy as np

    features = np._core._multiarray_umath.__cpu_features__
    for level in ("X86_V4", "X86_V3", "X86_V2"):
        if features.get(level):
            return "x86-64-" + level[-2:].lower()
    return "baseline"


def openblas_cores() -> str:
    """The OpenBLAS kernels numpy's (and, once loaded, scipy's) LAPACK run on, e.g. 'Haswell'
    (distinct names comma-separated; 'unknown' where threadpoolctl cannot tell)."""
    import numpy  # noqa: F401  (its OpenBLAS; scipy's is described where it is loaded)

    found = _loaded_openblas_cores()
    if found is None:      # no /proc/self/maps to read: threadpoolctl's own search
        from threadpoolctl import threadpool_info

        found = [info.get("architecture") for info in threadpool_info()
                 if info.get("internal_api") == "openblas"]
    cores = sorted({str(core or "unknown") for core in found})
    return ",".join(cores) or "none"


# threadpoolctl's OpenBLASController: the library names it recognises and its symbols' affixes
_OPENBLAS_NAMES = ("libopenblas", "libscipy_openblas", "openblas")
_OPENBLAS_AFFIXES = [(p, s) for p in ("", "scipy_") for s in ("", "64_", "_64")]


def _loaded_openblas_cores() -> list[str | None] | None:
    """openblas_get_corename() of each OpenBLAS loaded in this process, found as threadpoolctl
    finds it (a loaded library whose file name starts with one of its names, the symbols'
    affixes probed in its order) but from /proc/self/maps, without importing threadpoolctl
    (~30 ms of every run's start). None where /proc/self/maps cannot be read."""
    import ctypes

    try:
        with open("/proc/self/maps", encoding="utf-8", errors="replace") as maps:
            paths = {line.split(None, 5)[5].strip() for line in maps if len(line.split(None, 5)) == 6}
    except OSError:
        return None
    cores = []
    # (the kernel writes the mapped file's resolved path: no links to follow)
    named = (p for p in paths if p.startswith("/") and os.path.basename(p).lower().startswith(_OPENBLAS_NAMES))
    for path in sorted(named):
        try:
            library = ctypes.CDLL(path, mode=getattr(os, "RTLD_NOLOAD", 0) | ctypes.RTLD_GLOBAL)
        except OSError:
            continue
        affix = next(((p, s) for p, s in _OPENBLAS_AFFIXES
                      if hasattr(library, f"{p}openblas_get_num_threads{s}")), None)
        if affix is None:
            continue
        corename = getattr(library, f"{affix[0]}openblas_get_corename{affix[1]}", None)
        if corename is None:
            cores.append(None)
            continue
        corename.restype = ctypes.c_char_p
        cores.append(corename().decode("utf-8"))
    return cores


def describe() -> dict[str, str]:
    """What this process's bits depend on besides the library versions: the CPU's level,
    numpy's kernels, OpenBLAS's kernels, the C library. Strings, for the log's metadata."""
    libc, libc_version = platform.libc_ver()
    return {"cpu": cpu_level(), "numpy_kernels": numpy_level(), "openblas": openblas_cores(),
            "libc": f"{libc} {libc_version}".strip() or "unknown"}


# The libraries whose releases change a run's bits (mujoco's physics, numpy's and scipy's
# kernels and their OpenBLAS); python's own float formatting and libm calls.
VERSIONED = ("mujoco", "numpy", "scipy", "python")
# The metadata keys `environment` writes, in its order.
ENVIRONMENT_KEYS = (*VERSIONED, "platform", "cpu", "numpy_kernels", "openblas", "libc")


def environment() -> dict[str, str]:
    """Everything a log's bits depend on: the versions of VERSIONED, the platform, and
    `describe()`. Strings, for the log's metadata."""
    import mujoco
    import numpy as np

    scipy_version = installed_version("scipy")     # not imported for it: `planquad run` starts without scipy
    return {"mujoco": mujoco.__version__, "numpy": np.__version__, "scipy": scipy_version,
            "python": platform.python_version(), "platform": f"{sys.platform}-{platform.machine()}",
            **describe()}


def installed_version(name: str) -> str:
    """The installed distribution's version as importlib.metadata.version reads it (its
    METADATA's Version), 'none' if it is not installed. The first `name-*.dist-info` on sys.path
    read directly, as importlib.metadata finds it, without importing importlib.metadata's
    machinery (~15 ms of a run's start); importlib.metadata itself where that finds nothing."""
    prefix = name.lower() + "-"
    for entry in sys.path:
        try:
            names = sorted(os.listdir(entry or "."))
        except OSError:
            continue
        for folder in names:
            if folder.lower().startswith(prefix) and folder.endswith(".dist-info"):
                try:
                    with open(os.path.join(entry or ".", folder, "METADATA"), encoding="utf-8") as meta:
                        for line in meta:
                            if line.startswith("Version:"):
                                return line.split(":", 1)[1].strip()
                            if not line.strip():
                                break
                except OSError:
                    pass
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version(name)
    except PackageNotFoundError:
        return "none"


def pinned(described: dict[str, str]) -> bool:
    """Whether `described` (a `describe()`) is the portable numerics `pin` sets."""
    return (described.get("numpy_kernels") == "x86-64-v3"
            and described.get("openblas") == OPENBLAS_CORE)


def how_to_pin() -> str:
    """The advice for a process whose numerics are not pinned."""
    return (f"import planquad before numpy, or set NPY_DISABLE_CPU_FEATURES='{' '.join(NUMPY_ABOVE_V3)}' "
            f"OPENBLAS_CORETYPE={OPENBLAS_CORE} before Python starts")
