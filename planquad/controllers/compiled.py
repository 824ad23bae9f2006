"""A user's controller compiled to native code: written in Python, run without the interpreter.

A `NativeController` is a Controller (planquad.controllers.protocol) whose law is a
*kernel*: a plain Python function for one vehicle, written on scalars and small
arrays, that writes its answer into the arrays it is given:

    def kernel(t, x, z, flat, x_ref, u_ff, c, thrust, zdot, signals):
        # t float; x (6,) the state it sees; z (m,) its states; flat (2, 5); x_ref (6,);
        # u_ff (2,); c (n,) its constants  ->  thrust (2,), zdot (m,), signals (k,)

planquad compiles the kernel with numba (no fastmath: IEEE operations in the order
written, so its bits are those of the same arithmetic in numpy) behind the C signature
`planquad_user_fn` of planquad/sim/native/law.h, and the engines call it from C:
inside MuJoCo's control callback (continuous) and between `Batch.step` calls (sampled,
sweeps). Called as a Controller, from Python, it runs the same kernel (compiled where
numba is installed, else interpreted) sample by sample, so the Python engines and the
native ones compute the same bits. `CompiledLaw` is the engines' side of it.
"""

from __future__ import annotations

import functools
import importlib.util
import inspect
import os

import numpy as np

from planquad.controllers.protocol import Command
from planquad.controllers.python_law import PythonLaw
from planquad.errors import ControllerError, NativeUnavailable
from planquad.printable import printable

MAX_STATES = 64      # user.c's buffers (and planquad.controllers.python_law.MAX_NAMES)


class NativeController:
    """Base class of a compiled controller: set `kernel` (a function, see the module's
    docstring) on the class and `constants` (a 1-D sequence of floats: gains, the nominal
    model, ...) on the instance; `states`, `signals`, `params` and `initial_states(x0)` as
    for any Controller."""

    kernel = None
    constants: np.ndarray = np.zeros(0)
    states: tuple = ()
    signals: tuple = ()

    def __call__(self, t, x, z, reference):
        """The kernel for each of the S samples: x (S, 6), z (S, m) -> Command((S, 2), (S, m), (S, k))."""
        run = kernel_function(type(self).kernel)
        c = constants_of(self)
        S, m, k = x.shape[0], len(self.states), len(self.signals)
        out = np.zeros((S, 2 + m + k))       # one row a sample: thrust, rates, signals
        x = np.ascontiguousarray(x, dtype=np.float64)
        z = np.ascontiguousarray(z, dtype=np.float64).reshape(S, m)
        flat, x_ref, u_ff = (np.ascontiguousarray(a, dtype=np.float64) for a in
                             (reference.flat, reference.x_ref, reference.u_ff))
        for i in range(S):
            run(float(t), x[i], z[i], flat, x_ref, u_ff, c, out[i, :2], out[i, 2:2 + m], out[i, 2 + m:])
        return Command(out[:, :2], out[:, 2:2 + m] if m else None, out[:, 2 + m:] if k else None)


def is_compiled(controller) -> bool:
    """Whether `controller` is a NativeController (with a kernel)."""
    return isinstance(controller, NativeController) and type(controller).kernel is not None


def constants_of(controller) -> np.ndarray:
    """The controller's constants as the kernel gets them: C-contiguous float64. Shape (n,)."""
    c = np.ascontiguousarray(np.asarray(controller.constants, dtype=np.float64).ravel())
    return c if c.size else np.zeros(1)        # never an empty buffer: C gets a valid pointer


def numba_available() -> bool:
    """Whether numba can be imported (without importing it: it takes half a second)."""
    return importlib.util.find_spec("numba") is not None


def _python_function(kernel):
    """The plain function behind a kernel (a numba dispatcher's py_func, or itself)."""
    return getattr(kernel, "py_func", kernel)


@functools.cache
def _jitted(function):
    import numba

    # Cached on disk beside a kernel's file (a kernel typed at the prompt has none to cache to).
    # error_model="numpy": 1/0 is inf (then refused by the engines), not an exception C cannot raise.
    try:
        cache = os.path.isfile(inspect.getsourcefile(function) or "")
    except TypeError:
        cache = False
    return numba.njit(function, cache=cache, error_model="numpy", fastmath=False)


def kernel_function(kernel):
    """What runs the kernel from Python: numba's compiled dispatcher, else the function itself."""
    function = _python_function(kernel)
    return _jitted(function) if numba_available() else function


@functools.cache
def _cfunc(function, m: int, k: int, n: int):
    """The kernel behind law.h's planquad_user_fn, for m states, k signals, n constants."""
    import numba
    from numba import carray, types

    inner = _jitted(function)
    pointer = types.CPointer(types.float64)
    signature = types.int32(types.float64, *(pointer,) * 9)

    def entry(t, x, z, flat, x_ref, u_ff, c, thrust, zdot, signals):
        # An exception cannot cross into C: caught here, it is 1, which the engines turn into
        # the run's failure (else numba prints it and C would fly what the kernel left behind).
        try:
            inner(t, carray(x, 6), carray(z, m), carray(flat, (2, 5)), carray(x_ref, 6), carray(u_ff, 2),
                  carray(c, n), carray(thrust, 2), carray(zdot, m), carray(signals, k))
        except Exception:
            return 1
        return 0

    return numba.cfunc(signature, error_model="numpy", fastmath=False)(entry)


class CompiledLaw(PythonLaw):
    """A NativeController flown by the engines: their native paths call its kernel from C
    (`address`), their Python paths call the controller (the same kernel, from Python)."""

    def __init__(self, controller, trajectory, nominal, *, name=None, factory=None, as_object=False):
        super().__init__(controller, trajectory, nominal, name=name, factory=factory, as_object=as_object)
        for what, names in (("states", self.state_names), ("signals", self.signal_names)):
            if len(names) > MAX_STATES:
                raise ControllerError(f"controller {self.name}: {len(names)} {what}, a compiled controller "
                                      f"has at most {MAX_STATES}")
        self.constants = constants_of(controller)
        if not np.isfinite(self.constants).all():
            raise ControllerError(f"controller {self.name}: its constants are not all finite "
                                  f"({printable(self.constants.tolist(), 80)})")
        self.identity = {**self.identity, "compiled": "numba"}
        self.native = numba_available()
        # What the engines say where the native path is asked for and cannot be had.
        self.not_native_because = "numba is not installed (pip install 'planquad[native]')"
        self._function = _python_function(type(controller).kernel)

    def __repr__(self) -> str:
        return f"CompiledLaw({self.name})"

    def address(self) -> int:
        """The C address of the compiled kernel (planquad_user_fn). NativeUnavailable without
        numba; ControllerError (one line) when numba cannot compile it."""
        if not numba_available():
            raise NativeUnavailable("numba is not installed (pip install 'planquad[native]')")
        try:
            compiled = _cfunc(self._function, len(self.state_names), len(self.signal_names),
                              len(self.constants))
        except Exception as error:      # numba's TypingError and friends: the user's kernel
            first = str(error).strip().splitlines()
            raise ControllerError(f"controller {self.name}: numba cannot compile its kernel "
                                  f"{self._function.__qualname__}: {printable(first[0] if first else '', 200)} "
                                  f"(run it once from Python to find the line; planquad.NativeController "
                                  f"in docs/api.md lists what a kernel may use)") from None
        return compiled.address
