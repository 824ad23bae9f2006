"""An episode of TrackEnv written as planquad run writes a run: the same MCAP contract, so
`planquad render`, `plot` and `replay` read it, and `replay --verify` proves an episode of the
scenario's own law (the zero residual) bit for bit. An agent's episode logs its commands, but
its policy is not in the log: verify then names the first step the law alone flies otherwise.
"""

from __future__ import annotations

import pathlib
import time

import numpy as np

from planquad.sim.records import StepBlock

FLUSH = 1000      # steps written at a time


class EpisodeLog:
    """The log of one episode at `path` (created exclusively, never over a file)."""

    def __init__(self, path: pathlib.Path, scenario, law, core):
        from planquad.experiments.advice import command_watch
        from planquad.experiments.assemble import plant_for
        from planquad.experiments.run import _log_writer
        from planquad.sim.metrics import TrackingStats

        self.scenario, self.law, self.core, self.path = scenario, law, core, pathlib.Path(path)
        self.plant = plant_for(scenario, law)                   # with the MJCF and MJB a log attaches
        self.writer = _log_writer(self.path, scenario, self.plant, law)
        self.writer.__enter__()
        self.stats, self.watch = TrackingStats(), command_watch(scenario)
        self.rows: list[dict] = []
        self.steps, self.started = 0, time.perf_counter()
        self.gain = self.plant.model.actuator_gainprm[self.plant.index.actuators, 0]

    def record(self, k: int, info: dict) -> None:
        """Step k as the sampled engine logs it: the state at its start and what was commanded."""
        table, j = self.core._row(k)
        cmd = info["cmd"][0]
        applied = info["rotor_act"][0] if self.core.lagged else np.clip(cmd, self.core.low[:, 0], self.core.high[:, 0])
        self.rows.append({"t": table.t[j], "x": info["x"][0], "x_ref": table.x_ref[j], "flat_X": table.flat[j, 0],
                          "flat_Z": table.flat[j, 1], "u_ff": table.u_ff[j], "u": info["u"][0], "thrust_cmd": cmd,
                          "thrust": self.gain * applied,
                          "saturated": ((cmd < self.core.low[:, 0]) | (cmd > self.core.high[:, 0])).astype(float),
                          "kappa_plus": table.kappa[j]})
        self.steps += 1
        if len(self.rows) >= FLUSH:
            self._flush()

    def _flush(self) -> None:
        if not self.rows:
            return
        block = StepBlock(**{name: np.array([row[name] for row in self.rows]) for name in self.rows[0]}, signals=None)
        self.writer.write_block(block)
        self.stats.update(block)
        self.watch.update(block.thrust_cmd)
        self.rows = []

    def finish(self, status: str | None, reason: str = "") -> None:
        """Write what is left and, for an episode that ended ("completed", "diverged"), its summary;
        None: cut short (a reset mid-episode), no summary, as a run that stopped part-way."""
        from planquad.experiments.run import _summary
        from planquad.sim.continuous import Outcome

        self._flush()
        if status is not None:
            outcome = Outcome(status, self.steps, reason, "python")
            self.writer.write_summary(_summary(self.scenario, self.law, outcome, self.stats,
                                               time.perf_counter() - self.started, self.watch))
        self.writer.__exit__(None, None, None)
