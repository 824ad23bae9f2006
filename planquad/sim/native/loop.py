"""The C loop over physics steps (loop.c): a block's steps without returning to Python.

SampledLoop's native path otherwise makes two Python calls a physics step: the per-step work in
C (NativeBatchLaw.step and its kin) and mujoco.batch.Batch.step. `NativeLoop.run(k0, k1)` makes
one call for the steps k0 .. k1 − 1 of a block: per step the same per-step work, then every
sample's mj_step as Batch.step takes it (tested bit for bit against it, states and warnings): the
sample's mjSTATE_INTEGRATION row of `batch.state` and its warnings into an mjData, mj_step with
the sample's own model (the batch's caller models), the row and the warnings back. Batch.step
does nothing else a step that its state rows hold (no forward stages after the step: its default
stage is mjSTAGE_NONE; the engines bind no derived field).

MuJoCo's functions are resolved from the libmujoco that the mujoco module has loaded (ctypes on
that file: the same library, not a second copy), and the models' and datas' addresses are the
Python objects' (`_address`). Threads: for S > 1, the samples are handed out in chunks to `nthread`
threads (one mjData each, of the first model, as a Batch's threads have) where each gets at
least `per_thread` samples. For the built-in law and the flight computer a chunk does its
samples' per-step work with their mj_steps (loop.c's law_steps, flight_steps: one barrier a step;
the flight computer's shared schedule once between them, on the caller's thread); for a compiled
controller, the gym, or under PLANQUAD_LOOP_FUSE=0 (`fuse`), the per-step work runs on the
caller's thread before the threads' mj_steps (the flight computer's then splits itself,
planquad.sim.native.flight.set_threads). Each sample's work is its own: the same bits either way.

SampledLoop keeps its per-step path where the per-step work runs in Python (a Python law, the
flight computer's Python loop), with loop=False, and under PLANQUAD_STEP_LOOP=python (for
comparisons); `not_loop_because` says which. MuJoCo raising an error inside mj_step (mju_error:
a user's model_file whose stack overflows) is caught in C by a thread-local log handler (MuJoCo's
_mjPRIVATE_setTlsLogHandler, as mujoco.batch does) and raised as one PhysicsError line
(`error`); MuJoCo's global handler would print it and exit the process.
"""

from __future__ import annotations

import ctypes
import functools
import os
import pathlib
import sys

import mujoco
import numpy as np

from planquad.errors import NativeUnavailable

# The per-step work planquad_loop_run calls for each (the gym's env step has its own, loop.c)
KINDS = {"NativeBatchLaw": 0, "FlightBatchLaw": 1, "HeldFlightBatchLaw": 1, "UserBatchLaw": 2, "GymFlight": 3}
PER_THREAD = 16     # samples a thread must have before a step is split (one barrier a step)


@functools.cache
def mujoco_functions() -> dict[str, int]:
    """mj_step, mj_setState and mj_getState's addresses in the libmujoco the mujoco module loaded."""
    path = _loaded_library()
    try:
        library = ctypes.CDLL(str(path))
    except OSError as error:
        raise NativeUnavailable(f"cannot open MuJoCo's library {path}: {error}") from None
    functions = {name: ctypes.cast(getattr(library, name), ctypes.c_void_p).value
                 for name in ("mj_step", "mj_setState", "mj_getState", "mj_resetData", "mju_message")}
    # The thread-local log handler that catches an mju_error inside mj_step (loop.c): MuJoCo's
    # private entry, as its Python module and mujoco.batch use it. Missing (another MuJoCo): NULL,
    # and such an error then ends the process as MuJoCo's global handler does.
    handler = getattr(library, "_mjPRIVATE_setTlsLogHandler", None)
    functions["set_log_handler"] = None if handler is None else ctypes.cast(handler, ctypes.c_void_p).value
    return functions


def _loaded_library() -> pathlib.Path:
    """The libmujoco file this process has mapped (Linux), else the one in the mujoco package."""
    folder = pathlib.Path(mujoco.__file__).resolve().parent
    if sys.platform.startswith("linux"):
        try:
            with open("/proc/self/maps") as maps:
                for line in maps:
                    path = line.split(maxsplit=5)[-1].strip()
                    if os.path.basename(path).startswith("libmujoco.so"):
                        return pathlib.Path(path)
        except OSError:
            pass
    names = ("libmujoco.so*", "libmujoco*.dylib", "mujoco.dll")
    found = [p for pattern in names for p in sorted(folder.glob(pattern))]
    if not found:
        raise NativeUnavailable(f"no MuJoCo library beside {folder}")
    return found[0]


