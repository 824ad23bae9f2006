"""Frozen parameter records of the vehicle: its rigid body and its rotors.

Each validates itself on construction, so that no later module has to ask
whether a mass is positive.
"""

from __future__ import annotations

import dataclasses
import math


def check_positive(owner: str, **values: float) -> None:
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
        check_positive("vehicle", mass=self.mass, gravity=self.gravity,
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
        check_positive("actuator", gain=self.gain)
        if self.time_constant is not None:
            check_positive("actuator", time_constant=self.time_constant)
        if self.thrust_max is not None:
            check_positive("actuator", thrust_max=self.thrust_max)
            if not 0 <= self.thrust_min < self.thrust_max:
                raise ValueError(f"actuator.thrust_min: expected 0 <= thrust_min < thrust_max "
                                 f"= {self.thrust_max}, got {self.thrust_min!r}")

    @property
    def lagged(self) -> bool:
        return self.time_constant is not None

    @property
    def limited(self) -> bool:
        return self.thrust_max is not None
