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
AERO = HERE / "aero.c"      # the aerodynamics (planquad.sim.aero); one unit after law.c
MOTOR = HERE / "motor.c"    # the motors; law.c includes it
# The flight computer's loop (planquad.sim.native.flight): its header is cdef after law.h, its
# unit compiled after law.c's (it calls law, drive_rotors, apply and judge).
AVIONICS, AVIONICS_HEADER = HERE / "avionics.c", HERE / "avionics.h"
EKF, EKF_HEADER = HERE / "ekf.c", HERE / "ekf.h"   # the EKF, which the flight computer's loop calls
# The C loop over physics steps (planquad.sim.native.loop): after every unit whose step it calls.
LOOP, LOOP_HEADER = HERE / "loop.c", HERE / "loop.h"
UNIT = (SOURCE, AERO, USER, EKF, AVIONICS, LOOP)   # the law's unit, in this order
CDEFS = (HEADER, EKF_HEADER, AVIONICS_HEADER, LOOP_HEADER)     # its cdef, in this order
CALLBACK_TYPE = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_void_p)


def _cache_dir() -> pathlib.Path:
    root = os.environ.get("PLANQUAD_CACHE") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache"), "planquad")
    return pathlib.Path(root)


def cached_name(prefix: str, files) -> str:
    """A compiled module's name in the cache: `prefix` and a hash of its files' bytes, MuJoCo's,
    Python's and the platform's versions (a change in any of them builds another module)."""
    key = hashlib.sha256(b"\0".join([*(path.read_bytes() for path in files), mujoco.__version__.encode(),
                                     sys.version.encode(), sysconfig.get_platform().encode()]))
    return f"{prefix}{key.hexdigest()[:16]}"


def _module_name() -> str:
    return cached_name("_planquad_law_", (*UNIT, *CDEFS, MOTOR))


def _build(name: str, folder: pathlib.Path, *, cdef: str | None = None, source: str | None = None,
           what: str = SOURCE.name) -> pathlib.Path:
    """Compile (cdef, source) into module `name` in folder (by default law.h and the law's unit;
    planquad.sim.native.ekf builds ekf.c alone with the same flags). `what` names it in errors."""
    try:
        import cffi
    except ImportError as error:
        raise NativeUnavailable(f"cffi is not installed ({error})") from None
    builder = cffi.FFI()
    builder.cdef("\n".join(path.read_text() for path in CDEFS) if cdef is None else cdef)
    include = pathlib.Path(mujoco.__file__).parent / "include"
    if source is None:
        source = "\n".join(path.read_text() for path in UNIT)
    builder.set_source(name, source, include_dirs=[str(include), str(HERE)],
                       extra_compile_args=["-O2", "-ffp-contract=off"])   # no FMA: bit-equal to numpy
    folder.mkdir(parents=True, exist_ok=True)
    # Build in a private folder and rename into place: concurrent first runs don't collide.
    with tempfile.TemporaryDirectory(dir=folder) as scratch:
        try:
            built = pathlib.Path(builder.compile(tmpdir=scratch, verbose=False))
        except Exception as error:   # distutils/setuptools raise several unrelated types
            raise NativeUnavailable(f"cannot compile {what}: {error}") from None
        target = folder / built.name
        os.replace(built, target)
    return target


def load_cached(name: str, *, cdef: str | None = None, source: str | None = None, what: str = SOURCE.name):
    """Module `name` from the cache, compiled there first (_build's arguments) where it is not."""
    folder = _cache_dir()
    path = folder / f"{name}{importlib.machinery.EXTENSION_SUFFIXES[0]}"
    if not path.exists():
        path = _build(name, folder, cdef=cdef, source=source, what=what)
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@functools.cache
def load():
    """The compiled module (its `lib` and `ffi`). Raises NativeUnavailable."""
    return load_cached(_module_name())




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


def set_aero(target, params, wind) -> None:
    """Copy a planquad.sim.aero.AeroParams and its MeanWind into a planquad_aero_params struct."""
    target.k = [float(v) for v in params.vector()]
    target.ground_effect = int(params.ground_effect)
    target.mean = [float(v) for v in wind.mean]
    target.profile = int(wind.profile)
    target.wind = [float(wind.speed), float(wind.height), float(wind.exponent), float(wind.min_height),
                   float(wind.ground_height)]


