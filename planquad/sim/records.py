"""What an engine hands on for each block of physics steps: the one list of step fields.

The log format (planquad.logs, docs/log-format.md) writes these fields per step;
the engines fill them; the metrics read them.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np

# name: (per-step shape, meaning and units). The one list of step fields: the
# dataclass validation, the JSON Schema, the writer and the reader all use it.
STEP_FIELDS: dict[str, tuple[tuple[int, ...], str]] = {
    "t": ((), "time at the step's start, s"),
    "x": ((6,), "plant state [X m, Xdot m/s, Z m, Zdot m/s, theta rad, thetadot rad/s]"),
    "x_ref": ((6,), "reference state, same layout as x"),
    "flat_X": ((5,), "X_d and its derivatives 0..4, m/s^k"),
    "flat_Z": ((5,), "Z_d and its derivatives 0..4, m/s^k"),
    "u_ff": ((2,), "feedforward [F_z N, M_y N m]"),
    "u": ((2,), "the law's total input [F_z N, M_y N m]"),
    "thrust_cmd": ((2,), "rotor thrusts [F1, F2] sent to MuJoCo, N"),
    "thrust": ((2,), "rotor thrusts [F1, F2] the actuators apply, N"),
    "saturated": ((2,), "1 where a rotor's command was outside its thrust range (clamped), else 0"),
    "kappa_plus": ((), "eq. (40)'s certified perturbation gain of the frozen-time design, 1/s "
                       "(null for other controllers)"),
}

# A user's controller's own columns, named by the controller (its `signals`, its `states`):
# (n, k) arrays or None, each on a topic of its own in the log.
EXTRA_FIELDS = ("signals", "states", "aero", "motor")   # aero: planquad.sim.aero.RECORD_NAMES; motor: Motor.log_names


def logged_states(law) -> tuple[str, ...]:
    """The names of the states a law's runs record per step: a user's controller's own
    (PythonLaw.logged_states); () for the built-in law, whose states its native twin keeps."""
    return tuple(getattr(law, "logged_states", ()))


@dataclasses.dataclass(frozen=True)
class StepBlock:
    """Consecutive physics steps; every value is at the step's start time.

    Shapes: t (n,); x, x_ref (n, 6); flat_X, flat_Z (n, 5); u_ff, u, thrust_cmd,
    thrust (n, 2). Fields are converted to float64 arrays (no copy if already).
    signals (n, k): a user's controller's own logged values (its `signals`), or None.
    states (n, m): a user's controller's own states (its `states`, integrated by MuJoCo) at
    each step's start, or None.
    motor (n, k): with motors, their columns at each step's start (Motor.log_names: speeds,
    speed commands, reaction torques, and a battery's voltage, charge and current), or None.
    """

    t: np.ndarray
    x: np.ndarray
    x_ref: np.ndarray
    flat_X: np.ndarray
    flat_Z: np.ndarray
    u_ff: np.ndarray
    u: np.ndarray
    thrust_cmd: np.ndarray
    thrust: np.ndarray
    saturated: np.ndarray
    kappa_plus: np.ndarray
    signals: np.ndarray | None = None
    states: np.ndarray | None = None
    aero: np.ndarray | None = None      # (n, 10) the aerodynamics' record (planquad.sim.aero.RECORD_NAMES)
    motor: np.ndarray | None = None     # (n, k) with motors with a speed (planquad.vehicle.motor)

    def __post_init__(self):
        n = len(self.t) if np.ndim(self.t) == 1 else "n"
        for name, (shape, _) in STEP_FIELDS.items():
            value = np.asarray(getattr(self, name), dtype=np.float64)
            if value.shape != (n, *shape):
                raise ValueError(
                    f"StepBlock.{name}: expected shape {(n, *shape)} (n = len(t)), "
                    f"got {value.shape}"
                )
            object.__setattr__(self, name, value)
        for name in EXTRA_FIELDS:
            value = getattr(self, name)
            if value is None:
                continue
            value = np.asarray(value, dtype=np.float64)
            if value.ndim != 2 or len(value) != len(self.t):
                raise ValueError(f"StepBlock.{name}: expected shape (n, k) with n = {len(self.t)}, "
                                 f"got {value.shape}")
            object.__setattr__(self, name, value)

    def __len__(self) -> int:
        return len(self.t)

    @classmethod
    def concat(cls, blocks: Sequence[StepBlock]) -> StepBlock:
        """The blocks' steps one after the other; at least one block."""
        if not blocks:
            raise ValueError("StepBlock.concat: expected at least one block, got none")
        extra = {name: None if any(getattr(b, name) is None for b in blocks)
                 else np.concatenate([getattr(b, name) for b in blocks]) for name in EXTRA_FIELDS}
        return cls(**{f: np.concatenate([getattr(b, f) for b in blocks]) for f in STEP_FIELDS}, **extra)

    def head(self, k: int) -> StepBlock:
        """The first k steps (views, not copies)."""
        return self.slice(0, k)

    def slice(self, start: int, stop: int) -> StepBlock:
        """Steps start..stop-1 (views, not copies)."""
        return StepBlock(**{f: getattr(self, f)[start:stop] for f in STEP_FIELDS},
                         **{name: None if getattr(self, name) is None else getattr(self, name)[start:stop]
                            for name in EXTRA_FIELDS})
