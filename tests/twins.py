"""Builders the twin tests share (numpy reference against its native C twin, bit for bit).

Imported by name (tests/ is on pytest's pythonpath), like log_records.py.
"""

from __future__ import annotations

import numpy as np
import pytest

from planquad.avionics.estimator import EstimatorOptions, ExtendedKalmanFilter
from planquad.vehicle.params import Vehicle

EKF_CHANNEL_ROWS = {"position": 2, "attitude": 1, "rate": 1}     # the rows each channel measures


def bits(a) -> np.ndarray:
    """A float array as its float64's int64 bit patterns (NaN payloads, -0.0 told apart); any
    other array (bool, integer) as it is."""
    a = np.asarray(a)
    return np.ascontiguousarray(a, dtype=np.float64).view(np.int64) if a.dtype.kind == "f" else a


def load_or_skip(native, what: str) -> None:
    """native.load(), or the calling test skipped where the native unit cannot be built here."""
    from planquad.errors import NativeUnavailable

    try:
        native.load()
    except NativeUnavailable as error:
        pytest.skip(f"no native {what} here: {error}")


def random_ekf(rng, S: int, *, bias: bool, model_error: bool, gravity=(1.0, 9.81),
               zero_noise: float = 0.15) -> tuple[ExtendedKalmanFilter, Vehicle]:
    """A random filter over S samples and its nominal vehicle: gravity drawn from `gravity` (a
    number: that one), process and model-error densities, per-sample σ per channel (with
    probability zero_noise a sensor set of zero noise, R = 0, for about half the channels), the
    gyro's bias walk where bias, random x̂ (S, 6) and step."""
    nominal = Vehicle(mass=rng.uniform(0.03, 3.0),
                      gravity=rng.choice(gravity) if isinstance(gravity, tuple) else gravity,
                      inertia=rng.uniform(1e-4, 2.0), arm=rng.uniform(0.05, 1.0))
    options = EstimatorOptions(process_noise_density=tuple(rng.choice([0.0, 1e-6, 0.3], 3)),
                               model_error=model_error, model_error_density=tuple(rng.uniform(0, 1e-4, 4)))
    zero = zero_noise > 0 and rng.random() < zero_noise
    std = {name: (np.zeros((c, S)) if zero and rng.random() < 0.5 else rng.uniform(1e-4, 0.05, (c, S)))
           for name, c in EKF_CHANNEL_ROWS.items()}
    walk = rng.uniform(0, 0.01, S) if bias else None
    x0 = rng.normal(0, 1.0, (S, 6))
    return ExtendedKalmanFilter(options, nominal, rng.uniform(1e-4, 5e-3), x0, std, gyro_walk=walk), nominal
