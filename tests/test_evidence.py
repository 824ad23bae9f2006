"""A log is evidence (end to end): hostile logs never crash or read outside, verify proves the
whole log, outputs are never written through links or shared between runs."""

import pathlib
import subprocess
import sys

import numpy as np
import pytest

from conftest import REPO, planquad
from planquad.logs.reader import read_log
from planquad.logs.writer import RunLogWriter

SCENARIO = """\
name: evidence
duration: 1.0
plant: {mass: 0.5, gravity: 1.05, inertia: 1.7, arm: 1.01, actuator: {time_constant: 0.001, gain: 0.995}}
"""


@pytest.fixture(scope="module")
def genuine(tmp_path_factory) -> pathlib.Path:
    folder = tmp_path_factory.mktemp("evidence")
    (folder / "evidence.yaml").write_text(SCENARIO)
    log = folder / "evidence.mcap"
    assert planquad("run", folder / "evidence.yaml", "--log", log).returncode == 0
    return log


def forge(source: pathlib.Path, target: pathlib.Path, *, steps=None, summary=None, attachments=None,
          metadata=None) -> pathlib.Path:
    """A copy of a log through the writer, with some of its parts replaced."""
    log = read_log(source)
    parts = {**log.attachments, **(attachments or {})}
    with RunLogWriter(target, scenario_name=log.metadata["planquad"]["scenario"],
                      scenario_text=parts.pop("scenario.yaml").decode(), model_xml=parts.pop("model.xml").decode(),
                      model_mjb=parts.pop("model.mjb"), reference_path=np.zeros((2, 2)), arm=1.0,
                      metadata={k: v for k, v in {**log.metadata["planquad"], **(metadata or {})}.items()
                                if k != "scenario"}, attachments=parts) as writer:
        writer.write_block(log.steps if steps is None else steps)
        writer.write_summary(log.summary if summary is None else summary)
    return target


def one_line(result) -> str:
    assert "Traceback" not in result.stderr, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    return lines[0]


def test_a_genuine_log_is_proved_whole(genuine):
    result = planquad("replay", genuine, "--verify")
    assert result.returncode == 0, result.stderr
    assert "its summary re-derived, its model rebuilt from its scenario" in result.stdout


def test_a_forged_summary_fails_verify_naming_the_field(genuine, tmp_path):
    summary = read_log(genuine).summary
    forged = {**summary, "error": {**summary["error"], "max_position_error": 0.001}}
    result = planquad("replay", forge(genuine, tmp_path / "f.mcap", summary=forged), "--verify")
    assert result.returncode == 1
    assert "summary.error.max_position_error: logged 0.001" in one_line(result)
    claimed = {**summary, "outcome": "diverged", "reason": "made up"}
    result = planquad("replay", forge(genuine, tmp_path / "g.mcap", summary=claimed), "--verify")
    assert result.returncode == 1 and "summary.outcome" in one_line(result)


def test_a_swapped_scenario_fails_verify(genuine, tmp_path):
    nominal = SCENARIO.replace("plant: {mass: 0.5, gravity: 1.05, inertia: 1.7, arm: 1.01, ", "plant: {")
    result = planquad("replay", forge(genuine, tmp_path / "s.mcap", attachments={"scenario.yaml": nominal.encode()}),
                      "--verify")
    assert result.returncode == 2 and "does not match the plant its scenario describes" in one_line(result)


def test_mutated_model_binaries_never_reach_mujoco(genuine, tmp_path):
    """The attack that crashed MuJoCo (one int32 of the MJB changed) is now a one-line refusal,
    and render never reads the MJB at all."""
    mjb = bytearray(read_log(genuine).attachments["model.mjb"])
    rng = np.random.default_rng(7)
    for trial in range(6):
        mutated = bytearray(mjb)
        at = int(rng.integers(64, len(mjb) - 4)) // 4 * 4
        mutated[at:at + 4] = int(rng.integers(-2**31, 2**31)).to_bytes(4, "little", signed=True)
        log = forge(genuine, tmp_path / f"m{trial}.mcap", attachments={"model.mjb": bytes(mutated)})
        result = planquad("replay", log, "--verify")
        assert result.returncode == 2 and "model.mjb" in one_line(result), result.returncode


def test_a_log_naming_a_file_outside_itself_reads_nothing(genuine, tmp_path):
    hostile = SCENARIO + "trajectory: {type: csv, file: /etc/passwd}\n"
    result = planquad("replay", forge(genuine, tmp_path / "r.mcap", attachments={"scenario.yaml": hostile.encode()}),
                      "--verify")
    line = one_line(result)
    assert result.returncode == 2 and "which the log does not carry" in line and "root:" not in result.stdout + line
    escaping = forge(genuine, tmp_path / "e.mcap", attachments={"files/../../x.csv": b"t,X,Z\n"})
    assert "points outside its folder" in one_line(planquad("replay", escaping, "--verify"))


