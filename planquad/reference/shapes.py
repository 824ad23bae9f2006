"""Analytic references of the flat outputs X_d(t), Z_d(t): hover, circle, figure-eight.

Each implements planquad.reference.protocol.Trajectory with exact derivatives.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from planquad.reference.protocol import check_order


def _sinusoid_derivatives(t: np.ndarray, amplitude: float, omega: float, phase: float,
                          order: int) -> np.ndarray:
    """Derivatives 0..order of amplitude·cos(omega·t + phase). Shape t.shape + (order+1,).

    d^k/dt^k cos(a) = w^k cos(a + k pi/2) cycles through cos a, -sin a, -cos a, sin a:
    two trigonometric evaluations serve every order (the law tabulates these at
    every half step, so this is on the run's critical path).
    """
    angle = omega * t + phase
    cos, sin = np.cos(angle), np.sin(angle)
    cycle = (cos, -sin, -cos, sin)
    out = np.empty(t.shape + (order + 1,))
    for k in range(order + 1):
        out[..., k] = amplitude * _power(omega, k) * cycle[k % 4]
    return out


def _power(base: float, k: int) -> float:
    """base**k, inf where it overflows (a period of 1e-238 s: its reference not finite, so not
    flyable, rather than an OverflowError)."""
    try:
        return base**k
    except OverflowError:
        return math.inf


@dataclasses.dataclass(frozen=True)
class Hover:
    """Hold still at `position` (X, Z) in m."""

    position: tuple[float, float] = (0.0, 0.0)

    smoothness = math.inf   # analytic: every derivative is continuous

    def repeats_every(self) -> float:
        """A period of the reference, s (constant: any; the check evaluates one second of it)."""
        return 1.0

    def time_scale(self) -> float:
        """The time over which the reference changes appreciably, s (planquad check's coarse grid,
        planquad.reference.coarse_check): constant, never."""
        return math.inf

    def flat(self, t, order: int = 4) -> np.ndarray:
        """Shape t.shape + (2, order + 1)."""
        check_order(order)
        t = np.asarray(t, dtype=float)
        out = np.zeros(t.shape + (2, order + 1))
        out[..., 0, 0] = self.position[0]
        out[..., 1, 0] = self.position[1]
        return out


@dataclasses.dataclass(frozen=True)
class Circle:
    """X = cx + r cos(w t + phase), Z = cz + r sin(w t + phase), w = 2 pi / period.

    radius in m, period in s (positive: counter-clockwise seen from -y, i.e. in
    the X-Z plane with X right and Z up), phase in rad, center (cx, cz) in m.
    The default is the one README documents: r = 1 m, period 4 pi s.
    """

    radius: float = 1.0
    period: float = 4 * math.pi
    center: tuple[float, float] = (0.0, 0.0)
    phase: float = 0.0

    smoothness = math.inf   # analytic: every derivative is continuous

    def repeats_every(self) -> float:
        """The reference's period, s: flat(t + period) = flat(t) (planquad check evaluates one)."""
        return abs(self.period)

    def time_scale(self) -> float:
        """The time over which the reference changes appreciably, s: 1/omega (a radian of the
        circle; planquad check's coarse grid, planquad.reference.coarse_check)."""
        return abs(self.period) / (2 * math.pi)

    def flat(self, t, order: int = 4) -> np.ndarray:
        """Shape t.shape + (2, order + 1)."""
        check_order(order)
        t = np.asarray(t, dtype=float)
        omega = 2 * math.pi / self.period
        out = np.empty(t.shape + (2, order + 1))
        out[..., 0, :] = _sinusoid_derivatives(t, self.radius, omega, self.phase, order)
        # sin(a) = cos(a - pi/2)
        out[..., 1, :] = _sinusoid_derivatives(t, self.radius, omega,
                                               self.phase - math.pi / 2, order)
        out[..., 0, 0] += self.center[0]
        out[..., 1, 0] += self.center[1]
        return out


@dataclasses.dataclass(frozen=True)
class FigureEight:
    """Lissajous 1:2 figure-eight: X = cx + (width/2) sin(w t), Z = cz + (height/2) sin(2 w t).

    width and height in m (the extent of the eight), period in s (one full eight),
    center (cx, cz) in m. Starts at the crossing point, moving up and to +X.
    """

    width: float = 2.0
    height: float = 1.0
    period: float = 4 * math.pi
    center: tuple[float, float] = (0.0, 0.0)

    smoothness = math.inf   # analytic: every derivative is continuous

    def repeats_every(self) -> float:
        """The reference's period, s: flat(t + period) = flat(t) (planquad check evaluates one)."""
        return abs(self.period)

    def time_scale(self) -> float:
        """The time over which the reference changes appreciably, s: 1/(2 omega), a radian of
        its faster (vertical) sinusoid (planquad check's coarse grid, planquad.reference.coarse_check)."""
        return abs(self.period) / (4 * math.pi)

    def flat(self, t, order: int = 4) -> np.ndarray:
        """Shape t.shape + (2, order + 1)."""
        check_order(order)
        t = np.asarray(t, dtype=float)
        omega = 2 * math.pi / self.period
        out = np.empty(t.shape + (2, order + 1))
        out[..., 0, :] = _sinusoid_derivatives(t, self.width / 2, omega, -math.pi / 2, order)
        out[..., 1, :] = _sinusoid_derivatives(t, self.height / 2, 2 * omega, -math.pi / 2, order)
        out[..., 0, 0] += self.center[0]
        out[..., 1, 0] += self.center[1]
        return out

