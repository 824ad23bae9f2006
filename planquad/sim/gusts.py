"""The discrete 1 − cos gust (MIL-F-8785C §3.7.2.2, MIL-HDBK-1797 App. A) as a wind source.

MIL-F-8785C: v = 0 for x < 0, v = (v_m/2)(1 − cos(π x / d_m)) for 0 ≤ x ≤ d_m, v = v_m beyond,
x the distance flown into the gust and d_m its length. Here in time: x = V (t − start), so the
gust builds over duration = d_m / V. `shape: step` is that form (the gust stays at v_m);
`shape: pulse` is the 1 − cos pulse that falls back over a second d_m (CS-25.341's form, its
gradient distance H = d_m): v = (v_m/2)(1 − cos(π x / d_m)) for 0 ≤ x ≤ 2 d_m, 0 beyond.
`air(t)` gives [w_X, w_Z, q_g] with the amplitudes per axis (m/s, m/s, rad/s).
"""

from __future__ import annotations

import dataclasses
import math
import numbers

import numpy as np

SHAPES = ("step", "pulse")


@dataclasses.dataclass(frozen=True)
class CosineGust:
    """A 1 − cos gust: amplitude [v_X, v_Z] (m/s) and rate (rad/s, a pitch-rate gust q_g),
    from `start` (s), building over `length` (m, at `airspeed` m/s) or `duration` (s)."""

    amplitude: tuple[float, float] = (0.0, 0.0)   # m/s along X and Z at full gust
    start: float = 0.0                            # s
    length: float | None = None                   # m, d_m: the distance to full gust
    airspeed: float | None = None                 # m/s, with length: duration = length / airspeed
    duration: float | None = None                 # s, instead of length and airspeed
    shape: str = "step"                           # step | pulse
    rate: float = 0.0                             # rad/s, q_g at full gust

    def __post_init__(self):
        def finite(name, value, positive=False):
            ok = (not isinstance(value, bool) and isinstance(value, numbers.Real) and math.isfinite(value)
                  and (value > 0 or not positive))
            if not ok:
                raise ValueError(f"CosineGust: {name} must be a finite number{' > 0' if positive else ''}, "
                                 f"got {value!r}")

        if not (isinstance(self.amplitude, (tuple, list)) and len(self.amplitude) == 2):
            raise ValueError(f"CosineGust: amplitude must be two finite numbers [v_X, v_Z] (m/s), "
                             f"got {self.amplitude!r}")
        for value in self.amplitude:
            finite("amplitude", value)
        finite("rate", self.rate)
        finite("start", self.start)
        if self.start < 0:
            raise ValueError(f"CosineGust: start must be >= 0 s, got {self.start!r}")
        if self.shape not in SHAPES:
            raise ValueError(f"CosineGust: shape must be one of step, pulse, got {self.shape!r}")
        if (self.duration is None) == (self.length is None):
            raise ValueError("CosineGust: give either length (m, with airspeed) or duration (s), one of them")
        if self.length is not None:
            finite("length", self.length, positive=True)
            if self.airspeed is None:
                raise ValueError("CosineGust: airspeed (m/s) is needed with length, to turn distance into time")
            finite("airspeed", self.airspeed, positive=True)
        else:
            finite("duration", self.duration, positive=True)
            if self.airspeed is not None:
                raise ValueError("CosineGust: airspeed goes with length; with duration, leave it out")
        if self.build_time() > 1e12:
            raise ValueError(f"CosineGust: length / airspeed = {self.build_time():.3g} s, expected at most 1e12 s")
        object.__setattr__(self, "amplitude", tuple(float(v) for v in self.amplitude))

    def build_time(self) -> float:
        """d_m / V in s: the time from start to full gust."""
        return float(self.duration) if self.duration is not None else self.length / self.airspeed

    def profile(self, t: np.ndarray) -> np.ndarray:
        """The gust's shape, 0 .. 1, at times t (n,) s. Shape (n,)."""
        t = np.asarray(t, dtype=float)
        if t.ndim != 1 or not np.all(np.isfinite(t)):
            raise ValueError(f"CosineGust: t must be finite and one-dimensional (n,), got shape {t.shape}")
        phase = (t - self.start) / self.build_time()           # x / d_m
        end = 1.0 if self.shape == "step" else 2.0
        inside = 0.5 * (1 - np.cos(math.pi * np.clip(phase, 0.0, end)))
        if self.shape == "pulse":
            inside = np.where(phase >= end, 0.0, inside)
        return np.where(phase <= 0, 0.0, inside)

    def air(self, t: np.ndarray) -> np.ndarray:
        """[w_X, w_Z, q_g] at times t (n,) s: amplitudes times the shape. Shape (n, 3)."""
        return self.profile(t)[:, None] * np.array([*self.amplitude, float(self.rate)])
