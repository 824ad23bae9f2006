"""The native control callback: native_law.c compiled with cffi, loaded, installed.

MuJoCo accepts a C function pointer (through ctypes) as mjcb_control; calling it
skips the GIL and Python's call overhead, which otherwise cost several times a
bare RK4 step. The C file is compiled on first use against the installed MuJoCo's
headers (so it always matches mjData's layout) into a cache keyed by the source,
MuJoCo and Python versions. Where no C compiler is present, `load()` raises
NativeUnavailable and the simulation falls back to the Python callback.
"""

from __future__ import annotations

import ctypes
import functools
import hashlib
import importlib.machinery
import importlib.util
import os
import pathlib
import sys
import sysconfig
import tempfile

import mujoco
import numpy as np

SOURCE = pathlib.Path(__file__).with_name("native_law.c")
CDEF = """
typedef struct {
  double t0, inv_dt;
  long n;
  const double *x_ref;
  const double *u_ff;
  const double *K;
  int state_index[6];
  int actuator[2];
  int act_index[2];
  double mix[4];
  int n_gain;
  int integral_act[2];
  int integral_actuator[2];
  double low[2], high[2];
  int adaptive;
  int adapt_act[3];
  int adapt_actuator[3];
  double gamma[3];
  double r0, r1, m_nom;
  double rho_min, rho_max;
  const double *dx_ref_dg;
  const double *du_ff_dg;
  const double *p_zdot;
  long capacity;
  double *rec_x, *rec_u, *rec_cmd, *rec_act;
  long out_of_range;
  const double *force;
  int body;
} planquad_law;
extern planquad_law planquad_ctx;
void planquad_control(void *m, void *d);
"""
CALLBACK_TYPE = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_void_p)


class NativeUnavailable(RuntimeError):
    """The native law cannot be built or loaded here (the reason says why)."""


def _cache_dir() -> pathlib.Path:
    root = os.environ.get("PLANQUAD_CACHE") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache"), "planquad")
    return pathlib.Path(root)


def _module_name() -> str:
    key = hashlib.sha256(b"\0".join([SOURCE.read_bytes(), CDEF.encode(), mujoco.__version__.encode(),
                                     sys.version.encode(), sysconfig.get_platform().encode()]))
    return f"_planquad_law_{key.hexdigest()[:16]}"


def _build(name: str, folder: pathlib.Path) -> pathlib.Path:
    try:
        import cffi
    except ImportError as error:
        raise NativeUnavailable(f"cffi is not installed ({error})") from None
    builder = cffi.FFI()
    builder.cdef(CDEF)
    include = pathlib.Path(mujoco.__file__).parent / "include"
    builder.set_source(name, SOURCE.read_text(), include_dirs=[str(include)],
                       extra_compile_args=["-O2"])
    folder.mkdir(parents=True, exist_ok=True)
    # Build in a private folder and rename into place: concurrent first runs don't collide.
    with tempfile.TemporaryDirectory(dir=folder) as scratch:
        try:
            built = pathlib.Path(builder.compile(tmpdir=scratch, verbose=False))
        except Exception as error:   # distutils/setuptools raise several unrelated types
            raise NativeUnavailable(f"cannot compile {SOURCE.name}: {error}") from None
        target = folder / built.name
        os.replace(built, target)
    return target


@functools.cache
def load():
    """The compiled module (its `lib` and `ffi`). Raises NativeUnavailable."""
    name = _module_name()
    folder = _cache_dir()
    suffix = importlib.machinery.EXTENSION_SUFFIXES[0]
    path = folder / f"{name}{suffix}"
    if not path.exists():
        path = _build(name, folder)
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


class NativeCallback:
    """The native twin of sim.StageCallback: same tables in, same records out.

    Holds references to every array whose address the C context keeps.
    """

    def __init__(self, plant, law, capacity: int):
        self.module = load()
        ffi, ctx = self.module.ffi, self.module.lib.planquad_ctx
        self.x = np.zeros((capacity, 6))
        self.u = np.zeros((capacity, 2))
        self.cmd = np.zeros((capacity, 2))
        self.act = np.zeros((capacity, 2))
        ctx.state_index = [int(i) for i in plant.index.state]
        ctx.actuator = [int(i) for i in plant.index.actuators]
        act_index = (plant.model.actuator_actadr[plant.index.actuators] if plant.lagged else [-1, -1])
        ctx.act_index = [int(i) for i in act_index]
        ctx.mix = [float(v) for v in law.mix.ravel()]
        ctx.n_gain = 8 if plant.integral else 6
        ctx.integral_act = [int(i) for i in plant.integral_act_index()]
        ctx.integral_actuator = [int(i) for i in plant.index.integrators]
        ctx.low, ctx.high = ([float(v) for v in bound] for bound in plant.command_range())
        adaptation = law.adaptation
        ctx.adaptive = int(adaptation is not None)
        ctx.adapt_act = [int(i) for i in plant.adapter_act_index()] or [0, 0, 0]
        ctx.adapt_actuator = [int(i) for i in plant.index.adapters] or [0, 0, 0]
        ctx.gamma = list(adaptation.rates) if adaptation else [0.0, 0.0, 0.0]
        ctx.rho_min, ctx.rho_max = (adaptation.rho_bounds if adaptation else (0.0, 0.0))
        ctx.r0, ctx.r1, ctx.m_nom = float(law.r[0]), float(law.r[1]), float(law.nominal.mass)
        ctx.capacity = capacity
        for field in ("x", "u", "cmd", "act"):
            setattr(ctx, f"rec_{field}", self._pointer(getattr(self, field)))
        ctx.out_of_range = 0
        ctx.body = int(plant.model.body("vehicle").id)
        ctx.force = self.module.ffi.NULL
        address = int(ffi.cast("uintptr_t", ffi.addressof(self.module.lib, "planquad_control")))
        self.function = CALLBACK_TYPE(address)

    def _pointer(self, array: np.ndarray):
        assert array.flags.c_contiguous and array.dtype == np.float64
        return self.module.ffi.cast("double *", array.ctypes.data)

    def load(self, table, *, x_ref_seen=None, force=None) -> None:
        """The block's tables (see sim.StageCallback.load)."""
        x_ref = table.x_ref if x_ref_seen is None else x_ref_seen
        self.table = (np.ascontiguousarray(x_ref), np.ascontiguousarray(table.u_ff),
                      np.ascontiguousarray(table.K))
        ctx = self.module.lib.planquad_ctx
        ctx.t0, ctx.inv_dt, ctx.n = table.t0, 1.0 / table.dt, len(table.t)
        ctx.x_ref, ctx.u_ff, ctx.K = (self._pointer(a) for a in self.table)
        self.force = None if force is None else np.ascontiguousarray(force, dtype=np.float64)
        ctx.force = self.module.ffi.NULL if self.force is None else self._pointer(self.force)
        if table.p_zdot is not None:
            self.adaptive_tables = tuple(np.ascontiguousarray(a) for a in
                                         (table.dx_ref_dg, table.du_ff_dg, table.p_zdot))
            ctx.dx_ref_dg, ctx.du_ff_dg, ctx.p_zdot = (self._pointer(a) for a in self.adaptive_tables)

    @property
    def out_of_range(self) -> int:
        return int(self.module.lib.planquad_ctx.out_of_range)
