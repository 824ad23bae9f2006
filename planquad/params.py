"""Frozen parameter records: the vehicle, its actuators, the LQR weights.

Each validates itself on construction, so that no later module has to ask
whether a mass is positive or a weight matrix has the right size.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np


def _check_positive(owner: str, **values: float) -> None:
    for name, value in values.items():
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
            raise ValueError(f"{owner}.{name}: expected a finite number > 0, got {value!r}")


@dataclasses.dataclass(frozen=True)
class Vehicle:
    """Rigid-body parameters of eq. (3): mass m, gravity g, inertia J_y, arm l (SI)."""

    mass: float
    gravity: float
    inertia: float
    arm: float

    def __post_init__(self):
        _check_positive("vehicle", mass=self.mass, gravity=self.gravity,
                        inertia=self.inertia, arm=self.arm)


@dataclasses.dataclass(frozen=True)
class Actuator:
    """The rotors: lag G_a(s) = gain / (time_constant s + 1) and thrust limits (N).

    time_constant None: no lag (the thrust follows the command, times gain).
    thrust_max None: no limit; otherwise commands are clamped to [thrust_min, thrust_max]
    (MuJoCo's ctrlrange), as real rotors saturate.
    """

    time_constant: float | None = None
    gain: float = 1.0
    thrust_min: float = 0.0
    thrust_max: float | None = None

    def __post_init__(self):
        _check_positive("actuator", gain=self.gain)
        if self.time_constant is not None:
            _check_positive("actuator", time_constant=self.time_constant)
        if self.thrust_max is not None:
            _check_positive("actuator", thrust_max=self.thrust_max)
            if not 0 <= self.thrust_min < self.thrust_max:
                raise ValueError(f"actuator.thrust_min: expected 0 <= thrust_min < thrust_max "
                                 f"= {self.thrust_max}, got {self.thrust_min!r}")

    @property
    def lagged(self) -> bool:
        return self.time_constant is not None

    @property
    def limited(self) -> bool:
        return self.thrust_max is not None


@dataclasses.dataclass(frozen=True)
class LqrWeights:
    """Diagonal LQR weights: Q on the state error (6,), R on the input error (2,)."""

    Q: tuple[float, ...]
    R: tuple[float, ...]

    def __post_init__(self):
        if len(self.Q) != 6 or len(self.R) != 2:
            raise ValueError(f"lqr weights: expected Q of 6 and R of 2 entries, "
                             f"got {len(self.Q)} and {len(self.R)}")
        if not all(math.isfinite(q) and q >= 0 for q in self.Q):
            raise ValueError(f"lqr.Q: expected finite entries >= 0, got {self.Q}")
        if not all(math.isfinite(r) and r > 0 for r in self.R):
            raise ValueError(f"lqr.R: expected finite entries > 0, got {self.R}")

    @property
    def Q_matrix(self) -> np.ndarray:
        """Shape (6, 6)."""
        return np.diag(np.asarray(self.Q, dtype=float))

    @property
    def R_matrix(self) -> np.ndarray:
        """Shape (2, 2)."""
        return np.diag(np.asarray(self.R, dtype=float))
