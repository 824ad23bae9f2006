"""A user's compiled controller (planquad.controllers.compiled.CompiledLaw) driven from C.

`UserCallback` is the twin of planquad.sim.continuous.StageCallback for such a law
(MuJoCo's mjcb_control is user.c's planquad_user_control, which calls the kernel at
every integrator stage), and `UserBatchLaw` the twin of the sampled engine's Python
steps (user.c's planquad_user_batch_step between `Batch.step` calls). Both record what
the Python paths record, and turn a non-finite answer into the ControllerError line the
Python paths raise.
"""

from __future__ import annotations

import numpy as np

from planquad.errors import ControllerError, NativeUnavailable
from planquad.sim.native import CALLBACK_TYPE, NativeBatchLaw, _pointer, load

FIELDS = ("thrust", "state_rates", "signals")
MAX = 64         # user.c's PLANQUAD_USER_MAX


def _set_user(module, target, law, keep: dict) -> None:
    """Fill a planquad_user struct from a CompiledLaw (its constants kept alive in `keep`)."""
    keep["constants"] = law.constants
    target.fn = module.ffi.cast("planquad_user_fn", law.address())
    target.c = _pointer(module, law.constants)
    target.m, target.k = len(law.state_names), len(law.signal_names)
    target.arm = float(law.nominal.arm)
    target.failed = -1


def _padded(values) -> list[int]:
    values = [int(v) for v in values]
    return values + [0] * (MAX - len(values))


def _failure(law, user, t: float, step: int, sample: int | None = None) -> ControllerError:
    """The line planquad.controllers.python_law.PythonLaw.step raises for the same answer."""
    where = f"controller {law.name} at t = {t:.4f} s (step {step})"
    if user.failed_field == len(FIELDS):      # its kernel raised: numba's entry caught it
        return ControllerError(f"{where}: its compiled kernel raised an exception (compiled code does "
                               f"not say which: call the controller once from Python at that state to "
                               f"see it)")
    field = FIELDS[user.failed_field]
    return ControllerError(f"{where}: returned a non-finite {field} ({float(user.failed_value)} at "
                           f"[{0 if sample is None else sample}, {user.failed_index}]); a command must "
                           f"be a finite number")


def _refuse_motors(plant) -> None:
    """Motors with a speed have no native twin for a user's compiled controller yet: its runs take
    the Python engines (NativeUnavailable makes them fall back)."""
    if getattr(plant, "motor", None) is not None:
        raise NativeUnavailable("a compiled controller's native path does not drive motors "
                                "(plant.actuator.model: motor) yet; it runs in Python")


