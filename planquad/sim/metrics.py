"""Tracking metrics of a run, or of many runs side by side, accumulated block by block.

Every sum is taken in time order (np.add.accumulate from the previous total), so
the figures depend neither on how the steps are cut into blocks nor on how many
samples are tracked together: a sweep's row equals the same sample run alone.
"""

from __future__ import annotations

import numpy as np

from planquad.sim.records import StepBlock

TRACKED = {"X": (0, "m"), "Z": (2, "m"), "theta": (4, "rad")}   # state column, unit
_COLUMNS = [c for c, _ in TRACKED.values()]


class TrackingStats:
    """Max |e|, RMS e and final e of X, Z, theta, the max and RMS position error ‖(eX, eZ)‖,
    the steps with a saturated rotor and the peak thrust, for `samples` runs at once."""

    FIELDS = ("steps", "sum_sq", "max_abs", "final", "max_position", "saturated", "peak")   # its state

    def __init__(self, samples: int = 1):
        self.steps = np.zeros(samples, dtype=np.int64)
        self.sum_sq = np.zeros((samples, 3))
        self.max_abs = np.zeros((samples, 3))
        self.final = np.full((samples, 3), np.nan)
        self.max_position = np.zeros(samples)
        self.saturated = np.zeros(samples, dtype=np.int64)
        self.peak = np.zeros(samples)

    def update(self, block: StepBlock) -> None:
        """One run's block (a single-sample tracker)."""
        if len(block.t):
            self.update_arrays(block.x[:, None], block.x_ref, block.saturated[:, None] > 0,
                               block.thrust[:, None])

    def update_arrays(self, x: np.ndarray, x_ref: np.ndarray, saturated: np.ndarray,
                      thrust: np.ndarray, alive: np.ndarray | None = None) -> None:
        """x (n, S, 6), x_ref (n, 6), saturated (n, S, 2) bool, thrust (n, S, 2); alive (n, S):
        the steps that count (a diverged sample's later steps do not)."""
        n, S = x.shape[:2]
        everyone = alive is None or alive.all()
        alive = np.ones((n, S), dtype=bool) if alive is None else alive
        e = x[..., _COLUMNS]
        e -= x_ref[:, None, _COLUMNS]                                         # (n, S, 3)
        if not everyone:
            e[~alive] = 0.0        # a step that does not count adds nothing and maxes nothing
        # The running sums, step by step in time order: accumulate is sequential by definition.
        squares = np.empty((n + 1, S, 3))
        squares[0] = self.sum_sq
        np.multiply(e, e, out=squares[1:])
        self.sum_sq = np.add.accumulate(squares, axis=0, out=squares)[-1].copy()
        self.max_abs = np.maximum(self.max_abs, np.abs(e).max(axis=0))
        self.max_position = np.maximum(self.max_position, np.hypot(e[..., 0], e[..., 1]).max(axis=0))
        self.saturated += (saturated.any(axis=2) if everyone else alive & saturated.any(axis=2)).sum(axis=0)
        counted = thrust if everyone else np.where(alive[..., None], thrust, -np.inf)
        self.peak = np.fmax(self.peak, np.fmax.reduce(counted.reshape(n, -1, 2), axis=(0, 2)))
        steps = alive.sum(axis=0)
        last = np.maximum(n - 1 - np.argmax(alive[::-1], axis=0), 0)         # last counted step
        self.final = np.where((steps > 0)[:, None], e[last, np.arange(S)], self.final)
        self.steps += steps

    def rms(self) -> np.ndarray:
        """RMS of e_X, e_Z, e_theta. Shape (S, 3)."""
        return np.sqrt(self.sum_sq / np.maximum(self.steps, 1)[:, None])

    def rms_position(self) -> np.ndarray:
        """RMS position error sqrt(mean(e_X² + e_Z²)). Shape (S,)."""
        return np.sqrt((self.sum_sq[:, 0] + self.sum_sq[:, 1]) / np.maximum(self.steps, 1))

    def summary(self, sample: int = 0) -> dict:
        """{"X": {"max_abs", "rms", "final"}, ..., "max_position_error", ...}, in SI units."""
        rms = self.rms()[sample]
        out = {name: {"max_abs": float(self.max_abs[sample, k]), "rms": float(rms[k]),
                      "final": float(self.final[sample, k]), "unit": unit}
               for k, (name, (_, unit)) in enumerate(TRACKED.items())}
        out["max_position_error"] = float(self.max_position[sample])
        out["rms_position_error"] = float(self.rms_position()[sample])
        out["saturated_steps"] = int(self.saturated[sample])
        out["peak_thrust"] = float(self.peak[sample])
        return out
