"""`planquad compare`: several controllers on the same plant and reference, one table.

Each controller is the scenario with its controller options replaced by a preset
(planquad.scenario.overrides: the variant's text is what its log attaches, so every
log verifies); the weights, gain spacing and sampling stay the scenario's. Each run
writes its own log, and the figures overlay them.
"""

from __future__ import annotations

import pathlib

from planquad.errors import OutputError
from planquad.files import made_folder
from planquad.scenario.model import Scenario

from planquad.experiments.choice import CONTROLLERS, OPTION_FIELDS, variant  # noqa: F401 (importable here)


def compare(scenario: Scenario, names: list[str], out_dir: pathlib.Path, *, force: bool = False):
    """Run each controller; return [(name, RunResult)] and write DIR/<scenario>-<name>.mcap."""
    from planquad.experiments import signals
    from planquad.experiments.run import run_loaded

    variants = [variant(scenario, name) for name in names]   # refuse bad names before any work
    out_dir = pathlib.Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise OutputError(f"{out_dir}: exists and is not a folder")
    logs = [out_dir / f"{v.name}.mcap" for v in variants]
    existing = [path for path in logs if path.exists() or path.is_symlink()]
    if existing and not force:     # before any flight, not after the first controllers flew
        raise OutputError(f"{existing[0]}: log exists (an earlier compare into {out_dir}); pass --force to "
                          f"overwrite, or another -o DIR")
    made_folder(out_dir)       # one line where it cannot be made (a file on its way), before any flight
    if (out_dir / "figures").is_symlink():      # where the overlays go: never through a planted link
        made_folder(out_dir / "figures", own=True)
    results = []
    signalled = signals.since()
    for name, v, log in zip(names, variants, logs):
        result = run_loaded(v, log_path=log, overwrite=force, fly_unflyable=True)
        results.append((name, result))
        if result.outcome.status == "interrupted" or signalled():   # one signal stops the whole comparison
            break
    return results
