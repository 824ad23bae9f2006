"""The native law: law.c compiled with cffi, loaded, and driven for both engines.

law.h is the one description of the C structs (cffi reads it as its cdef; law.c
includes it). MuJoCo accepts a C function pointer (through ctypes) as mjcb_control; calling it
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

from planquad.errors import NativeUnavailable

HERE = pathlib.Path(__file__).resolve().parent
SOURCE, HEADER = HERE / "law.c", HERE / "law.h"
USER = HERE / "user.c"      # a user's compiled controller in both engines; one unit with law.c
CALLBACK_TYPE = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_void_p)


def _cache_dir() -> pathlib.Path:
    root = os.environ.get("PLANQUAD_CACHE") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache"), "planquad")
    return pathlib.Path(root)


def _module_name() -> str:
    key = hashlib.sha256(b"\0".join([SOURCE.read_bytes(), HEADER.read_bytes(), USER.read_bytes(),
                                     mujoco.__version__.encode(), sys.version.encode(), sysconfig.get_platform().encode()]))
    return f"_planquad_law_{key.hexdigest()[:16]}"


def _build(name: str, folder: pathlib.Path) -> pathlib.Path:
    try:
        import cffi
    except ImportError as error:
        raise NativeUnavailable(f"cffi is not installed ({error})") from None
    builder = cffi.FFI()
    builder.cdef(HEADER.read_text())
    include = pathlib.Path(mujoco.__file__).parent / "include"
    builder.set_source(name, SOURCE.read_text() + "\n" + USER.read_text(), include_dirs=[str(include), str(HERE)],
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




def _pointer(module, array: np.ndarray, ctype: str = "double *"):
    assert array.flags.c_contiguous, "the C law reads C-contiguous arrays"
    return module.ffi.cast(ctype, array.ctypes.data)


def set_params(target, params) -> None:
    """Copy a planquad.controllers.law.LawParams into a planquad_law_params struct."""
    target.mix = [float(v) for v in np.asarray(params.mix).ravel()]
    target.n_gain = params.n_gain
    target.integral, target.adaptive = int(params.integral), int(params.adaptive)
    target.adapt_at = params.adapt_at
    target.gamma = [float(g) for g in params.gamma]
    target.r = [float(v) for v in params.r]
    target.rho_min, target.rho_max = float(params.rho_min), float(params.rho_max)
    target.dg_max = float(params.dg_max)


def law_once(params, x, z, *, x_ref, u_ff, K, low, high, dx_ref_dg=None, du_ff_dg=None, p_zdot=None):
    """planquad_law for one sample, from Python (for the tests that hold it to law_step).

    Shapes as planquad.controllers.law.law_step for S = 1: x (6,), z (m,), x_ref (6,),
    u_ff (2,), K (2, n_gain), low, high (2,). Returns (u (2,), cmd (2,), zdot (m,), saturated).
    """
    module = load()
    ffi = module.ffi
    c_params = ffi.new("planquad_law_params *")
    set_params(c_params, params)

    def array(values, size):
        return np.ascontiguousarray(np.broadcast_to(np.asarray(values, dtype=np.float64), (size,)))

    keep = {"x": array(x, 6), "x_ref": array(x_ref, 6), "u_ff": array(u_ff, 2),
            "K": np.ascontiguousarray(np.asarray(K, dtype=np.float64)),
            "z": np.zeros(1) if len(z) == 0 else array(z, len(z)),
            "low": array(low, 2), "high": array(high, 2)}
    for name, value, size in (("dx_ref_dg", dx_ref_dg, 6), ("du_ff_dg", du_ff_dg, 2), ("p_zdot", p_zdot, 6)):
        keep[name] = None if value is None else array(value, size)
    u, cmd, zdot = np.zeros(2), np.zeros(2), np.zeros(max(len(z), 1))
    saturated = module.lib.planquad_law(
        c_params, *(ffi.NULL if keep[n] is None else _pointer(module, keep[n])
                    for n in ("x", "x_ref", "u_ff", "K", "z", "low", "high", "dx_ref_dg", "du_ff_dg",
                              "p_zdot")),
        _pointer(module, u), _pointer(module, cmd), _pointer(module, zdot))
    return u, cmd, zdot[:len(z)], bool(saturated)


class NativeCallback:
    """The native twin of planquad.sim.continuous.StageCallback: same tables in, same records out.

    Holds references to every array whose address the C context keeps.
    """

    kind = "native"

    def __init__(self, plant, law, capacity: int):
        self.module = load()
        ffi, ctx = self.module.ffi, self.module.lib.planquad_ctx
        self.x = np.zeros((capacity, 6))
        self.u = np.zeros((capacity, 2))
        self.cmd = np.zeros((capacity, 2))
        self.act = np.zeros((capacity, 2))
        self.signals = np.zeros((capacity, 0))     # the built-in law logs nothing beyond the steps
        set_params(ctx.law, law.params)
        ctx.state_index = [int(i) for i in plant.index.state]
        ctx.actuator = [int(i) for i in plant.index.actuators]
        ctx.act_index = [int(i) for i in plant.rotor_act_index()] if plant.lagged else [-1, -1]
        states = plant.controller_act_index()
        ctx.n_state = len(states)
        ctx.state_act = [int(i) for i in states] + [0] * (8 - len(states))
        ctx.state_actuator = [int(i) for i in plant.index.controller] + [0] * (8 - len(states))
        ctx.low, ctx.high = ([float(v) for v in bound] for bound in plant.command_range())
        ctx.capacity = capacity
        for field in ("x", "u", "cmd", "act"):
            setattr(ctx, f"rec_{field}", _pointer(self.module, getattr(self, field)))
        ctx.out_of_range = 0
        ctx.body = int(plant.model.body("vehicle").id)
        ctx.force = ctx.force_end = ctx.dx_ref_dg = ctx.du_ff_dg = ctx.p_zdot = ffi.NULL
        ctx.previous = -2
        address = int(ffi.cast("uintptr_t", ffi.addressof(self.module.lib, "planquad_control")))
        self.function = CALLBACK_TYPE(address)

    def load(self, table, *, noise=None, force=None, force_end=None) -> None:
        """The block's tables (see planquad.sim.continuous.StageCallback.load)."""
        x_ref = table.x_ref if noise is None else table.x_ref - noise   # e = (x + noise) − x_ref
        self.table = [np.ascontiguousarray(a) for a in (x_ref, table.u_ff, table.K)]
        ctx, module = self.module.lib.planquad_ctx, self.module
        ctx.t0, ctx.inv_dt, ctx.n = table.t0, 1.0 / table.dt, len(table.t)
        ctx.x_ref, ctx.u_ff, ctx.K = (_pointer(module, a) for a in self.table)
        self.force = None if force is None else np.ascontiguousarray(force, dtype=np.float64)
        ctx.force = module.ffi.NULL if self.force is None else _pointer(module, self.force)
        self.force_end = None if force_end is None else np.ascontiguousarray(force_end, dtype=np.float64)
        ctx.force_end = module.ffi.NULL if self.force_end is None else _pointer(module, self.force_end)
        ctx.previous = -2
        if table.p_zdot is not None:
            self.adaptive_tables = [np.ascontiguousarray(a) for a in
                                    (table.dx_ref_dg, table.du_ff_dg, table.p_zdot)]
            ctx.dx_ref_dg, ctx.du_ff_dg, ctx.p_zdot = (_pointer(module, a) for a in self.adaptive_tables)

    @property
    def out_of_range(self) -> int:
        return int(self.module.lib.planquad_ctx.out_of_range)


