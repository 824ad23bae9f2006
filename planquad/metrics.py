"""Tracking metrics of a run, accumulated block by block (constant memory)."""

from __future__ import annotations

import numpy as np

from planquad.recording import StepBlock

TRACKED = {"X": (0, "m"), "Z": (2, "m"), "theta": (4, "rad")}   # state column, unit


class TrackingStats:
    """Max |e|, RMS e and final e of X, Z, theta, the max position error ‖(eX, eZ)‖, and the
    number of steps with a saturated rotor."""

    def __init__(self):
        self.steps = 0
        self.sum_sq = np.zeros(3)
        self.max_abs = np.zeros(3)
        self.final = np.full(3, np.nan)
        self.max_position_error = 0.0
        self.saturated_steps = 0
        self.peak_thrust = 0.0

    def update(self, block: StepBlock) -> None:
        if len(block.t) == 0:
            return
        cols = [c for c, _ in TRACKED.values()]
        e = block.x[:, cols] - block.x_ref[:, cols]
        self.steps += len(e)
        self.saturated_steps += int(block.saturated.any(axis=1).sum())
        self.peak_thrust = max(self.peak_thrust, float(np.nanmax(block.thrust)))
        self.sum_sq += (e * e).sum(axis=0)
        self.max_abs = np.maximum(self.max_abs, np.abs(e).max(axis=0))
        self.final = e[-1]
        self.max_position_error = max(self.max_position_error,
                                      float(np.hypot(e[:, 0], e[:, 1]).max()))

    def summary(self) -> dict:
        """{"X": {"max_abs", "rms", "final"}, ..., "max_position_error"}, in SI units."""
        rms = np.sqrt(self.sum_sq / max(self.steps, 1))
        out = {name: {"max_abs": float(self.max_abs[k]), "rms": float(rms[k]),
                      "final": float(self.final[k]), "unit": unit}
               for k, (name, (_, unit)) in enumerate(TRACKED.items())}
        out["max_position_error"] = self.max_position_error
        out["saturated_steps"] = self.saturated_steps
        out["peak_thrust"] = self.peak_thrust
        return out
