"""`planquad run` end to end, in a real subprocess: output, log, exit codes, bad input."""

import json
import pathlib

import pytest
from mcap.reader import make_reader

from conftest import planquad

SHORT = """\
name: short
duration: 1.0
trajectory: {type: circle}
plant: {mass: 0.5, gravity: 1.05, inertia: 1.7, arm: 1.01, actuator: {time_constant: 0.001, gain: 0.995}}
"""


def _steps(path: pathlib.Path) -> list[bytes]:
    with open(path, "rb") as f:
        return [m.data for _, c, m in make_reader(f).iter_messages(topics=["/planquad/step"])]


@pytest.fixture
def short(tmp_path) -> pathlib.Path:
    path = tmp_path / "short.yaml"
    path.write_text(SHORT)
    return path


def test_case_b_runs_prints_the_table_and_logs_every_step(tmp_path):
    log = tmp_path / "b.mcap"
    result = planquad("run", "scenarios/case_b.yaml", "--log", log)
    assert result.returncode == 0, result.stderr
    for text in ("case_b", "max |e|", "RMS e", "final e", "X [m]", "Z [m]", "theta [rad]",
                 "real-time factor", str(log)):
        assert text in result.stdout
    # The plain mcap reader with its protobuf decoder (steps) and JSON (the summary), no planquad.
    from mcap_protobuf.decoder import DecoderFactory

    with open(log, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        topics = {c.topic: summary.schemas[c.schema_id].name for c in summary.channels.values()}
        steps = [step for *_, step in reader.iter_decoded_messages(topics=["/planquad/step"])]
        final = [json.loads(m.data) for _, _, m in reader.iter_messages(topics=["/planquad/summary"])]
        attachments = {a.name for a in reader.iter_attachments()}
    assert topics == {"/planquad/step": "planquad.Step", "/planquad/summary": "planquad.Summary",
                      "/tf": "foxglove.FrameTransform", "/scene": "foxglove.SceneUpdate"}
    assert len(steps) == 20_000 and steps[-1].t == pytest.approx(19.999)
    assert final[0]["outcome"] == "completed" and final[0]["steps"] == 20_000
    assert 0.15 < final[0]["error"]["max_position_error"] < 0.22
    assert attachments == {"scenario.yaml", "model.xml", "model.mjb"}


def test_two_runs_give_identical_step_data(short, tmp_path):
    a, b = tmp_path / "a.mcap", tmp_path / "b.mcap"
    assert planquad("run", short, "--log", a).returncode == 0
    assert planquad("run", short, "--log", b).returncode == 0
    steps_a, steps_b = _steps(a), _steps(b)
    assert len(steps_a) == 1000 and steps_a == steps_b


def test_existing_log_is_not_overwritten_without_force(short, tmp_path):
    log = tmp_path / "x.mcap"
    log.write_bytes(b"precious")
    result = planquad("run", short, "--log", log)
    assert result.returncode == 2 and "--force" in result.stderr
    assert log.read_bytes() == b"precious"
    assert planquad("run", short, "--log", log, "--force").returncode == 0
    assert len(_steps(log)) == 1000


BAD = {
    "unknown key": ("duration: 1.0\ncontroler: {feedback: lqr}\n", ":2: controler: unknown field"),
    "negative mass": ("duration: 1.0\nplant:\n  mass: -0.5\n", ":3: plant.mass: expected"),
    "zero timestep": ("duration: 1.0\ntimestep: 0\n", ":2: timestep: expected"),
    "negative timestep": ("timestep: -0.001\n", ":1: timestep: expected"),
    "not YAML": ("duration: [1.0\n", "not valid YAML"),
    "wrong type": ("duration: 'long'\n", ":1: duration: expected"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_scenarios_exit_2_with_the_line_and_field(case, tmp_path):
    text, message = BAD[case]
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    result = planquad("run", path, "--log", tmp_path / "bad.mcap")
    assert result.returncode == 2
    assert message in result.stderr and str(path) in result.stderr
    assert "Traceback" not in result.stderr and len(result.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "bad.mcap").exists()


def test_missing_scenario_file(tmp_path):
    result = planquad("run", tmp_path / "nope.yaml")
    assert result.returncode == 2 and "nope.yaml" in result.stderr and "Traceback" not in result.stderr


def test_unflyable_reference_is_refused_before_simulating(tmp_path):
    path = tmp_path / "fast.yaml"
    path.write_text("duration: 5.0\ntrajectory: {type: circle, radius: 2.0, period: 6.283185307179586}\n")
    result = planquad("run", path, "--log", tmp_path / "fast.mcap")
    assert result.returncode == 1
    # Lift 1 - 2 sin(t) first fails at asin(1/2) = 0.52360 s: the first stage-grid time (0.5 ms) after it.
    assert "free fall" in result.stderr and "t = 0.5240 s" in result.stderr
    assert "Traceback" not in result.stderr and not (tmp_path / "fast.mcap").exists()


def test_a_forced_unflyable_reference_says_so_in_the_output(short, tmp_path):
    """--force both overwrites and flies past the pre-flight check: a run it forced past the check
    says so (before, its output and summary read like a flyable one's); a flyable one does not."""
    limited = tmp_path / "limited.yaml"      # the nominal feedforward asks 0.5 N a rotor at hover
    limited.write_text(SHORT.replace("gain: 0.995}", "gain: 0.995, thrust_max: 0.3}"))
    forced = planquad("run", limited, "--log", tmp_path / "limited.mcap", "--force")
    assert forced.returncode == 0, forced.stderr
    assert ("warning: flown with --force past the pre-flight check, which refuses it: reference not flyable "
            "at t = 0.0000 s: rotor 1 feedforward thrust in N (above thrust_max = 0.3)") in forced.stdout
    plain = planquad("run", short, "--log", tmp_path / "short.mcap", "--force")
    assert plain.returncode == 0 and "pre-flight" not in plain.stdout


def test_a_diverging_run_still_renders_its_video(tmp_path):
    """`run --video` of a run that diverged wrote no video and said nothing of it (it rendered only
    after a completed run), when the steps it flew before diverging are what one wants to see."""
    path = tmp_path / "drift.yaml"
    path.write_text(SHORT.replace("duration: 1.0", "duration: 3.0")
                    + "controller: {feedback: none}\nabort: {position_error: 0.05}\n")
    video = tmp_path / "drift.mp4"
    result = planquad("run", path, "--log", tmp_path / "drift.mcap", "--video", video, "--fps", "5",
                      "--width", "64", "--height", "48", timeout=300)
    assert result.returncode == 1 and "diverged" in result.stderr and "Traceback" not in result.stderr
    assert f"video: {video}" in result.stdout and video.read_bytes()[4:8] == b"ftyp"


def test_diverging_run_exits_1_and_leaves_a_readable_log(tmp_path):
    path = tmp_path / "drift.yaml"
    path.write_text(SHORT.replace("duration: 1.0", "duration: 20.0")
                    + "controller: {feedback: none}\nabort: {position_error: 0.5}\n")
    log = tmp_path / "drift.mcap"
    result = planquad("run", path, "--log", log, "--log-encoding", "json")   # JSON steps, as before 0.7.0
    assert result.returncode == 1
    assert "diverged" in result.stderr and "exceeds abort.position_error = 0.5 m" in result.stderr
    assert "Traceback" not in result.stderr
    with open(log, "rb") as f:
        reader = make_reader(f)
        assert {c.topic: c.message_encoding for c in reader.get_summary().channels.values()}[
            "/planquad/step"] == "json"
        steps = [json.loads(m.data) for _, _, m in reader.iter_messages(topics=["/planquad/step"])]
        final = [json.loads(m.data) for _, _, m in reader.iter_messages(topics=["/planquad/summary"])]
    assert final[0]["outcome"] == "diverged" and final[0]["steps"] == len(steps) < 20_000


def test_help_is_fast_and_lists_run():
    result = planquad("--help")
    assert result.returncode == 0 and "run" in result.stdout


def test_terminal_tables_say_when_a_run_diverged_and_align_their_columns():
    from planquad.cli.text import _outcome, format_sweep

    assert _outcome({"outcome": "diverged", "steps": 4950, "timestep": 0.001}) == "diverged at 4.95 s"
    assert _outcome({"outcome": "completed", "steps": 1, "timestep": 0.001}) == "completed"
    text = format_sweep({"scenario": "s", "samples": 10, "flown": 10, "success_rate": 0.9, "engine": "local",
                         "rms_position_error_percentiles": {"p50": 0.01, "p90": 0.02, "p99": 0.03},
                         "max_position_error_percentiles": {"p50": 0.1, "p90": 0.2, "p99": 0.3},
                         "rms_position_error_cvar95": 0.035, "saturated_samples": 2}, 1.5, ["a.csv", "b.json"])
    lines = text.splitlines()
    assert "90.0% (9 of 10" in text and lines[-1] == "  written: a.csv, b.json" and "{" not in text
    # Every row's value starts in the same column, after its 28-character label.
    rows = lines[1:-1]
    assert len(rows) == 5 and all(row[29] == " " and row[30] != " " for row in rows)