class UserCallback:
    """The continuous engine's callback for a CompiledLaw: same tables in, same records out as
    StageCallback with the law in Python. Holds every array whose address C keeps."""

    kind = "native"

    def __init__(self, plant, law, capacity: int):
        _refuse_motors(plant)
        self.module = load()
        self.law, self.keep = law, {}
        ffi, ctx = self.module.ffi, self.module.lib.planquad_user_ctx
        _set_user(self.module, ctx.user, law, self.keep)
        self.x, self.u = np.zeros((capacity, 6)), np.zeros((capacity, 2))
        self.cmd, self.act = np.zeros((capacity, 2)), np.zeros((capacity, 2))
        self.signals = np.zeros((capacity, len(law.signal_names)))
        self.keep["signals"] = self.signals if self.signals.size else np.zeros(1)   # a valid pointer
        self.states = np.zeros((capacity, len(law.state_names)))          # recorded as StageCallback's
        self.keep["states"] = self.states if self.states.size else np.zeros(1)
        ctx.state_index = [int(i) for i in plant.index.state]
        ctx.actuator = [int(i) for i in plant.index.actuators]
        ctx.act_index = [int(i) for i in plant.rotor_act_index()] if plant.lagged else [-1, -1]
        ctx.state_act = _padded(plant.controller_act_index())
        ctx.state_actuator = _padded(plant.index.controller)
        ctx.body = int(plant.model.body("vehicle").id)
        ctx.capacity = capacity
        for field in ("x", "u", "cmd", "act"):
            setattr(ctx, f"rec_{field}", _pointer(self.module, getattr(self, field)))
        ctx.rec_signals = _pointer(self.module, self.keep["signals"])
        ctx.rec_states = _pointer(self.module, self.keep["states"])
        ctx.out_of_range = 0
        ctx.noise = ctx.force = ctx.force_end = ffi.NULL
        ctx.previous = -2
        address = int(ffi.cast("uintptr_t", ffi.addressof(self.module.lib, "planquad_user_control")))
        self.function = CALLBACK_TYPE(address)

    def load(self, table, *, noise=None, force=None, force_end=None, air=None) -> None:
        """The block's tables (see planquad.sim.continuous.StageCallback.load). A run with
        aerodynamics takes the Python callback (make_callback), so `air` is always None here."""
        assert air is None, "a compiled controller's native callback has no aerodynamics"
        ctx, module = self.module.lib.planquad_user_ctx, self.module
        self.table = table
        arrays = {"t": table.t, "flat": table.flat, "x_ref": table.x_ref, "u_ff": table.u_ff,
                  "noise": noise, "force": force, "force_end": force_end}
        for name, array in arrays.items():
            if array is None:
                setattr(ctx, name, module.ffi.NULL)
                continue
            self.keep[name] = np.ascontiguousarray(array, dtype=np.float64)
            setattr(ctx, name, _pointer(module, self.keep[name]))
        ctx.t0, ctx.inv_dt, ctx.n = table.t0, 1.0 / table.dt, len(table.t)
        ctx.previous = -2
        self.first_step = round(table.t0 / (2 * table.dt))

    @property
    def out_of_range(self) -> int:
        return int(self.module.lib.planquad_user_ctx.out_of_range)

    def failure(self) -> tuple[int, ControllerError] | None:
        """(grid point of the stage, the error) where the kernel returned a non-finite value."""
        user = self.module.lib.planquad_user_ctx.user
        if user.failed < 0:
            return None
        j = int(user.failed)
        return j, _failure(self.law, user, float(self.table.t[j]), self.first_step + (j >> 1))


class UserBatchLaw(NativeBatchLaw):
    """The sampled engine's per-step work for a CompiledLaw, in C: the kernel for every sample,
    the commands, the records, the verdicts and the metrics (NativeBatchLaw's, shared)."""

    def __init__(self, batch, plants, law):
        _refuse_motors(plants[0])
        self.module = load()
        self.user_ctx = self.module.ffi.new("planquad_user_batch *")
        self.law = law
        super().__init__(batch, plants, law)
        c = self.user_ctx
        _set_user(self.module, c.user, law, self.keep)
        first, act, ctrl = plants[0], self._column(batch, "act"), self._column(batch, "ctrl")
        c.state_col = _padded(act + int(a) for a in first.controller_act_index())
        c.state_ctrl_col = _padded(ctrl + int(a) for a in first.index.controller)
        m, k = len(law.state_names), len(law.signal_names)
        c.out = self._pointer("out", np.zeros((self.S, 2 + m + k)))
        c.noise = self.module.ffi.NULL

    def _set_law(self, c, law) -> None:
        """No built-in law's constants: the kernel has its own."""

    def _context(self):
        """The built-in law's context is this one's `base`: NativeBatchLaw fills it in place."""
        return self.module.ffi.addressof(self.user_ctx, "base")

    def load_user(self, *, table, noise, signals, states=None) -> None:
        """The block's reference (t, flat, x_ref, u_ff on the step grid), the noise (n, 6, S)
        or None, and the signal records (n, S, k) and state records (n, S, m), or None (no
        records)."""
        c, module = self.user_ctx, self.module
        for name in ("t", "flat", "x_ref", "u_ff"):
            setattr(c, name, self._pointer(f"user_{name}", np.ascontiguousarray(getattr(table, name))))
        c.noise = module.ffi.NULL if noise is None else self._pointer("noise", np.ascontiguousarray(noise))
        if signals is not None:
            c.rec_signals = self._pointer("rec_signals", signals)
        if states is not None:
            c.rec_states = self._pointer("rec_states", states)
        self.table = table

    def step(self, k: int) -> None:
        if not self.module.lib.planquad_user_batch_step(self.user_ctx, k):
            raise self.failure(k)

    def failure(self, k: int) -> Exception:
        """The error of a step k that returned 0 (a non-finite answer), as step(k) raises it."""
        user = self.user_ctx.user
        return _failure(self.law, user, float(self.table.t[k]), int(self.ctx.start) + k, int(user.failed))
