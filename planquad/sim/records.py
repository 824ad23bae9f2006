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


@dataclasses.dataclass(frozen=True)
class StepBlock:
    """Consecutive physics steps; every value is at the step's start time.

    Shapes: t (n,); x, x_ref (n, 6); flat_X, flat_Z (n, 5); u_ff, u, thrust_cmd,
    thrust (n, 2). Fields are converted to float64 arrays (no copy if already).
    signals (n, k): a user's controller's own logged values (its `signals`), or None.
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
        if self.signals is not None:
            signals = np.asarray(self.signals, dtype=np.float64)
            if signals.ndim != 2 or len(signals) != len(self.t):
                raise ValueError(f"StepBlock.signals: expected shape (n, k) with n = {len(self.t)}, "
                                 f"got {signals.shape}")
            object.__setattr__(self, "signals", signals)

    def __len__(self) -> int:
        return len(self.t)

    @classmethod
    def concat(cls, blocks: Sequence[StepBlock]) -> StepBlock:
        """The blocks' steps one after the other; at least one block."""
        if not blocks:
            raise ValueError("StepBlock.concat: expected at least one block, got none")
        signals = (None if any(b.signals is None for b in blocks)
                   else np.concatenate([b.signals for b in blocks]))
        return cls(**{f: np.concatenate([getattr(b, f) for b in blocks]) for f in STEP_FIELDS},
                   signals=signals)

    def head(self, k: int) -> StepBlock:
        """The first k steps (views, not copies)."""
        return self.slice(0, k)

    def slice(self, start: int, stop: int) -> StepBlock:
        """Steps start..stop-1 (views, not copies)."""
        return StepBlock(**{f: getattr(self, f)[start:stop] for f in STEP_FIELDS},
                         signals=None if self.signals is None else self.signals[start:stop])
