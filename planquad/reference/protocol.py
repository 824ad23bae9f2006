"""The trajectory protocol: what the inversion, the gain schedule and the logs ask of a reference.

A trajectory is any object with

- `flat(t, order)`: the flat outputs and their derivatives, an array of shape
  t.shape + (2, order + 1) whose [..., 0, k] is X_d^(k)(t) and [..., 1, k] is Z_d^(k)(t),
  for order 0..MAX_ORDER (the inversion needs 4, lag compensation 5; the drag-aware
  feedforward, planquad.reference.inversion_drag, 6, and 7 with lag compensation);
- `smoothness`: how many derivatives are continuous everywhere (math.inf: analytic).

The shapes here (planquad.reference.shapes, .waypoints) implement it; so can a user's,
given in Python (`scenario.replace(trajectory=obj)`, `planquad.fly(s, trajectory=obj)`: no
`__eq__` needed, planquad.scenario.objects) or named by a factory in a file.
"""

from __future__ import annotations

import math
from typing import Protocol, runtime_checkable

import numpy as np

MAX_ORDER = 7


@runtime_checkable
class Trajectory(Protocol):
    """A reference of the flat outputs X_d(t), Z_d(t)."""

    smoothness: float

    def flat(self, t, order: int = 4) -> np.ndarray:
        """Derivatives 0..order at times t. Shape np.shape(t) + (2, order + 1)."""
        ...


def check_order(order: int) -> None:
    """Refuse a derivative order outside 0..MAX_ORDER."""
    if not 0 <= order <= MAX_ORDER:
        raise ValueError(f"order: expected 0..{MAX_ORDER}, got {order}")


class UserTrajectory:
    """A user's trajectory (a scenario's `trajectory: {type: python, factory, params}`, or an
    object given in Python: by_identity), checked
    at every call: `flat` must return an array of shape t.shape + (2, order + 1), and its
    exceptions become one ScenarioError line naming the factory (exit 2)."""

    def __init__(self, trajectory, name: str, *, by_identity: bool = False):
        flat = getattr(trajectory, "flat", None)
        if not callable(flat):
            from planquad.errors import ScenarioError

            raise ScenarioError(f"trajectory {name}: expected an object with flat(t, order), got "
                                f"{type(trajectory).__name__}")
        self.trajectory, self.name, self.by_identity = trajectory, name, by_identity
        self.smoothness = float(getattr(trajectory, "smoothness", math.inf))
        if hasattr(trajectory, "t_end"):
            self.t_end = float(trajectory.t_end)

    def __repr__(self) -> str:
        return f"UserTrajectory({self.name})"

    def __eq__(self, other) -> bool:
        """The same object (one given in Python), or the same factory and params (one a file
        names: its factory builds it again from them); never the user's own `==`, which a
        class need not define."""
        if not isinstance(other, UserTrajectory) or self.by_identity != other.by_identity:
            return False
        return self.trajectory is other.trajectory if self.by_identity else self.name == other.name

    __hash__ = None

    def flat(self, t, order: int = 4) -> np.ndarray:
        from planquad.errors import Interrupted, ScenarioError

        check_order(order)
        shape = np.shape(t) + (2, order + 1)
        try:
            out = np.asarray(self.trajectory.flat(t, order), dtype=float)
        except Interrupted:
            raise
        except BaseException as error:      # the user's code: anything it raises, one line
            raise ScenarioError(f"trajectory {self.name}: flat(t, {order}) raised "
                                f"{type(error).__name__}: {error}") from error
        if out.shape != shape:
            raise ScenarioError(f"trajectory {self.name}: flat(t, {order}) returned shape {out.shape}, "
                                f"expected {shape} (t.shape + (2, order + 1))")
        return out
