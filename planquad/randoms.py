"""Counter-based normal draws: Philox's raw words to standard normals by Box–Muller.

Shared by the noise and force disturbances (planquad.sim.disturbances) and the sensors
(planquad.avionics.sensors): each jumps its Philox counter to the draw it needs, so a draw
depends on the seed and its index only, never on how a run is cut into blocks.
"""

from __future__ import annotations

import math

import numpy as np


def box_muller(raw: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(radius, angle) of the Box–Muller transform of raw 64-bit words paired on the last axis,
    raw (..., 2) uint64 → two (...) arrays; radius·cos(angle) and radius·sin(angle) are
    independent standard normals. Each word becomes a uniform in (0, 1) from its top 53 bits."""
    u = ((raw >> np.uint64(11)).astype(np.float64) + 0.5) * 2.0**-53
    return np.sqrt(-2 * np.log(u[..., 0])), 2 * math.pi * u[..., 1]
