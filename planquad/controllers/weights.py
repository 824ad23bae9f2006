"""The LQR weights: diagonal Q on the state error, R on the input error."""

from __future__ import annotations

import dataclasses
import math

import numpy as np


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