def not_loop_because(native) -> str | None:
    """Why SampledLoop steps `native` (its C per-step work, or None) one Python call a step."""
    if native is None:
        return "the per-step work runs in Python"
    if type(native).__name__ not in KINDS:
        return f"{type(native).__name__} has no C loop"
    if os.environ.get("PLANQUAD_STEP_LOOP") == "python":
        return "PLANQUAD_STEP_LOOP=python"
    return None


class NativeLoop:
    """The loop over a batch's samples for one native per-step object (NativeBatchLaw, FlightBatchLaw
    or UserBatchLaw, already built on the batch)."""

    def __init__(self, batch, plants, native, *, nthread: int = 1, per_thread: int = PER_THREAD, ctx=None,
                 fuse: bool | None = None):
        """ctx: the planquad_loop to fill (planquad.gym.native's embeds one), else a new one. fuse:
        the per-sample work in the threads' chunks (None: unless PLANQUAD_LOOP_FUSE=0)."""
        module = native.module
        ffi = module.ffi
        self.module, self.native = module, native
        functions = mujoco_functions()
        c = self.ctx = ffi.new("planquad_loop *") if ctx is None else ctx
        c.live = ffi.NULL
        for name, address in functions.items():
            setattr(c, name, ffi.NULL if address is None else ffi.cast("void *", address))
        c.error_sample = c.error_step = -1
        c.spec = int(mujoco.mjtState.mjSTATE_INTEGRATION)
        state, warning = batch.state, batch.warning
        assert state.flags.c_contiguous and warning.flags.c_contiguous and warning.dtype == np.int32
        self.S, nstate = state.shape
        if nstate != mujoco.mj_stateSize(plants[0].model, mujoco.mjtState.mjSTATE_INTEGRATION):
            raise NativeUnavailable("the batch's state rows are not mjSTATE_INTEGRATION")
        c.S, c.nstate = self.S, nstate
        c.state = ffi.cast("double *", state.ctypes.data)
        c.warning = ffi.cast("int *", warning.ctypes.data)
        c.nwarn = warning.shape[1]
        self.models = [p.model for p in plants]            # kept alive with their addresses
        self.model_addresses = ffi.new("void *[]", [ffi.cast("void *", m._address) for m in self.models])
        c.model = ffi.cast("const void **", self.model_addresses)
        self.keep = (state, warning)
        self.set_threads(nthread, per_thread=per_thread)
        c.fuse = int(os.environ.get("PLANQUAD_LOOP_FUSE") != "0" if fuse is None else fuse)
        kind = type(native).__name__
        c.kind = KINDS[kind]
        context = {0: native.ctx, 1: getattr(native, "flight", None), 2: getattr(native, "user_ctx", None)}.get(c.kind)
        c.law = ffi.NULL if context is None else ffi.cast("void *", context)     # the gym: its own step
        self._run = module.lib.planquad_loop_run

    def set_model(self, i: int, model) -> None:
        """Sample i runs on model from its next step (as after Batch.set_models)."""
        self.models[i] = model
        self.model_addresses[i] = self.module.ffi.cast("void *", model._address)

    def set_threads(self, nthread: int, *, per_thread: int = PER_THREAD) -> None:
        """nthread threads for the mj_steps (each an mjData of the first model), where each gets
        at least per_thread samples."""
        ffi, c = self.module.ffi, self.ctx
        n = max(1, min(16, int(nthread)))
        self.datas = [mujoco.MjData(self.models[0]) for _ in range(n)]
        self.data_addresses = ffi.new("void *[]", [ffi.cast("void *", d._address) for d in self.datas])
        c.data = ffi.cast("void **", self.data_addresses)
        c.nthread, c.per_thread = n, max(1, int(per_thread))

    def run(self, k0: int, k1: int) -> int:
        """Steps k0 .. k1 − 1 of the block: k1, or the step k whose per-step work failed (nothing
        of it applied; the native object's failure(k) is the error its step(k) raises)."""
        return int(self._run(self.ctx, k0, k1))

    def error(self, t: float):
        """The PhysicsError of the sample whose mj_step raised in the last run (or env step), at
        time t (s) of that step; None where none raised."""
        from planquad.errors import physics_error

        c = self.ctx
        if c.error_sample < 0:
            return None
        message = self.module.ffi.string(c.error).decode("utf-8", "replace")
        return physics_error(message, t, int(c.error_sample) if self.S > 1 else None)