def aero_once(params, wind, x, thrust, air, omega=None):
    """planquad_aero for one vehicle, from Python (for the tests that hold it to aero.wrench):
    x (6,), thrust (2,), air (3,), omega (2,) or None. Returns (wrench (3,), record (10,))."""
    module = load()
    ffi = module.ffi
    c_params = ffi.new("planquad_aero_params *")
    set_aero(c_params, params, wind)
    keep = [np.ascontiguousarray(np.asarray(v, dtype=np.float64)) for v in (x, thrust, air)]
    om = None if omega is None else np.ascontiguousarray(np.asarray(omega, dtype=np.float64))
    out, record = np.zeros(3), np.zeros(10)
    module.lib.planquad_aero(c_params, *(_pointer(module, a) for a in keep),
                             ffi.NULL if om is None else _pointer(module, om),
                             _pointer(module, out), _pointer(module, record))
    return out, record


def set_motor(target, params, i: int | None = None) -> None:
    """Copy a planquad.vehicle.motor.MotorParams (sample i of per-sample arrays) into a planquad_motor."""
    def value(v):
        return float(v) if np.ndim(v) == 0 else float(np.asarray(v)[0 if i is None else i])
    for name in ("rate", "k_T", "k_Q", "omega_min", "omega_max", "accel_max", "drop", "inv_capacity",
                 "voltage", "inv_power"):
        setattr(target, name, value(getattr(params, name)))
    target.battery = int(params.battery)


