"""`planquad replay`: what a log holds, bit-exact re-simulation, damaged logs."""

import dataclasses
import pathlib
import subprocess
import sys

import numpy as np
import pytest

from conftest import REPO, logged_run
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
    return logged_run(tmp_path_factory.mktemp("replay"), "small_b", SCENARIO)


def _reference_path() -> np.ndarray:
    """The reference line SCENARIO's log draws in /scene, as `planquad run` samples it."""
    from planquad.experiments.run import REFERENCE_PATH_POINTS
    from planquad.sim.plant import default_vehicle
    from planquad.scenario.loader import parse_scenario

    scenario = parse_scenario(SCENARIO, source="small_b.yaml", defaults=default_vehicle())
    t = np.linspace(0.0, scenario.duration, REFERENCE_PATH_POINTS)
    return scenario.trajectory.flat(t, 0)[..., 0]


def _rewrite(source: pathlib.Path, target: pathlib.Path, change, reference_path=None, arm=1.01) -> None:
    """Copy a log through the writer, letting `change` edit the steps."""
    log = read_log(source)
    with RunLogWriter(target, scenario_name=log.metadata["planquad"]["scenario"],
                      scenario_text=log.attachments["scenario.yaml"].decode(),
                      model_xml=log.attachments["model.xml"].decode(),
                      model_mjb=log.attachments["model.mjb"],
                      reference_path=_reference_path() if reference_path is None else reference_path,
                      arm=arm, metadata={k: v for k, v in log.metadata["planquad"].items()
                                         if k != "scenario"}) as writer:
        writer.write_block(change(log.steps))
        writer.write_summary(log.summary)


def test_replay_describes_the_log(case_log):
    result = planquad("replay", case_log)
    assert result.returncode == 0, result.stderr
    for text in ("2000 steps", "outcome: completed", "max position error", "model.mjb", "mujoco"):
        assert text in result.stdout


def test_replay_shows_the_saturated_steps_and_warnings_run_printed(tmp_path):
    """`replay LOG` printed the errors but not the saturated count nor the summary's warnings
    (a rotor saturated on 12 % of the steps read like a clean run)."""
    (tmp_path / "sat.yaml").write_text(SCENARIO.replace("gain: 0.995}", "gain: 0.995, thrust_max: 0.3}")
                                       .replace("duration: 2.0", "duration: 0.2"))
    log = tmp_path / "sat.mcap"
    ran = planquad("run", tmp_path / "sat.yaml", "--log", log, "--force")
    assert ran.returncode == 0, ran.stderr
    result = planquad("replay", log)
    assert result.returncode == 0, result.stderr
    saturated = read_log(log).summary["error"]["saturated_steps"]
    assert saturated > 0 and f"; steps with a saturated rotor: {saturated}" in result.stdout
    warned = [line.strip() for line in ran.stdout.splitlines() if line.strip().startswith("warning: a rotor saturated")]
    assert warned and all(f"  {w}" in result.stdout for w in warned)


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
    result = planquad("replay", tmp_path / "copy.mcap", "--verify")
    assert result.returncode == 0, result.stderr
    assert "every other record equal to the log this run writes" in result.stdout


def test_a_copy_drawing_another_reference_fails_verify_naming_the_channel(case_log, tmp_path):
    _rewrite(case_log, tmp_path / "copy.mcap", lambda steps: steps, reference_path=np.zeros((2, 2)))
    result = planquad("replay", tmp_path / "copy.mcap", "--verify")
    assert result.returncode == 1 and "its '/scene' messages (1) are not those its steps give" in result.stderr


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


OLD_LOGS = REPO / "tests" / "data" / "v0.1.0"    # written by planquad 0.1.0 under MuJoCo 4.0.1, AVX-512 numpy


@pytest.mark.parametrize("name", ["v010_case_b", "v010_step_disturbed", "v010_adaptive"])
def test_logs_of_an_older_version_get_a_version_answer_and_reproduce_within_a_tolerance(name):
    """Case B (continuous, native law), a step-sampled run with integral action, wind and sensor
    noise, and a continuous adaptive run. They record neither their CPU kernels nor scipy:
    on a machine like the one that wrote them (MuJoCo 4.0.1, AVX-512) the first two verify
    bit for bit; anywhere else verify says which environment they need (exit 3), never that
    they were forged. The adaptive law's reference for the estimated gravity has been summed
    differently since, so that log differs in the last bits everywhere. With --tolerance all
    three reproduce to a few ulps on any supported machine."""
    import mujoco

    log = OLD_LOGS / f"{name}.mcap"
    assert read_log(log).metadata["planquad"]["planquad"] == "0.1.0"
    described = planquad("replay", log)
    assert described.returncode == 0 and "1000 steps" in described.stdout
    result = planquad("replay", log, "--verify")
    if result.returncode == 0:
        assert name != "v010_adaptive" and mujoco.__version__ == "4.0.1"
        assert "verified: all 1000 logged steps reproduced bit for bit" in result.stdout
    else:
        assert result.returncode == 3, result.stderr
        (line,) = result.stderr.strip().splitlines()
        assert "cannot be proved bit for bit here" in line and "not what its scenario flew" not in line
        assert "does not record its scipy, platform, numpy kernels, OpenBLAS kernels, C library" in line
        if mujoco.__version__ != "4.0.1":
            assert f"MuJoCo 4.0.1 (here {mujoco.__version__})" in line and "pip install mujoco==4.0.1" in line
    measured = planquad("replay", log, "--verify", "--tolerance", "1e-9")
    assert measured.returncode == 0, measured.stderr
    assert "all 1000 logged steps" in measured.stdout
    assert "reproduced within 1e-09 (not bit for bit)" in measured.stdout or "bit for bit" in measured.stdout
