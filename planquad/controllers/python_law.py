"""A user's controller (planquad.controllers.protocol) on the engines' side of the seam.

`PythonLaw` gives an object of the Controller protocol what the engines ask of a
law (the interface `TrackingLaw` also has): its own states and signals by name,
their initial values and the initial command, tables of the reference per block,
and `step`, one evaluation for S plants. It checks what the controller returns
and turns every failure into one ControllerError line that names the controller,
the time and the step.
"""

from __future__ import annotations

import collections.abc
import hashlib
import inspect
import re

import numpy as np
import orjson

from planquad.controllers.protocol import Command, Reference
from planquad.controllers.tracking import LawTable
from planquad.errors import ControllerError, Interrupted
from planquad.printable import printable
from planquad.reference.inversion import reference_from_flat
from planquad.vehicle.mixer import input_from_thrust
from planquad.vehicle.params import Vehicle


def identity(controller, factory: str | None = None, *, as_object: bool = False) -> dict:
    """What a log records of a controller: its factory ("module:qualname" that builds it),
    its class, its parameters and the SHA-256 of its class's source file; as_object (one
    given in Python that no factory rebuilds): type "object", no factory, and the SHA-256 of
    its class's own source (inspect.getsource) too."""
    cls = type(controller)
    try:
        source = inspect.getsourcefile(cls)
        with open(source, "rb") as f:
            digest = hashlib.sha256(f.read()).hexdigest()
    except (TypeError, OSError):       # a class defined in a notebook or at the prompt
        source, digest = None, None
    params = getattr(controller, "params", {}) or {}
    if not isinstance(params, collections.abc.Mapping):
        raise ControllerError(f"controller {cls.__module__}:{cls.__qualname__}: its params are a "
                              f"{type(params).__name__}, expected a dict of its parameters")
    if as_object:
        try:
            own = hashlib.sha256(inspect.getsource(cls).encode("utf-8")).hexdigest()
        except (TypeError, OSError):
            own = None
        return {"type": "object", "factory": None, "class": f"{cls.__module__}:{cls.__qualname__}",
                "params": dict(params), "source_sha256": digest, "class_sha256": own}
    return {"type": "python", "factory": factory or f"{cls.__module__}:{cls.__qualname__}",
            "class": f"{cls.__module__}:{cls.__qualname__}", "params": dict(params),
            "source_sha256": digest}


class PythonLaw:
    """A Controller flown by the engines: Python paths only (no native twin)."""

    native = False

    def __init__(self, controller, trajectory, nominal: Vehicle, *, name: str | None = None,
                 factory: str | None = None, as_object: bool = False):
        if not callable(controller):
            raise ControllerError(f"controller {name or type(controller).__name__}: expected a callable "
                                  f"controller(t, x, z, reference), got {type(controller).__name__}")
        self.controller, self.trajectory, self.nominal = controller, trajectory, nominal
        self.identity = identity(controller, factory, as_object=as_object)
        self.name = name or self.identity["factory"] or self.identity["class"]
        try:         # its log records them: JSON, or one line now rather than a log that cannot be finished
            orjson.dumps(self.identity["params"])
        except (TypeError, orjson.JSONEncodeError) as error:
            raise ControllerError(f"controller {printable(self.name, 80)}: its params are not JSON the log "
                                  f"can record ({printable(str(error), 80)}); expected numbers (integers "
                                  f"within 64 bits), UTF-8 strings, true/false and lists of them") from None
        self.state_names = _names(controller, "states", self.name)
        self.signal_names = _names(controller, "signals", self.name)
        self.logged_states = self.state_names     # recorded per step (RunResult, the log's topic)
        self.gains = None
        self.adaptation = None

    def __repr__(self) -> str:
        return f"PythonLaw({self.name})"

    def initial_states(self, x0: np.ndarray) -> np.ndarray:
        """z(0) from the controller's `initial_states(x0)` (zeros if it has none). Shape (m,)."""
        m = len(self.state_names)
        initial = getattr(self.controller, "initial_states", None)
        if initial is None:
            z0 = np.zeros(m)
        else:
            try:
                z0 = np.asarray(initial(np.asarray(x0, dtype=float)), dtype=float)
            except Interrupted:
                raise
            except BaseException as error:     # the user's code: anything it raises, SystemExit too
                raise ControllerError(f"controller {self.name}: initial_states raised "
                                      f"{type(error).__name__}: {printable(str(error))}") from None
        if z0.shape != (m,) or not np.isfinite(z0).all():
            raise ControllerError(f"controller {self.name}: initial_states returned shape {z0.shape} "
                                  f"{z0.tolist() if z0.size < 10 else ''}, expected {m} finite numbers "
                                  f"(one per name in its `states`)")
        return z0

    def tabulate(self, t0: float, dt: float, n: int, *, per_step: int = 2) -> LawTable:
        """The reference on t0 + j·dt, j = 0..n−1 (as TrackingLaw.tabulate; K is zero, κ⁺ NaN)."""
        t = (round(t0 / dt) + np.arange(n)) * dt
        flat = self.trajectory.flat(t, 4)
        x_ref, u_ff = reference_from_flat(flat, self.nominal)
        return LawTable(t0=float(t[0]), dt=dt, t=t, flat=flat, x_ref=x_ref, u_ff=u_ff,
                        K=np.zeros((n, 2, 6)), kappa=np.full(n, np.nan))

    def initial_command(self, x0: np.ndarray) -> np.ndarray:
        """The rotor commands at t = 0 for x0 (6,) and z(0): the rotor filters' steady state. (2,)."""
        table = self.tabulate(0.0, 1.0, 1)
        x = np.asarray(x0, dtype=float).reshape(6, 1)
        _, cmd, _, _ = self.step(table, 0, x, self.initial_states(x0)[:, None], step=0)
        return cmd[:, 0]

    def step(self, table: LawTable, j: int, x: np.ndarray, z: np.ndarray, *, low=None, high=None,
             noise: np.ndarray | None = None, step: int | None = None):
        """The controller at grid point j for S plants: x (6, S) true states, z (m, S) its states,
        noise (6,) or (6, S) what its sensors add (None: none). Returns (u (2, S), cmd (2, S),
        zdot (m, S), signals (k, S)); ControllerError for anything that is not a finite command."""
        t = float(table.t[j])
        seen = x if noise is None else x + np.asarray(noise).reshape(6, -1)
        reference = Reference(t=t, flat=table.flat[j], x_ref=table.x_ref[j], u_ff=table.u_ff[j])
        S = x.shape[1]
        where = f"controller {self.name} at t = {t:.4f} s" + (f" (step {step})" if step is not None else "")
        try:
            out = self.controller(t, np.ascontiguousarray(seen.T), np.ascontiguousarray(z.T), reference)
        except Interrupted:            # a signal, not the controller's failure
            raise
        except BaseException as error:     # the user's code: anything it raises (SystemExit, its own
            # KeyboardInterrupt) fails the run, one line with the place; never ends planquad as a success
            raise ControllerError(f"{where}: raised {type(error).__name__}: {printable(str(error))}") from None
        command = out if isinstance(out, Command) else Command(out)
        thrust = checked_output(command.thrust, (S, 2), "thrust", where)
        m, k = len(self.state_names), len(self.signal_names)
        zdot = (np.zeros((S, 0)) if m == 0 and command.state_rates is None
                else checked_output(command.state_rates, (S, m), "state_rates", where))
        signals = (np.zeros((S, 0)) if k == 0 and command.signals is None
                   else checked_output(command.signals, (S, k), "signals", where))
        cmd = thrust.T
        return input_from_thrust(thrust, self.nominal.arm).T, cmd, zdot.T, signals.T


