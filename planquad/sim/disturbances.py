"""Disturbances applied in the physics: forces on the vehicle, sensor noise, rotor loss.

All of them are deterministic functions of time (and of their seeds), never of how
a run is cut into blocks, so a run replays bit for bit:

- wind: a constant force [F_X, F_Z] (N, world frame);
- gust: a force pulse [F_X, F_Z] from `start` for `duration` s;
- random_force: band-limited, a sum of 16 sinusoids per axis with seeded frequencies
  (up to `bandwidth` Hz), phases and equal amplitudes so that each axis has the
  standard deviation `std` (N);
- sensor_noise: white noise of standard deviation `std` (6, the state's units) on the
  state the controller sees, a fresh draw at every half step (counter-based Philox,
  so the draw at a time depends on the seed and the time only);
- white_force: white noise of standard deviation `std` (N) per axis, held over each
  physics step (a random acceleration the estimator's process noise models). Held in
  every engine: all four RK4 stages of step k see draw k, the last one (at t + h, the grid
  point step k + 1 starts on) included, through `Disturbances.force_end`;
- dryden: Dryden turbulence (planquad.sim.turbulence), a force drag × gust velocity;
- rotor_loss: from time `at`, rotor `rotor` (1 or 2) gives `fraction` less thrust
  (its actuator gain is scaled in the MuJoCo model).
Forces act on the vehicle body through MjData.xfrc_applied, written by the control
callback at every integrator stage: `force(t)` at a stage's time, `force_end(t)` (the force
as the step that ends at t had it) at a step's last stage, where a force jumps at step starts.
"""

from __future__ import annotations

import dataclasses
import math
import sys

import numpy as np

from planquad.randoms import box_muller

RANDOM_COMPONENTS = 16


@dataclasses.dataclass(frozen=True)
class Wind:
    force: tuple[float, float]

    def at(self, t: np.ndarray) -> np.ndarray:
        return np.broadcast_to(np.asarray(self.force, dtype=float), (len(t), 2))


@dataclasses.dataclass(frozen=True)
class Gust:
    force: tuple[float, float]
    start: float
    duration: float

    def at(self, t: np.ndarray) -> np.ndarray:
        on = (t >= self.start) & (t < self.start + self.duration)
        return on[:, None] * np.asarray(self.force, dtype=float)


@dataclasses.dataclass(frozen=True)
class RandomForce:
    std: tuple[float, float]
    bandwidth: float = 1.0   # Hz
    seed: int = 0

    def at(self, t: np.ndarray) -> np.ndarray:
        rng = np.random.default_rng(self.seed)
        omega = 2 * math.pi * self.bandwidth * rng.uniform(0.05, 1.0, (2, RANDOM_COMPONENTS))
        phase = rng.uniform(0, 2 * math.pi, (2, RANDOM_COMPONENTS))
        amplitude = np.asarray(self.std, dtype=float)[:, None] * math.sqrt(2 / RANDOM_COMPONENTS)
        return (amplitude * np.sin(omega * t[:, None, None] + phase)).sum(axis=-1)


@dataclasses.dataclass(frozen=True)
class SensorNoise:
    std: tuple[float, ...]   # (6,)
    seed: int = 0

    def at_grid(self, first: int, n: int) -> np.ndarray:
        """Noise at half-step grid points first .. first+n−1. Shape (n, 6).

        Philox is counter-based: jumping to grid point `first` needs no draws before it.
        Each point takes 3 counter steps = 12 raw 64-bit words = 6 Box-Muller pairs.
        """
        bits = np.random.Philox(key=self.seed)
        bits.advance(3 * first)
        radius, angle = box_muller(bits.random_raw(12 * n).reshape(n, 6, 2))
        normal = radius * np.cos(angle)
        return normal * np.asarray(self.std, dtype=float)


