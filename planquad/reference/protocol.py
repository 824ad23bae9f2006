"""The trajectory protocol: what the inversion, the gain schedule and the logs ask of a reference.

A trajectory is any object with

- `flat(t, order)`: the flat outputs and their derivatives, an array of shape
  t.shape + (2, order + 1) whose [..., 0, k] is X_d^(k)(t) and [..., 1, k] is Z_d^(k)(t),
  for order 0..MAX_ORDER (the inversion needs 4, lag compensation 5);
- `smoothness`: how many derivatives are continuous everywhere (math.inf: analytic).

The shapes here (planquad.reference.shapes, .waypoints) implement it; so can a user's.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

MAX_ORDER = 5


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
