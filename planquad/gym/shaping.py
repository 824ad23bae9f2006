"""What an agent sees and is paid: the observation's layout, scales and bounds, the reward's weights.

Observation (16,) float32, every entry clipped to ±OBS_BOUND (the Box's bounds):

    [0:6]   (x − x_ref) / ERROR_SCALES      x = [X, Ẋ, Z, Ż, θ, θ̇], the scenario's units
    [6:12]  x_ref / REFERENCE_SCALES
    [12:14] ∫(X − X_ref, Z − Z_ref) dt / INTEGRAL_SCALE over the episode so far
    [14:16] the previous action (zero at the start)

The integral and the previous action are what a residual needs to learn an offset that the
nominal law, designed for the wrong mass, leaves (docs/gym.md, "What the observation holds").
The raw state and error are in each step's info ("state", "error").
"""

from __future__ import annotations

import dataclasses

import numpy as np
from gymnasium import spaces

ERROR_SCALES = np.array([0.1, 0.5, 0.1, 0.5, 0.2, 1.0])          # m, m/s, m, m/s, rad, rad/s
REFERENCE_SCALES = np.array([1.0, 1.0, 1.0, 1.0, 0.5, 1.0])
INTEGRAL_SCALE = 0.1                                            # m·s
OBS_BOUND = 10.0
OBS_SIZE = 16

OBSERVATION = spaces.Box(-OBS_BOUND, OBS_BOUND, (OBS_SIZE,), np.float32)
ACTION = spaces.Box(-1.0, 1.0, (2,), np.float32)


@dataclasses.dataclass(frozen=True)
class Reward:
    """Per physics step: −(‖e_p‖/position_scale)² − action_weight·‖a‖², and `diverged` (once) on
    termination. An environment step sums its physics steps, so an episode's return does not
    depend on the control rate."""

    position_scale: float = 0.1          # m
    action_weight: float = 0.01
    diverged: float = -100.0

    def __post_init__(self):
        if not (np.isfinite(self.position_scale) and self.position_scale > 0):
            raise ValueError(f"planquad.gym.Reward: position_scale must be > 0 (m), got {self.position_scale}")
        for name in ("action_weight", "diverged"):
            if not np.isfinite(getattr(self, name)):
                raise ValueError(f"planquad.gym.Reward: {name} must be finite, got {getattr(self, name)}")
        if self.action_weight < 0:
            raise ValueError(f"planquad.gym.Reward: action_weight must be >= 0, got {self.action_weight}")

    def per_step(self, position_error: np.ndarray, action: np.ndarray) -> np.ndarray:
        """position_error (S,) m (NaN counts as 1e6), action (S, 2). Shape (S,)."""
        e = np.nan_to_num(position_error, nan=1e6, posinf=1e6)
        with np.errstate(over="ignore"):    # a diverged state (1e294 m) squares to -inf, as in C: no warning
            return -(e / self.position_scale) ** 2 - self.action_weight * np.sum(action**2, axis=1)


def observe(error: np.ndarray, reference: np.ndarray, integral: np.ndarray, previous: np.ndarray) -> np.ndarray:
    """error, reference (S, 6), integral (S, 2) m·s, previous action (S, 2). Shape (S, 16) float32."""
    raw = np.concatenate((error / ERROR_SCALES, reference / REFERENCE_SCALES, integral / INTEGRAL_SCALE, previous),
                         axis=1)
    return np.clip(np.nan_to_num(raw, nan=0.0), -OBS_BOUND, OBS_BOUND).astype(np.float32)