class NativeBatchLaw:
    """The native twin of SampledLoop's per-step work: step(k) does for every sample what one
    iteration of the Python loop does (the law, the command, the records, the verdict and
    the metrics), writing into the batch's state rows.

    Holds references to every array whose address the C context keeps.
    """

    def __init__(self, batch, plants, law):
        self.module = load()
        ffi = self.module.ffi
        self.ctx = self._context()
        first = plants[0]
        state = batch.state
        self.keep = {"state": state, "warning": batch.warning}

        def column(name: str) -> int:
            return self._column(batch, name)

        assert state.flags.c_contiguous and batch.warning.flags.c_contiguous
        c, nq = self.ctx, first.model.nq
        self.S = state.shape[0]
        self._set_law(c, law)
        c.S, c.nstate = state.shape
        c.state = ffi.cast("double *", state.ctypes.data)
        c.warning = ffi.cast("int *", batch.warning.ctypes.data)
        c.nwarn = batch.warning.shape[1]
        qpos, qvel, act, ctrl = (column(n) for n in ("qpos", "qvel", "act", "ctrl"))
        c.x_col = [qpos + int(j) if j < nq else qvel + int(j) - nq for j in first.index.state]
        c.act_col = [act + int(a) for a in first.rotor_act_index()] if first.lagged else [-1, -1]
        c.ctrl_col = [ctrl + int(a) for a in first.index.actuators]
        states = first.controller_act_index()
        c.n_state = len(states)
        c.state_col = [act + int(a) for a in states] + [0] * (8 - len(states))
        c.state_ctrl_col = [ctrl + int(a) for a in first.index.controller] + [0] * (8 - len(states))
        body = first.model.body("vehicle").id
        c.force_col = [column("xfrc_applied") + 6 * body + axis for axis in (0, 2)]
        c.dx_ref_dg = c.du_ff_dg = c.p_zdot = c.force = ffi.NULL

    def _set_law(self, c, law) -> None:
        set_params(c.law, law.params)

    def _context(self):
        """The C context the steps read (planquad_batch_law)."""
        return self.module.ffi.new("planquad_batch_law *")

    @staticmethod
    def _column(batch, name: str) -> int:
        """Where the bound field's first entry sits in a state row of the batch."""
        state = batch.state
        return (batch.bind(name).ctypes.data - state.ctypes.data) // state.itemsize

    def _pointer(self, name: str, array: np.ndarray, ctype: str = "double *"):
        self.keep[name] = array
        return _pointer(self.module, array, ctype)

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
        stats (a planquad.sim.metrics.TrackingStats of S samples, updated in place)."""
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
