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
typedef struct {
  long S, nstate;
  double *state;
  const int *warning;
  int nwarn;
  int x_col[6];
  int act_col[2];
  int integral_col[2];
  int ctrl_col[2];
  int integrator_ctrl_col[2];
  int force_col[2];
  int n_gain;
  double mix[4];
  const double *low, *high;
  const double *x_ref;
  int ref_per_sample;
  const double *u_ff;
  const double *K;
  const double *force;
  double *rec_x, *rec_u, *rec_cmd, *rec_act;
  unsigned char *warned;
  int adaptive;
  int adapt_col[3];
  int adapt_ctrl_col[3];
  double gamma[3], r[2], rho_min, rho_max;
  const double *dx_ref_dg;
  const double *du_ff_dg;
  const double *p_zdot;
  const double *true_ref;
  double bound;
  long start;
  const double *gains;
  int lagged;
  long long *diverged;
  double *sum_sq, *max_abs, *final;
  double *max_position, *peak;
  long long *saturated, *steps;
  int record;
  double *x_diverged;
  unsigned char *warned_diverged;
} planquad_batch_law;
void planquad_batch_step(const planquad_batch_law *c, long k);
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
                       extra_compile_args=["-O2", "-ffp-contract=off"])   # no FMA: bit-equal to numpy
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


class NativeBatchLaw:
    """The native twin of SampledLoop's per-step law: step(k) does for every sample what one
    iteration of the Python loop does, writing into the batch's state rows.

    Holds references to every array whose address the C context keeps.
    """

    def __init__(self, batch, plants, law):
        self.module = load()
        ffi = self.module.ffi
        self.ctx = ffi.new("planquad_batch_law *")
        first = plants[0]
        state = batch.state
        self.keep = {"state": state, "warning": batch.warning}

        def column(name: str) -> int:
            """Where the bound field's first entry sits in a state row."""
            view = batch.bind(name)
            return (view.ctypes.data - state.ctypes.data) // state.itemsize

        assert state.flags.c_contiguous and batch.warning.flags.c_contiguous
        c, nq = self.ctx, first.model.nq
        c.S, c.nstate = state.shape
        c.state = ffi.cast("double *", state.ctypes.data)
        c.warning = ffi.cast("int *", batch.warning.ctypes.data)
        c.nwarn = batch.warning.shape[1]
        qpos, qvel, act, ctrl = (column(n) for n in ("qpos", "qvel", "act", "ctrl"))
        c.x_col = [qpos + int(j) if j < nq else qvel + int(j) - nq for j in first.index.state]
        actadr = first.model.actuator_actadr
        c.act_col = [act + int(a) for a in actadr[first.index.actuators]] if first.lagged else [-1, -1]
        c.integral_col = [act + int(a) for a in first.integral_act_index()] or [-1, -1]
        c.ctrl_col = [ctrl + int(a) for a in first.index.actuators]
        c.integrator_ctrl_col = [ctrl + int(a) for a in first.index.integrators] or [-1, -1]
        body = first.model.body("vehicle").id
        c.force_col = [column("xfrc_applied") + 6 * body + axis for axis in (0, 2)]
        c.n_gain = 8 if first.integral else 6
        c.mix = [float(v) for v in law.mix.ravel()]
        adaptation = law.adaptation
        c.adaptive = int(adaptation is not None)
        if adaptation is not None:
            c.adapt_col = [act + int(a) for a in first.adapter_act_index()]
            c.adapt_ctrl_col = [ctrl + int(a) for a in first.index.adapters]
            c.gamma = [float(g) for g in adaptation.rates]
            c.r = [float(v) for v in law.r]
            c.rho_min, c.rho_max = (float(b) for b in adaptation.rho_bounds)

    def _pointer(self, name: str, array: np.ndarray, ctype: str = "double *"):
        self.keep[name] = array
        assert array.flags.c_contiguous
        return self.module.ffi.cast(ctype, array.ctypes.data)

    def load(self, *, low, high, x_ref, u_ff, K, force, records, warned, adaptive=None) -> None:
        """The block's arrays: x_ref (n, 6) or (n, 6, S); force (n, 2, S) or None; records
        x (n, S, 6), u, cmd, act (n, S, 2) and warned (n, S) bool, or None (metrics only);
        adaptive: (dx_ref_dg (n, 6), du_ff_dg (n, 2), p_zdot (n, 6)) with adaptation.
        All C-contiguous float64."""
        c = self.ctx
        c.record = int(records is not None)
        if adaptive is not None:
            c.dx_ref_dg, c.du_ff_dg, c.p_zdot = (self._pointer(n, a) for n, a in
                                                 zip(("dx_ref_dg", "du_ff_dg", "p_zdot"), adaptive))
        c.low, c.high = self._pointer("low", low), self._pointer("high", high)
        c.ref_per_sample = int(x_ref.ndim == 3)
        c.x_ref, c.u_ff, c.K = (self._pointer(n, a) for n, a in (("x_ref", x_ref), ("u_ff", u_ff), ("K", K)))
        c.force = self.module.ffi.NULL if force is None else self._pointer("force", force)
        if records is not None:
            c.rec_x, c.rec_u, c.rec_cmd, c.rec_act = (self._pointer(f"rec_{i}", a)
                                                      for i, a in enumerate(records))
            c.warned = self._pointer("warned", warned.view(np.uint8), "unsigned char *")

    def measure_into(self, stats, diverged: np.ndarray, gains: np.ndarray, *, bound: float,
                     lagged: bool, x_diverged: np.ndarray, warned_diverged: np.ndarray) -> None:
        """Judge and measure every step in C: the verdicts into diverged (S,) int64 (with the
        state x_diverged (S, 6) and warned_diverged (S,) bool at that step), the metrics into
        stats (a planquad.metrics.TrackingStats of S samples, updated in place)."""
        c = self.ctx
        c.bound, c.lagged = float(bound), int(lagged)
        c.diverged = self._pointer("diverged", diverged, "long long *")
        c.x_diverged = self._pointer("x_diverged", x_diverged)
        c.warned_diverged = self._pointer("warned_diverged", warned_diverged.view(np.uint8),
                                          "unsigned char *")
        c.gains = self._pointer("gains", gains)
        for name in ("sum_sq", "max_abs", "final", "max_position", "peak"):
            setattr(c, name, self._pointer(name, getattr(stats, name)))
        for name in ("saturated", "steps"):
            setattr(c, name, self._pointer(name, getattr(stats, name), "long long *"))

    def set_block(self, start: int, true_ref: np.ndarray) -> None:
        self.ctx.start = start
        self.ctx.true_ref = self._pointer("true_ref", np.ascontiguousarray(true_ref))

    def step(self, k: int) -> None:
        self.module.lib.planquad_batch_step(self.ctx, k)
