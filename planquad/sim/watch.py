"""Command chattering: how often the rotor commands reverse, streamed block by block (and how
often they ask for a negative thrust).

A reversal counts when a rotor's command turns back by more than `hysteresis` newtons
from its last extreme (so sensor noise of smaller amplitude does not count). Only the
turning points of the sequence can be extremes, so only they are visited.
"""

from __future__ import annotations

import numpy as np


class ReversalCounter:
    """Reversals of each rotor's command (2,) over the steps seen."""

    def __init__(self, hysteresis: float):
        self.hysteresis = float(hysteresis)
        self.count = np.zeros(2, dtype=np.int64)
        self.steps = 0
        self._extreme = [None, None]       # the last extreme of each rotor
        self._direction = [0, 0]           # +1 rising, −1 falling, 0 not yet moved
        self._tail = None                  # the previous block's last command (2,)
        self.negative = np.zeros(2, dtype=np.int64)   # steps whose command is below zero, per rotor
        self.lowest = np.full(2, np.inf)              # the lowest command seen, per rotor

    def update(self, cmd: np.ndarray) -> None:
        """cmd (n, 2): the rotor commands of the next n steps."""
        cmd = np.asarray(cmd, dtype=float)
        if not len(cmd):
            return
        self.steps += len(cmd)
        self.negative += (cmd < 0).sum(axis=0)
        self.lowest = np.fmin(self.lowest, cmd.min(axis=0))
        values = cmd if self._tail is None else np.vstack([self._tail[None], cmd])
        for r in range(2):
            v = values[:, r]
            d = np.diff(v)
            turning = np.flatnonzero(np.sign(d[1:]) != np.sign(d[:-1])) + 1
            for c in np.concatenate([v[[0]], v[turning], v[[-1]]]).tolist():
                self._visit(r, c)
        self._tail = cmd[-1].copy()

    def _visit(self, r: int, c: float) -> None:
        e, d, h = self._extreme[r], self._direction[r], self.hysteresis
        if e is None or not np.isfinite(c):
            self._extreme[r] = c if np.isfinite(c) else e
            return
        if d == 0:                                 # not yet moved by h from the first value
            if abs(c - e) > h:
                self._direction[r], self._extreme[r] = (1 if c > e else -1), c
        elif d > 0 and c > e or d < 0 and c < e:
            self._extreme[r] = c                  # further the same way
        elif abs(c - e) > h:                       # turned back by more than h
            self.count[r] += 1
            self._direction[r], self._extreme[r] = (-1 if c < e else 1), c

    def per_second(self, timestep: float) -> float:
        """The larger rotor's reversals per second of simulated time."""
        return float(self.count.max() / (self.steps * timestep)) if self.steps else 0.0