def checked_output(value, shape: tuple[int, int], what: str, where: str) -> np.ndarray:
    """A controller's thrust (S, 2), state_rates (S, m) or signals (S, k) as floats, or one
    ControllerError line. The one shape rule, for every engine and every S: one row per
    vehicle, exactly `shape` (a (2,) thrust is refused for S = 1 too, so that a law that flies
    alone also sweeps)."""
    if value is None:
        raise ControllerError(f"{where}: returned no {what}, expected an array of shape {shape}")
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ControllerError(f"{where}: returned {what} {type(value).__name__}, expected numbers of "
                              f"shape {shape}") from None
    if array.shape != shape:
        hint = (f" (one row per vehicle: x is ({shape[0]}, 6), so return ({shape[0]}, {shape[1]}), e.g. "
                f"np.stack([a, b], axis=1) of per-vehicle columns, or value[None] for one vehicle)"
                if array.ndim == 1 and array.size == shape[1] else "")
        raise ControllerError(f"{where}: returned {what} of shape {array.shape}, expected {shape}{hint}")
    bad = ~np.isfinite(array)
    if bad.any():
        i, c = np.argwhere(bad)[0]
        raise ControllerError(f"{where}: returned a non-finite {what} ({array[i, c]} at [{i}, {c}]); "
                              f"a command must be a finite number")
    return array


MAX_NAMES = 64            # signals (or states) a controller may name: a log's step records stay small
NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]{0,63}")
RESERVED = ("t",)         # the time field of every signals record


def _names(controller, attribute: str, who: str) -> tuple[str, ...]:
    """A controller's `states` or `signals`: at most MAX_NAMES distinct identifier-like names
    (letters, digits, _; not `t`), each a field of a JSON record of its log. Else one
    ControllerError before anything is flown (a quote or an escape would make the log unreadable)."""
    names = getattr(controller, attribute, ()) or ()
    where = f"controller {printable(who, 80)}: {attribute}"
    if isinstance(names, (str, bytes)) or not hasattr(names, "__iter__"):
        raise ControllerError(f"{where}: expected a tuple of names, got {printable(names, 60)}")
    names = tuple(names)
    if len(names) > MAX_NAMES:
        raise ControllerError(f"{where}: {len(names)} names, expected at most {MAX_NAMES}")
    for name in names:
        if not (isinstance(name, str) and NAME.fullmatch(name)) or name in RESERVED:
            raise ControllerError(f"{where}: {printable(repr(name), 60)} is not a name; expected letters, digits "
                                  f"and _ (not starting with a digit, at most 64, not "
                                  f"{', '.join(RESERVED)})")
    repeated = [name for name in names if names.count(name) > 1]
    if repeated:
        raise ControllerError(f"{where}: {repeated[0]} named twice; expected distinct names")
    return names
