"""An episode of TrackEnv written as planquad run writes a run: the same MCAP contract, so
`planquad render`, `plot` and `replay` read it, and `replay --verify` proves an episode of the
scenario's own law (the zero residual) bit for bit. An agent's episode logs its commands, but
its policy is not in the log: verify then names the first step the law alone flies otherwise.
"""

from __future__ import annotations

import pathlib
import time

import numpy as np

from planquad.logs.format import EPISODE_BLOCK
from planquad.sim.records import StepBlock

FLUSH = EPISODE_BLOCK      # steps written at a time (verify knows it: experiments/cut_logs.py)
MAX_DIGITS = 9    # episode numbers: a billion episodes a folder


def log_folder(log_dir) -> tuple[pathlib.Path, int]:
    """The folder episodes are written to, and the next episode's number: after the highest
    episode-NNNN.mcap already there, so a second run in the same folder goes on numbering."""
    folder = pathlib.Path(log_dir)
    if not folder.is_dir():
        if folder.exists():
            raise ValueError(f"planquad.gym: log_dir {str(folder)!r} is not a folder; pass a folder")
        raise ValueError(f"planquad.gym: log_dir {str(folder)!r} does not exist; create it first "
                         f"(mkdir -p {folder}) or pass an existing folder")
    # Only numbers planquad writes count (a planted episode-<240 digits>.mcap would make the
    # next name too long for the file system).
    numbers = [int(p.stem[len("episode-"):]) for p in folder.glob("episode-*.mcap")
               if p.stem[len("episode-"):].isdigit() and len(p.stem) - len("episode-") <= MAX_DIGITS]
    following = max(numbers, default=-1) + 1
    if following >= 10 ** MAX_DIGITS:
        raise ValueError(f"planquad.gym: log_dir {str(folder)!r} holds episode numbers up to {following - 1}; "
                         f"pass another folder")
    return folder, following


def episode_path(folder: pathlib.Path, number: int) -> pathlib.Path:
    return folder / f"episode-{number:04d}.mcap"


class EpisodeLog:
    """The log of one episode of plant `row` of `core` at `path` (created exclusively, never
    over a file)."""

    def __init__(self, path: pathlib.Path, scenario, law, core, row: int = 0):
        from planquad.experiments.advice import command_watch
        from planquad.experiments.assemble import plant_for
        from planquad.experiments.run import _log_writer
        from planquad.sim.metrics import TrackingStats

        self.scenario, self.law, self.core, self.path = scenario, law, core, pathlib.Path(path)
        self.i = row
        self.plant = plant_for(scenario, law)                   # with the MJCF and MJB a log attaches
        try:       # exclusively, never through a link: one planted there is refused in one line
            self.writer = _log_writer(self.path, scenario, self.plant, law, "protobuf")
            self.writer.__enter__()
        except OSError as error:
            from planquad.errors import OutputError

            raise OutputError(f"planquad.gym: cannot write the episode log {self.path}: "
                              f"{error.strerror or error} (something else is there, or the folder is not "
                              f"writable); pass a log_dir only this environment writes to") from None
        self.stats, self.watch = TrackingStats(), command_watch(scenario)
        self.rows: list[dict] = []
        self.steps, self.started = 0, time.perf_counter()
        self.gain = self.plant.model.actuator_gainprm[self.plant.index.actuators, 0]

    def record(self, k: int, info: dict) -> bool:
        """Step k as the sampled engine logs it: the state at its start and what was commanded;
        at the episode's end, its summary. info: planquad.gym.core.BatchCore.step's (S, ...)
        arrays. Returns whether the episode ended (the log is then closed)."""
        i, core = self.i, self.core
        table, j = core.row(i, k)
        cmd = info["cmd"][i]
        low, high = core.low[:, i], core.high[:, i]
        applied = info["rotor_act"][i] if core.lagged else np.clip(cmd, low, high)
        self.rows.append({"t": table.t[j], "x": info["x"][i], "x_ref": table.x_ref[j], "flat_X": table.flat[j, 0],
                          "flat_Z": table.flat[j, 1], "u_ff": table.u_ff[j], "u": info["u"][i], "thrust_cmd": cmd,
                          "thrust": self.gain * applied, "saturated": ((cmd < low) | (cmd > high)).astype(float),
                          "kappa_plus": table.kappa[j], "signals": info["signals"][i]})
        self.steps += 1
        if len(self.rows) >= FLUSH:
            self._flush()
        if info["truncated"][i]:
            self.finish("completed")
        elif info["terminated"][i]:        # the engine's wording of why, at the state it stopped at
            from planquad.sim.sampled import warned_rows, warning_names
            from planquad.sim.verdict import reason

            end, e = core.row(i, k + 1)
            warned = bool(warned_rows(core.batch.warning[i:i + 1])[0])
            # worded as the sampled engine's (SampledLoop._reason), which replay --verify re-simulates
            warning = (f"MuJoCo warning: {warning_names(core.batch.warning[i])} in the step before "
                       f"t = {end.t[e]:.4f} s" if warned else None)
            self.finish("diverged", reason(info["x_next"][i], end.x_ref[e], end.t[e],
                                           self.scenario.abort_position_error, warning=warning))
        return bool(info["truncated"][i] or info["terminated"][i])

    def _flush(self) -> None:
        if not self.rows:
            return
        columns = {name: np.array([row[name] for row in self.rows]) for name in self.rows[0]}
        if not self.law.signal_names:           # the law's signals (a flight computer's, a user's controller's)
            columns["signals"] = None
        block = StepBlock(**columns)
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
