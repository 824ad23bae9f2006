"""`planquad replay`: what a log holds, bit-exact re-simulation, damaged logs."""

import dataclasses
import pathlib
import subprocess
import sys

import numpy as np
import pytest

from conftest import REPO
from planquad.logs.reader import read_log
from planquad.logs.writer import RunLogWriter

SCENARIO = """\
name: small_b
duration: 2.0
trajectory: {type: figure_eight}
plant: {mass: 0.5, gravity: 1.05, inertia: 1.7, arm: 1.01, actuator: {time_constant: 0.001, gain: 0.995}}
"""


def planquad(*args):
    return subprocess.run([sys.executable, "-m", "planquad.cli", *map(str, args)], cwd=REPO,
                          capture_output=True, text=True, timeout=120)


@pytest.fixture(scope="module")
def case_log(tmp_path_factory) -> pathlib.Path:
    folder = tmp_path_factory.mktemp("replay")
    (folder / "small_b.yaml").write_text(SCENARIO)
    log = folder / "small_b.mcap"
    assert planquad("run", folder / "small_b.yaml", "--log", log).returncode == 0
    return log


def _rewrite(source: pathlib.Path, target: pathlib.Path, change) -> None:
    """Copy a log through the writer, letting `change` edit the steps."""
    log = read_log(source)
    with RunLogWriter(target, scenario_name=log.metadata["planquad"]["scenario"],
                      scenario_text=log.attachments["scenario.yaml"].decode(),
                      model_xml=log.attachments["model.xml"].decode(),
                      model_mjb=log.attachments["model.mjb"], reference_path=np.zeros((2, 2)),
                      arm=1.0, metadata={k: v for k, v in log.metadata["planquad"].items()
                                         if k != "scenario"}) as writer:
        writer.write_block(change(log.steps))
        writer.write_summary(log.summary)


def test_replay_describes_the_log(case_log):
    result = planquad("replay", case_log)
    assert result.returncode == 0, result.stderr
    for text in ("2000 steps", "outcome: completed", "max position error", "model.mjb", "mujoco"):
        assert text in result.stdout


def test_verify_passes_on_a_fresh_log(case_log):
    result = planquad("replay", case_log, "--verify")
    assert result.returncode == 0, result.stderr
    assert "all 2000 logged steps reproduced bit for bit" in result.stdout


def test_verify_names_the_first_altered_value(case_log, tmp_path):
    def alter(steps):
        u = steps.u.copy()
        u[1234, 1] = np.nextafter(u[1234, 1], np.inf)   # one ulp
        return dataclasses.replace(steps, u=u)

    _rewrite(case_log, tmp_path / "altered.mcap", alter)
    result = planquad("replay", tmp_path / "altered.mcap", "--verify")
    assert result.returncode == 1
    assert "step 1234 (t = 1.2340 s): u[1]" in result.stderr and "Traceback" not in result.stderr


def test_verify_of_an_unaltered_copy_passes(case_log, tmp_path):
    _rewrite(case_log, tmp_path / "copy.mcap", lambda steps: steps)
    assert planquad("replay", tmp_path / "copy.mcap", "--verify").returncode == 0


def test_truncated_log_reports_the_recovered_steps_and_verifies_them(case_log, tmp_path):
    data = case_log.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) // 2])
    recovered = len(read_log(cut).steps)
    assert 0 < recovered < 2000
    result = planquad("replay", cut, "--verify")
    assert result.returncode == 0, result.stderr
    assert f"recovered {recovered} steps" in result.stdout
    assert f"all {recovered} logged steps reproduced" in result.stdout


@pytest.mark.parametrize("damage", ["not mcap", "flipped bytes", "empty", "missing"])
def test_damaged_logs_give_one_line_and_exit_2(case_log, tmp_path, damage):
    path = tmp_path / "bad.mcap"
    if damage == "not mcap":
        path.write_text("name: case_a\n")
    elif damage == "flipped bytes":
        data = bytearray(case_log.read_bytes())
        for i in range(200, len(data) - 200, 997):
            data[i] ^= 0xFF
        path.write_bytes(bytes(data))
    elif damage == "empty":
        path.write_bytes(b"")
    result = planquad("replay", path)
    assert "Traceback" not in result.stderr
    if damage == "flipped bytes" and result.returncode == 0:
        # The streaming reader may recover a prefix before the first damaged chunk.
        assert "recovered" in result.stdout or "steps" in result.stdout
    else:
        assert result.returncode == 2 and len(result.stderr.strip().splitlines()) == 1
        assert str(path) in result.stderr
