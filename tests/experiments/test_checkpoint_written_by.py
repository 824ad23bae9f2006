"""A sweep's checkpoint records the planquad and environment its rows were flown under, and
`--resume` refuses one flown under others.

Its fingerprint held the scenario, files, spec, shard size and controller, not the release or the
numerics: a checkpoint of planquad 0.7.0 (or of an AVX-512 machine) resumed here finished the table
with this release's rows beside the old ones, which a spot check of three rows need not see where
the two differ on some rows only (0.8.0's warning count moved only the rows a warning ended).
"""

import json
import pathlib
import re

import numpy as np
import pytest

from planquad.cli.app import main
from planquad.experiments.sweep import run_sweep
from planquad.experiments.sweep_outputs import CHECKPOINT, write_checkpoint, write_tables
from planquad.scenario.loader import load_resolved

SCENARIO = ("duration: 0.5\nplant: {mass: 0.5}\ncontroller: {Q: [10, 10, 10, 10, 10, 10], R: [1, 1]}\n"
            "sweep: {samples: 4, seed: 4, vary: {plant.mass: {uniform: [0.4, 0.6]}}}\n")


@pytest.fixture
def cut(tmp_path) -> pathlib.Path:
    """An interrupted sweep's folder: shard 0 (2 samples) finished, shard 2 not started."""
    (tmp_path / "s.yaml").write_text(SCENARIO)
    scenario = load_resolved(tmp_path / "s.yaml")
    polls = {"n": 0}

    def stop():
        polls["n"] += 1
        return polls["n"] > 2

    result = run_sweep(scenario, scenario.sweep, shard_size=2, stop=stop)
    assert list(result.checkpoint.finished) == [0], result.checkpoint
    write_tables(result, scenario.sweep, tmp_path / "out")
    write_checkpoint(result.checkpoint, tmp_path / "out")
    return tmp_path


def _meta_edited(path: pathlib.Path, change) -> None:
    with np.load(path) as data:
        arrays = {name: data[name] for name in data.files}
    meta = json.loads(str(arrays["meta"]))
    change(meta)
    arrays["meta"] = np.array(json.dumps(meta))
    with open(path, "wb") as f:
        np.savez(f, **arrays)


def _resume(folder: pathlib.Path, capsys) -> tuple[int, str]:
    code = main(["sweep", str(folder / "s.yaml"), "-o", str(folder / "out"), "--shard-size", "2", "--resume"])
    _, err = capsys.readouterr()
    lines = [line for line in re.split(r"[\r\n]", err) if line.strip()]
    return code, lines[-1] if lines else ""


def test_a_genuine_checkpoint_records_where_it_was_flown_and_resumes(cut, capsys):
    from planquad.numerics import environment
    from planquad.version import __version__

    with np.load(cut / "out" / CHECKPOINT) as data:
        meta = json.loads(str(data["meta"]))
    assert meta["written_by"] == {"planquad": __version__, **environment()}
    code, line = _resume(cut, capsys)
    assert code == 0, line


@pytest.mark.parametrize("key, value", [("planquad", "0.7.0"), ("numpy_kernels", "x86-64-v4"), ("mujoco", "4.0.1")])
def test_a_checkpoint_flown_under_another_release_or_machine_is_refused(cut, capsys, key, value):
    _meta_edited(cut / "out" / CHECKPOINT, lambda m: m["written_by"].__setitem__(key, value))
    code, line = _resume(cut, capsys)
    assert code == 2 and line.startswith("planquad: error: ") and f"its rows were flown under {key} {value}" in line \
        and "start again with --force" in line, line


def test_a_checkpoint_that_does_not_say_where_it_was_flown_is_refused(cut, capsys):
    _meta_edited(cut / "out" / CHECKPOINT, lambda m: m.pop("written_by"))
    code, line = _resume(cut, capsys)
    assert code == 2 and "expected the keys fingerprint, inputs, finished, interrupted, written_by" in line, line
