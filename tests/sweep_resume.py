"""A stopped sweep resumed from its checkpoint to the uninterrupted sweep's table (the sweep tests'
shared step; imported by name, tests/ being on pytest's pythonpath)."""

from __future__ import annotations

import pathlib

from planquad.experiments.sweep import run_sweep
from planquad.experiments.sweep_evidence import load_checkpoint
from planquad.experiments.sweep_outputs import write_checkpoint, write_csv


def resumed_to_the_whole_table(whole, cut, s, shard_size: int, folder: pathlib.Path):
    """cut's checkpoint written to folder and the sweep of s resumed from it: asserts that its
    results.csv is whole's byte for byte, and returns the resumed sweep."""
    write_checkpoint(cut.checkpoint, folder)
    resumed = run_sweep(s, s.sweep, shard_size=shard_size,
                        resume=load_checkpoint(folder, s, s.sweep, shard_size=shard_size)[0])
    write_csv(whole, folder / "whole.csv")
    write_csv(resumed, folder / "resumed.csv")
    assert (folder / "whole.csv").read_bytes() == (folder / "resumed.csv").read_bytes()
    return resumed
