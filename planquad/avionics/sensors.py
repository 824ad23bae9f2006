"""Sensor models: motion-capture position, attitude and rate, each at its own rate.

A channel measures some of the state's components, every `divisor` physics steps,
with white noise of standard deviation `std` and a bias b that starts at `bias` and
walks: b_m = b_{m-1} + bias_walk·sqrt(Δt)·n_m (Δt the channel's period, n standard
normal). The draws of measurement m depend on the seed, the channel and m only
(counter-based Philox), so a measurement is the same however a run is cut into
blocks; the bias walk is the one sequential state.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from planquad.randoms import box_muller

# What each channel measures: indices into x = [X, Ẋ, Z, Ż, θ, θ̇].
CHANNELS = {"position": (0, 2), "attitude": (4,), "rate": (5,)}
COMPONENT_NAMES = ("X", "Xdot", "Z", "Zdot", "theta", "thetadot")
DRAWS_AHEAD = 1024       # measurements drawn at a time, per channel and sample


@dataclasses.dataclass(frozen=True)
class Channel:
    """One sensor: its rate (None: every physics step), white noise σ, bias and bias walk, one
    value per component it measures (position: 2; attitude, rate: 1), in the state's units."""

    std: tuple[float, ...]
    rate: float | None = None          # Hz
    bias: tuple[float, ...] = (0.0, 0.0)
    bias_walk: tuple[float, ...] = (0.0, 0.0)   # units per sqrt(s)
    seed: int = 0


@dataclasses.dataclass(frozen=True)
class Sensors:
    """The scenario's `sensors:` block: the channels present (an absent one measures nothing)."""

    position: Channel | None = None
    attitude: Channel | None = None
    rate: Channel | None = None

    def channels(self) -> dict[str, Channel]:
        return {name: c for name in CHANNELS if (c := getattr(self, name)) is not None}

    def __bool__(self) -> bool:
        return bool(self.channels())


def divisor(channel: Channel | None, timestep: float) -> int:
    """Physics steps per measurement (the physics rate divides by the channel's rate)."""
    if channel is None or channel.rate is None:
        return 1
    return max(1, round(1.0 / (timestep * channel.rate)))


def _normals(seed: int, channel: int, first: int, count: int) -> np.ndarray:
    """Standard normal draws of measurements first .. first+count−1: (count, 4) (2 for the
    noise, 2 for the bias walk). One Philox counter step (4 words, 2 Box-Muller pairs) each."""
    bits = np.random.Philox(key=np.array([seed, channel], dtype=np.uint64))
    bits.advance(first)
    radius, angle = box_muller(bits.random_raw(4 * count).reshape(count, 2, 2))
    return np.concatenate((radius * np.cos(angle), radius * np.sin(angle)), axis=1)


class SensorBank:
    """The sensors of S samples (each its own Sensors, or None: that sample measures nothing),
    measured step by step. Every sample has the same channels and rates (they are part of what
    a flight computer is designed for); σ, biases and seeds may differ per sample."""

    def __init__(self, sensors: list[Sensors], timestep: float):
        self.S, self.h = len(sensors), timestep
        first = sensors[0]
        self.names = tuple(first.channels())
        for s in sensors:
            if tuple(s.channels()) != self.names or any(
                    divisor(getattr(s, n), timestep) != divisor(getattr(first, n), timestep) for n in self.names):
                raise ValueError("sensors: every sample of one batch needs the same channels and rates")
        self.divisors = {n: divisor(getattr(first, n), timestep) for n in self.names}
        self.std = {n: np.array([getattr(s, n).std for s in sensors]).T for n in self.names}   # (c, S)
        self.walk = {n: np.array([getattr(s, n).bias_walk for s in sensors]).T[:len(CHANNELS[n])]
                     for n in self.names}
        self.bias = {n: np.array([getattr(s, n).bias for s in sensors]).T[:len(CHANNELS[n])].copy()
                     for n in self.names}
        self.seeds = {n: [getattr(s, n).seed for s in sensors] for n in self.names}
        self.latest = {n: np.full((len(CHANNELS[n]), self.S), np.nan) for n in self.names}
        self.previous = {n: np.full((len(CHANNELS[n]), self.S), np.nan) for n in self.names}   # before latest
        self._draws: dict[str, tuple[int, np.ndarray]] = {}

    def due(self, name: str, step: int) -> bool:
        return step % self.divisors[name] == 0

    def measure(self, step: int, x: np.ndarray) -> dict[str, np.ndarray]:
        """The measurements taken at this step from the true state x (6, S): {channel: (c, S)}
        for the channels due (kept as `latest`)."""
        taken = {}
        for ci, name in enumerate(self.names):
            if not self.due(name, step):
                continue
            m = step // self.divisors[name]
            draws = self._draw(name, ci, m)                         # (S, 4)
            c = len(CHANNELS[name])
            if m > 0:      # the bias walks between measurements (b_0 = bias)
                dt = self.divisors[name] * self.h
                self.bias[name] = self.bias[name] + self.walk[name] * math.sqrt(dt) * draws[:, 2:2 + c].T
            value = x[list(CHANNELS[name])] + self.bias[name] + self.std[name][:c] * draws[:, :c].T
            self.previous[name], self.latest[name] = self.latest[name], value
            taken[name] = value
        return taken

    def _draw(self, name: str, ci: int, m: int) -> np.ndarray:
        first, block = self._draws.get(name, (-1, None))
        if block is None or not first <= m < first + DRAWS_AHEAD:
            first = m
            block = np.stack([_normals(seed, ci, m, DRAWS_AHEAD) for seed in self.seeds[name]], axis=1)
            self._draws[name] = (first, block)
        return block[m - first]

    def state(self) -> dict[str, np.ndarray]:
        """What goes on from a checkpoint: the biases and latest measurements."""
        return {**{f"bias.{n}": v.copy() for n, v in self.bias.items()},
                **{f"latest.{n}": v.copy() for n, v in self.latest.items()},
                **{f"previous.{n}": v.copy() for n, v in self.previous.items()}}

    def set_state(self, state: dict[str, np.ndarray]) -> None:
        for n in self.names:
            self.bias[n], self.latest[n] = state[f"bias.{n}"].copy(), state[f"latest.{n}"].copy()
            self.previous[n] = state[f"previous.{n}"].copy()