@dataclasses.dataclass(frozen=True)
class WhiteForce:
    """White noise force [F_X, F_Z] of standard deviation `std` (N), a fresh draw every `hold`
    seconds (by default the physics step: what planquad.avionics.estimator's process noise
    models), counter-based like SensorNoise: the draw of interval k depends on seed and k only."""

    std: tuple[float, float]
    hold: float
    seed: int = 0
    # False: as planquad 0.5.0 and earlier flew it in the continuous engine (their logs verify
    # so, planquad.version.BEFORE_HELD_NOISE): a step's last RK4 stage, at t + h, read the next
    # interval's draw (lag-1 autocorrelation 5/26, variance 26/36 of σ² per step).
    held_in_step: bool = True

    def at(self, t: np.ndarray, *, end: bool = False) -> np.ndarray:
        """The force at times t (n,), shape (n, 2). end: the value just before t (the left
        limit: at a step's last stage, the interval the step lies in), else at t."""
        t = np.asarray(t, dtype=float)
        if not len(t):
            return np.zeros((0, 2))
        if end:      # interval starts sit exactly on k·hold: t = k·hold still belongs to k − 1
            k = (np.ceil(t / self.hold - 1e-6) - 1).astype(np.int64)
        else:
            k = np.floor(t / self.hold + 1e-6).astype(np.int64)     # step starts sit exactly on k·hold
        first, last = int(k.min()), int(k.max())
        bits = np.random.Philox(key=np.array([self.seed, 7], dtype=np.uint64))
        bits.advance(first)
        radius, angle = box_muller(bits.random_raw(4 * (last - first + 1)).reshape(-1, 4)[:, :2])   # a step each
        normal = np.stack((radius * np.cos(angle), radius * np.sin(angle)), axis=1)
        return normal[k - first] * np.asarray(self.std, dtype=float)


@dataclasses.dataclass(frozen=True)
class RotorLoss:
    rotor: int
    fraction: float
    at: float


_OWN_FORCES = (Wind, Gust, RandomForce, WhiteForce)


def _forces() -> tuple[type, ...]:
    """FORCES: the disturbances that are forces, planquad.sim.turbulence's Dryden among them once
    that module is loaded (no Dryden exists before: a run without turbulence never loads the
    filters, issue 25, item 3)."""
    turbulence = sys.modules.get("planquad.sim.turbulence")
    return _OWN_FORCES if turbulence is None else (*_OWN_FORCES, turbulence.Dryden)


def __getattr__(name: str):
    if name == "FORCES":     # (Wind, Gust, RandomForce, WhiteForce, Dryden), as before
        from planquad.sim.turbulence import Dryden

        return (*_OWN_FORCES, Dryden)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


@dataclasses.dataclass(frozen=True)
class Disturbances:
    """The scenario's `disturbances:` list, split by how each acts."""

    items: tuple = ()
    air: object = None      # planquad.sim.air.Air: the scenario's aerodynamics and wind, or None

    def __bool__(self) -> bool:
        return bool(self.items) or self.air is not None

    @property
    def has_force(self) -> bool:
        forces = _forces()
        return any(isinstance(d, forces) for d in self.items)

    def force(self, t: np.ndarray) -> np.ndarray:
        """Total external force [F_X, F_Z] at times t (n,). Shape (n, 2)."""
        total, forces = np.zeros((len(t), 2)), _forces()
        for d in self.items:
            if isinstance(d, forces):
                total = total + d.at(t)
        return total

    @property
    def jumps_at_steps(self) -> bool:
        """Whether a force is held over steps (a white_force), so that a step's last RK4 stage
        needs force_end rather than the force the next step starts with."""
        return any(isinstance(d, WhiteForce) and d.held_in_step for d in self.items)

    def force_end(self, t: np.ndarray) -> np.ndarray | None:
        """The total force as a step ending at t (n,) had it: each held white_force's interval
        before t, every other force at t (summed in force's order). Shape (n, 2); None where
        it equals force(t) (no held force)."""
        if not self.jumps_at_steps:
            return None
        total, forces = np.zeros((len(t), 2)), _forces()
        for d in self.items:
            if isinstance(d, WhiteForce) and d.held_in_step:
                total = total + d.at(t, end=True)
            elif isinstance(d, forces):
                total = total + d.at(t)
        return total

    def noise(self, first: int, n: int) -> np.ndarray | None:
        """Sensor noise at grid points first..first+n−1, shape (n, 6), or None without any."""
        noises = [d.at_grid(first, n) for d in self.items if isinstance(d, SensorNoise)]
        return sum(noises) if noises else None

    def rotor_losses(self) -> list[RotorLoss]:
        return sorted((d for d in self.items if isinstance(d, RotorLoss)), key=lambda d: d.at)
