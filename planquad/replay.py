"""Replay a run log: describe what it holds, and re-simulate it to prove it bit for bit.

`verify` rebuilds the run from the log alone: the model exactly as simulated (the
MJB attachment), the scenario as given, and the nominal model as resolved (the
metadata), then checks every logged step against the re-simulation.
"""

from __future__ import annotations

import dataclasses
import pathlib
import tempfile

import numpy as np

from planquad.errors import PlanquadError
from planquad.params import Vehicle
from planquad.recording import STEP_FIELDS, RunLog, StepBlock, read_log


class LogError(PlanquadError):
    """A log that cannot be read or lacks what a command needs."""

    exit_code = 2


class VerifyFailed(PlanquadError):
    """The re-simulation differs from the log."""

    exit_code = 1


def load_log(path: pathlib.Path) -> RunLog:
    """read_log with one-line errors: missing, not MCAP, corrupt, no planquad channels."""
    path = pathlib.Path(path)
    if not path.is_file():
        raise LogError(f"{path}: no such log file")
    try:
        log = read_log(path)
    except Exception as error:   # the mcap reader raises several types for damaged files
        raise LogError(f"{path}: cannot read the log: {error}") from None
    if "planquad" not in log.metadata and not len(log.steps):
        raise LogError(f"{path}: not a planquad log (no planquad metadata or /planquad/step messages)")
    return log


def describe(path: pathlib.Path, log: RunLog) -> str:
    """What the log holds: steps, time span, the stored summary, attachments, versions."""
    steps = log.steps
    lines = [f"{path}: {len(steps)} steps"
             + (f", t = {steps.t[0]:.4f} .. {steps.t[-1]:.4f} s" if len(steps) else "")]
    if log.summary is None:
        lines.append("  no summary: the run was cut short (killed or the file truncated); "
                     f"recovered {len(steps)} steps")
    else:
        s = log.summary
        lines.append(f"  outcome: {s.get('outcome')}" + (f" ({s['reason']})" if s.get("reason") else "")
                     + f", {s.get('steps')} steps, law {s.get('law', '?')}")
        for name in ("X", "Z", "theta"):
            e = s.get("error", {}).get(name)
            if e:
                lines.append(f"  {name:5} max |e| {e['max_abs']:.4g}  RMS {e['rms']:.4g}  "
                             f"final {e['final']:.4g} {e['unit']}")
        if "max_position_error" in s.get("error", {}):
            lines.append(f"  max position error {s['error']['max_position_error']:.4g} m")
    meta = log.metadata.get("planquad", {})
    lines.append("  metadata: " + ", ".join(f"{k} {v}" for k, v in meta.items()))
    lines.append("  attachments: " + ", ".join(f"{k} ({len(v)} B)" for k, v in log.attachments.items()))
    return "\n".join(lines)


def _nominal(meta: dict) -> Vehicle | None:
    try:
        return Vehicle(**{f.name: float(meta[f"model.{f.name}"]) for f in dataclasses.fields(Vehicle)})
    except KeyError:
        return None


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
                return (f"step {i} (t = {logged.t[i]:.4f} s): {where} logged {a[row, col]!r}, "
                        f"re-simulated {b[row, col]!r}")
    if len(logged) != len(replayed):
        return f"the log holds {len(logged)} steps, the re-simulation {len(replayed)}"
    return None


def verify(path: pathlib.Path, log: RunLog) -> str:
    """Re-simulate the logged run; return a one-line report or raise VerifyFailed."""
    from planquad.plant import default_vehicle, plant_from_mjb
    from planquad.run import initial_state, law_for
    from planquad.scenario import parse_scenario
    from planquad.sampled import engine_for

    for name in ("scenario.yaml", "model.mjb"):
        if name not in log.attachments:
            raise LogError(f"{path}: the log has no {name} attachment; cannot re-simulate it")
    meta = log.metadata.get("planquad", {})
    nominal = _nominal(meta) or default_vehicle()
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
    plant = plant_from_mjb(log.attachments["model.mjb"])
    summary = log.summary or {}
    blocks = []
    engine_for(scenario.controller.sampling)(
        plant, law_for(scenario), n_steps=scenario.n_steps, x0=initial_state(scenario),
        max_position_error=scenario.abort_position_error, sink=blocks.append,
        disturbances=scenario.disturbances, native={"native": True, "python": False}.get(summary.get("law")))
    replayed = StepBlock.concat(blocks)
    if summary.get("outcome") not in ("completed", "diverged"):
        # Cut short (interrupted, killed, truncated): check the prefix the log holds.
        replayed = replayed.head(min(len(replayed), len(log.steps)))
    difference = first_difference(log.steps, replayed)
    if difference is not None:
        raise VerifyFailed(f"{path}: not reproduced: {difference}")
    return f"{path}: verified: all {len(log.steps)} logged steps reproduced bit for bit"