def test_verify_re_simulates_only_as_far_as_the_log(genuine, tmp_path):
    """A log claiming a 1e5 s scenario (1e8 steps, the limit) but holding 1000 steps is checked in seconds."""
    long = SCENARIO.replace("duration: 1.0", "duration: 100000.0")
    log = forge(genuine, tmp_path / "long.mcap", attachments={"scenario.yaml": long.encode()})
    result = planquad("replay", log, "--verify", timeout=60)
    assert result.returncode == 1 and "the log holds 1000 steps" in one_line(result)


def test_logs_are_never_written_through_links_or_over_folders(tmp_path):
    (tmp_path / "s.yaml").write_text(SCENARIO)
    target = tmp_path / "victim.txt"
    link = tmp_path / "link.mcap"
    link.symlink_to(target)                                  # dangling
    for force in ([], ["--force"]):
        result = planquad("run", tmp_path / "s.yaml", "--log", link, *force)
        assert result.returncode == 2 and "symbolic link" in one_line(result)
    assert not target.exists()
    folder = tmp_path / "folder.mcap"
    folder.mkdir()
    result = planquad("run", tmp_path / "s.yaml", "--log", folder, "--force")
    assert result.returncode == 2 and "not a regular file" in one_line(result)
    assert folder.is_dir() and not (tmp_path / "folder.mcap.incomplete").exists()


def test_two_runs_to_one_log_never_share_the_file(tmp_path):
    (tmp_path / "s.yaml").write_text(SCENARIO.replace("duration: 1.0", "duration: 3.0"))
    log = tmp_path / "one.mcap"
    runs = [subprocess.Popen([sys.executable, "-m", "planquad.cli", "run", tmp_path / "s.yaml", "--log", log],
                             cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
            for _ in range(2)]
    codes = sorted(run.wait(timeout=120) for run in runs)
    assert codes == [0, 2]                                   # one wrote it, the other was refused
    assert planquad("replay", log, "--verify").returncode == 0


@pytest.mark.parametrize("model, message", [
    ('<mujoco><worldbody><replicate count="10000000"><body/></replicate></worldbody></mujoco>',
     "<replicate> is not accepted"),
    ('<mujoco><include file="/etc/passwd"/></mujoco>', "<include> is not accepted"),
    ('<!DOCTYPE m [<!ENTITY a "aaaa">]><mujoco/>', "DTD or entity"),
    ('<mujoco><asset><texture name="t" builtin="flat" width="100000" height="100000"/></asset></mujoco>',
     "expected a whole number of pixels up to 4096"),
    ('<mujoco><size memory="20G"/></mujoco>', '<size memory="20G">: at most 1024 MiB'),
    ('<mujoco><size nconmax="2000000000"/></mujoco>', "at most 100000"),
    ('<mujoco><custom><numeric name="n" size="2000000000"/></custom></mujoco>', "at most 100000"),
    ('<mujoco><asset><hfield name="h" nrow="60000" ncol="60000" size="1 1 1 1"/></asset></mujoco>',
     "at most 16777216 samples"),
    ('<mujoco><asset><mesh name="m" builtin="plate" params="100000 100000"/></asset></mujoco>',
     "each parameter at most 64"),
])
def test_model_files_that_read_outside_or_explode_are_refused_before_mujoco(tmp_path, model, message):
    (tmp_path / "bomb.xml").write_text(model)
    (tmp_path / "s.yaml").write_text("duration: 1.0\nmodel_file: bomb.xml\n")
    result = planquad("check", tmp_path / "s.yaml", timeout=30)
    assert result.returncode == 2 and message in one_line(result)


@pytest.mark.parametrize("option, message", [
    (["--fps", "1e9"], "fps: expected a number in (0, 240]"),
    (["--width", "100000"], "from 2 to 4096"),
])
def test_render_refuses_sizes_that_would_exhaust_memory(genuine, tmp_path, option, message):
    result = planquad("render", genuine, "-o", tmp_path / "v.mp4", "--no-progress", *option)
    assert result.returncode == 2 and message in one_line(result)


def test_a_log_the_disk_cannot_hold_is_refused_before_any_work(tmp_path, monkeypatch):
    import shutil

    import planquad
    import planquad.experiments.run as run

    scenario = planquad.parse_scenario(SCENARIO)
    monkeypatch.setattr(run.shutil, "disk_usage", lambda _: shutil._ntuple_diskusage(10**9, 10**9 - 1000, 1000))
    with pytest.raises(planquad.PlanquadError, match=r"takes about 0.0003 GB and .* has 1e-06 GB free"):
        planquad.fly(scenario, log=tmp_path / "big.mcap")
    assert not (tmp_path / "big.mcap").exists()


def test_a_video_cut_short_by_a_file_size_limit_is_an_error_not_a_success(genuine, tmp_path):
    import resource

    def limit():
        resource.setrlimit(resource.RLIMIT_FSIZE, (10_000, 10_000))

    result = subprocess.run([sys.executable, "-m", "planquad.cli", "render", str(genuine), "-o",
                             str(tmp_path / "v.mp4"), "--no-progress"], cwd=REPO, capture_output=True, text=True,
                            timeout=120, preexec_fn=limit)
    assert result.returncode == 2 and "incomplete or unreadable" in one_line(result)
    assert not (tmp_path / "v.mp4").exists() and not list(tmp_path.glob(".*partial*"))