def motor_once(params, cmd, omega, charge=0.0):
    """planquad_motor_step for one sample, from Python (for the test that holds it to motor_step):
    cmd, omega (2,), charge a float. Returns (omega_cmd (2,), omega_dot (2,), thrust (2,), row (k,))."""
    module = load()
    c = module.ffi.new("planquad_motor *")
    set_motor(c, params)
    cmd, omega = (np.ascontiguousarray(np.asarray(a, dtype=np.float64).reshape(2)) for a in (cmd, omega))
    out = [np.zeros(2), np.zeros(2), np.zeros(2), np.zeros(10)]
    k = module.lib.planquad_motor_step(c, _pointer(module, cmd), _pointer(module, omega), float(charge),
                                       *(_pointer(module, a) for a in out))
    return out[0], out[1], out[2], out[3][:k]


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
        ctx.aero, ctx.air, ctx.rec_aero = ffi.NULL, ffi.NULL, ffi.NULL
        self.aero = np.zeros((capacity, 10))
        self.aero_on = False
        self._set_motor(ctx, plant, capacity)
        address = int(ffi.cast("uintptr_t", ffi.addressof(self.module.lib, "planquad_control")))
        self.function = CALLBACK_TYPE(address)

    def set_air(self, air) -> None:
        """The aerodynamics and mean wind (a planquad.sim.air.Air), or None: none."""
        ctx, ffi = self.module.lib.planquad_ctx, self.module.ffi
        self.aero_on = air is not None
        if air is None:
            ctx.aero = ctx.air = ctx.rec_aero = ffi.NULL
            return
        self.aero_params = ffi.new("planquad_aero_params *")
        set_aero(self.aero_params, air.params, air.mean)
        ctx.aero = self.aero_params
        ctx.rec_aero = _pointer(self.module, self.aero)

    def _set_motor(self, ctx, plant, capacity: int) -> None:
        """The motors' constants and addresses (motor_on 0 without motors)."""
        from planquad.vehicle.motor import MotorParams

        ctx.motor_on = int(plant.motor is not None)
        self.motor_rec = np.zeros((capacity, 0 if plant.motor is None else len(plant.motor.log_names())))
        ctx.n_motor = self.motor_rec.shape[1]
        self._motor_keep = self.motor_rec if self.motor_rec.size else np.zeros(1)   # a valid pointer
        ctx.rec_motor = _pointer(self.module, self._motor_keep)
        if plant.motor is None:
            return
        set_motor(ctx.motor, MotorParams.of(plant.motor))
        ctx.motor_act = [int(i) for i in plant.motor_act_index()]
        ctx.motor_actuator = [int(i) for i in plant.motor_actuators()]
        ctx.battery_act, ctx.battery_actuator = plant.battery_index() if plant.motor.battery else (0, 0)

    def load(self, table, *, noise=None, force=None, force_end=None, air=None) -> None:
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
        if self.aero_on:
            self.air = np.ascontiguousarray(air, dtype=np.float64)
            ctx.air = _pointer(module, self.air)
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
        c.warning_field = 1          # the count (set_warning_field: lastinfo for an old release's log)
        qpos, qvel, act, ctrl = (column(n) for n in ("qpos", "qvel", "act", "ctrl"))
        c.x_col = [qpos + int(j) if j < nq else qvel + int(j) - nq for j in first.index.state]
        c.act_col = [act + int(a) for a in first.rotor_act_index()] if first.lagged else [-1, -1]
        c.ctrl_col = [ctrl + int(a) for a in first.index.actuators]
        c.motor, c.n_motor, c.rec_motor = ffi.NULL, 0, ffi.NULL
        if first.motor is not None:
            # The motors' thrust is what the rotors' ctrl holds: recorded and measured from there.
            c.act_col = list(c.ctrl_col)
            self._set_motors(c, plants, act, ctrl)
        states = first.controller_act_index()
        c.n_state = len(states)
        c.state_col = [act + int(a) for a in states] + [0] * (8 - len(states))
        c.state_ctrl_col = [ctrl + int(a) for a in first.index.controller] + [0] * (8 - len(states))
        body = first.model.body("vehicle").id
        c.force_col = [column("xfrc_applied") + 6 * body + axis for axis in (0, 2)]
        c.torque_col = column("xfrc_applied") + 6 * body + 4
        c.dx_ref_dg = c.du_ff_dg = c.p_zdot = c.force = ffi.NULL
        c.aero = c.air = c.rec_aero = ffi.NULL

    def set_warning_field(self, field: int) -> None:
        """Read batch.warning's column `field` as "warned": 1 the count (mjWarningStat.number), 0
        lastinfo, as planquad 0.7.0 and earlier did (planquad.sim.sampled.WARNING_COUNT)."""
        if field not in (0, 1):
            raise ValueError(f"warning_field: expected 0 or 1, got {field!r}")
        self.ctx.warning_field = int(field)

    def set_air(self, airs) -> None:
        """Each sample's aerodynamics and mean wind (planquad.sim.air.Air, S of them), or None."""
        ffi, c = self.module.ffi, self.ctx
        if airs is None:
            c.aero = ffi.NULL
            return
        self.aero_params = ffi.new("planquad_aero_params[]", len(airs))
        for i, air in enumerate(airs):
            set_aero(self.aero_params[i], air.params, air.mean)
        c.aero = self.aero_params

    def _set_motors(self, c, plants, act: int, ctrl: int) -> None:
        """Each sample's motors (ω̇ held over the step: planquad.vehicle.motor) and their columns."""
        from planquad.vehicle.motor import MotorParams

        first, ffi = plants[0], self.module.ffi
        params = MotorParams.of([p.motor for p in plants], held_over=float(first.model.opt.timestep))
        motors = ffi.new("planquad_motor[]", len(plants))
        for i in range(len(plants)):
            set_motor(motors[i], params, i)
        self.keep["motors"] = motors
        c.motor = motors
        c.motor_col = [act + int(a) for a in first.motor_act_index()]
        c.motor_ctrl_col = [ctrl + int(a) for a in first.motor_actuators()]
        if params.battery:
            at, actuator = first.battery_index()
            c.battery_col, c.battery_ctrl_col = act + at, ctrl + actuator
        c.n_motor = len(first.motor.log_names())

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

    def load_motor(self, records: np.ndarray | None) -> None:
        """Where the block's motor columns go: (n, S, k) C-contiguous float64, or None."""
        if records is not None:
            self.ctx.rec_motor = self._pointer("rec_motor", records)

    def load(self, *, low, high, x_ref, u_ff, K, force, records, warned, adaptive=None, air=None,
             aero_records=None) -> None:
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
        if air is not None:         # (n, 3, S); aero_records (n, S, 10) with records
            c.air = self._pointer("air", air)
            if aero_records is not None:
                c.rec_aero = self._pointer("rec_aero", aero_records)
        if records is not None:
            c.rec_x, c.rec_u, c.rec_cmd, c.rec_act = (self._pointer(f"rec_{i}", a)
                                                      for i, a in enumerate(records))
            c.warned = self._pointer("warned", warned.view(np.uint8), "unsigned char *")

    def measure_into(self, stats, diverged: np.ndarray, gains: np.ndarray, *, bound: float,
                     lagged: bool, x_diverged: np.ndarray, warned_diverged: np.ndarray,
                     warnings_diverged: np.ndarray) -> None:
        """Judge and measure every step in C: the verdicts into diverged (S,) int64 (with the
        state x_diverged (S, 6), warned_diverged (S,) bool and the warnings' entries at the
        warning field, warnings_diverged (S, mjNWARNING) int32, at that step), the metrics into
        stats (a planquad.sim.metrics.TrackingStats of S samples, updated in place)."""
        c = self.ctx
        c.bound, c.lagged = float(bound), int(lagged)
        c.diverged = self._pointer("diverged", diverged, "long long *")
        c.x_diverged = self._pointer("x_diverged", x_diverged)
        c.warned_diverged = self._pointer("warned_diverged", warned_diverged.view(np.uint8),
                                          "unsigned char *")
        assert warnings_diverged.dtype == np.int32 and warnings_diverged.shape == (self.S, c.nwarn)
        c.warnings_diverged = self._pointer("warnings_diverged", warnings_diverged, "int *")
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
