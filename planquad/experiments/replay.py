"""Replay a run log: re-simulate it from its own attachments and prove it bit for bit.

`verify` rebuilds the run from the log alone: the model exactly as simulated (the
MJB attachment), the scenario as given, and the nominal model as resolved (the
metadata), then checks every logged step against the re-simulation. A log that an
older planquad wrote and that does not reproduce says so, naming both versions.
"""

from __future__ import annotations

import dataclasses
import pathlib
import tempfile

import numpy as np

from planquad.errors import LogError, VerifyFailed
from planquad.logs.provenance import nominal_vehicle, written_by
from planquad.logs.reader import RunLog
from planquad.sim.records import STEP_FIELDS, StepBlock
from planquad.version import __version__


def first_difference(logged: StepBlock, replayed: StepBlock) -> str | None:
    """'step i (t = …): field[k] logged … replayed …' for the first unequal value, else None."""
    n = min(len(logged), len(replayed))
    for i0 in range(0, n, 1000):
        i1 = min(i0 + 1000, n)
        for name, (shape, _) in STEP_FIELDS.items():
            a = getattr(logged, name)[i0:i1].reshape(i1 - i0, -1)
            b = getattr(replayed, name)[i0:i1].reshape(i1 - i0, -1)
            # Bit for bit: equal floats, and NaN where the log holds NaN.
            unequal = ~((a == b) | (np.isnan(a) & np.isnan(b)))
            if unequal.any():
                row, col = np.argwhere(unequal)[0]
                i = i0 + int(row)
                where = f"{name}[{col}]" if shape else name
                return (f"step {i} (t = {logged.t[i]:.4f} s): {where} logged {float(a[row, col])!r}, "
                        f"re-simulated {float(b[row, col])!r}")
    if len(logged) != len(replayed):
        return f"the log holds {len(logged)} steps, the re-simulation {len(replayed)}"
    if (logged.signals is None) != (replayed.signals is None):
        return "the log and the re-simulation disagree on whether the controller logs signals"
    if logged.signals is not None:
        a, b = logged.signals[:n], replayed.signals[:n]
        unequal = ~((a == b) | (np.isnan(a) & np.isnan(b))) if a.shape == b.shape else np.ones((1, 1), bool)
        if unequal.any():
            row, col = np.argwhere(unequal)[0]
            return f"step {row}: controller signal {col} differs from the log"
    return None


def verify(path: pathlib.Path, log: RunLog) -> str:
    """Re-simulate the logged run; return a one-line report or raise VerifyFailed."""
    from planquad.experiments.assemble import initial_state, law_for
    from planquad.scenario.loader import parse_scenario
    from planquad.sim.plant import default_vehicle, plant_from_mjb
    from planquad.sim.sampled import engine_for

    for name in ("scenario.yaml", "model.mjb"):
        if name not in log.attachments:
            raise LogError(f"{path}: the log has no {name} attachment; cannot re-simulate it")
    nominal = nominal_vehicle(log) or default_vehicle()
    with tempfile.TemporaryDirectory() as folder:
        # Files the scenario named (a waypoint CSV) travel in the log as files/<name>.
        for name, data in log.attachments.items():
            relative = pathlib.PurePosixPath(name[len("files/"):]) if name.startswith("files/") else None
            if relative is None:
                continue
            if relative.is_absolute() or ".." in relative.parts:
                raise LogError(f"{path}: attachment {name} points outside its folder; cannot replay it")
            target = pathlib.Path(folder, *relative.parts)
            target.parent.mkdir(parents=True, exist_ok=True)
            target.write_bytes(data)
        scenario = parse_scenario(log.attachments["scenario.yaml"].decode(),
                                  source=f"{path}:scenario.yaml", defaults=nominal,
                                  path=pathlib.Path(folder, "scenario.yaml"))
    scenario = dataclasses.replace(scenario, model=nominal)
    law = law_for(scenario)     # a user's controller: its module imported (exit 2, one line, if it can't be)
    plant = plant_from_mjb(log.attachments["model.mjb"], law.state_names)
    summary = log.summary or {}
    blocks = []
    engine_for(scenario.controller.sampling)(
        plant, law, n_steps=scenario.n_steps, x0=initial_state(scenario),
        max_position_error=scenario.abort_position_error, sink=blocks.append,
        disturbances=scenario.disturbances, native={"native": True, "python": False}.get(summary.get("law")))
    replayed = StepBlock.concat(blocks)
    if summary.get("outcome") not in ("completed", "diverged"):
        # Cut short (interrupted, killed, truncated): check the prefix the log holds.
        replayed = replayed.head(min(len(replayed), len(log.steps)))
    difference = first_difference(log.steps, replayed)
    if difference is not None:
        writer = written_by(log)
        older = (f" (the log was written by planquad {writer}; this is planquad {__version__}, whose "
                 f"numerics may differ: re-run the scenario with this version to get a log it verifies)"
                 if writer != __version__ else "")
        raise VerifyFailed(f"{path}: not reproduced: {difference}{older}{_source_changed(summary, law)}")
    return f"{path}: verified: all {len(log.steps)} logged steps reproduced bit for bit"


def _source_changed(summary: dict, law) -> str:
    """A note when a user's controller's source file differs from the one that flew the log."""
    logged = (summary.get("controller") or {}).get("source_sha256")
    now = getattr(law, "identity", {}).get("source_sha256")
    if logged and now and logged != now:
        return (f" (the controller's source has changed since the log was written: sha256 {logged[:12]}… "
                f"then, {now[:12]}… now)")
    return ""
