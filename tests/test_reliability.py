"""Interrupted, killed, long, starved and numerically failing runs lose nothing (issue 8)."""

import json
import resource
import signal
import subprocess
import sys
import time

import pytest
from mcap.reader import make_reader

from conftest import REPO
from planquad.logs.reader import read_log

LONG = """\
name: long
duration: 2000.0
trajectory: {type: circle}
plant: {mass: 0.5, gravity: 1.05, inertia: 1.7, arm: 1.01, actuator: {time_constant: 0.001, gain: 0.995}}
"""


def start_run(scenario, log, **kwargs):
    return subprocess.Popen([sys.executable, "-m", "planquad.cli", "run", str(scenario), "--log", str(log)],
                            cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            **kwargs)


def wait_for_steps(log, minimum_bytes=300_000, timeout=30.0):
    """Until the log on disk holds some finished chunks: the run is simulating."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if log.exists() and log.stat().st_size > minimum_bytes:
            return
        time.sleep(0.02)
    raise AssertionError("the run never got going")


@pytest.mark.parametrize("signum, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_signal_ends_the_run_within_a_second_with_a_finished_log(tmp_path, signum, code):
    scenario, log = tmp_path / "long.yaml", tmp_path / "long.mcap"
    scenario.write_text(LONG)
    process = start_run(scenario, log)
    wait_for_steps(log)
    process.send_signal(signum)
    sent = time.monotonic()
    out, err = process.communicate(timeout=10)
    assert time.monotonic() - sent < 1.0
    assert process.returncode == code
    assert f"interrupted by {signal.Signals(signum).name}" in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1
    with open(log, "rb") as f:      # the normal (seeking) reader: the file is finished
        reader = make_reader(f)
        steps = sum(1 for _ in reader.iter_messages(topics=["/planquad/step"]))
        summary = [json.loads(m.data) for _, _, m in reader.iter_messages(topics=["/planquad/summary"])]
    assert summary[0]["outcome"] == "interrupted" and summary[0]["steps"] == steps > 0


def test_sigkill_loses_at_most_the_last_chunk_and_replay_recovers(tmp_path):
    scenario, log = tmp_path / "long.yaml", tmp_path / "long.mcap"
    scenario.write_text(LONG)
    process = start_run(scenario, log)
    wait_for_steps(log, minimum_bytes=2_000_000)
    process.kill()
    process.wait(timeout=10)
    steps = read_log(log).steps
    assert len(steps) > 1000 and read_log(log).summary is None
    # Consecutive steps from 0: nothing lost but the tail.
    assert steps.t[0] == 0.0 and abs(steps.t[-1] - (len(steps) - 1) * 1e-3) < 1e-9
    result = subprocess.run([sys.executable, "-m", "planquad.cli", "replay", str(log)], cwd=REPO,
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 0 and f"recovered {len(steps)} steps" in result.stdout


def _peak_rss_kb(scenario, log) -> int:
    code = ("import resource, sys; from planquad.cli import main; rc = main(sys.argv[1:]); "
            "print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss); sys.exit(rc)")
    result = subprocess.run([sys.executable, "-c", code, "run", str(scenario), "--log", str(log)],
                            cwd=REPO, capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    return int(result.stdout.strip().splitlines()[-1])


def test_memory_does_not_grow_with_the_run(tmp_path):
    short, long = tmp_path / "short.yaml", tmp_path / "long.yaml"
    short.write_text(LONG.replace("2000.0", "20.0"))
    long.write_text(LONG.replace("2000.0", "200.0"))
    rss_short = _peak_rss_kb(short, tmp_path / "short.mcap")
    rss_long = _peak_rss_kb(long, tmp_path / "long.mcap")
    assert len(read_log(tmp_path / "long.mcap").steps) == 200_000
    assert rss_long <= 1.10 * rss_short, (rss_short, rss_long)


def test_a_full_disk_gives_a_clear_error_and_no_complete_looking_log(tmp_path):
    scenario, log = tmp_path / "s.yaml", tmp_path / "s.mcap"
    scenario.write_text(LONG.replace("2000.0", "20.0"))

    def small_files():
        resource.setrlimit(resource.RLIMIT_FSIZE, (1_000_000, 1_000_000))

    process = start_run(scenario, log, preexec_fn=small_files)
    out, err = process.communicate(timeout=60)
    assert process.returncode == 1
    assert "cannot write the log" in err and "File too large" in err and "Traceback" not in err
    assert not log.exists()
    incomplete = tmp_path / "s.mcap.incomplete"
    assert incomplete.exists() and 0 < len(read_log(incomplete).steps) < 20_000


def test_two_runs_at_once_to_different_logs_both_succeed(tmp_path):
    scenario = tmp_path / "s.yaml"
    scenario.write_text(LONG.replace("2000.0", "20.0"))
    runs = [start_run(scenario, tmp_path / f"{k}.mcap") for k in range(2)]
    for process in runs:
        process.communicate(timeout=60)
        assert process.returncode == 0
    a, b = (read_log(tmp_path / f"{k}.mcap") for k in range(2))
    assert len(a.steps) == len(b.steps) == 20_000 and (a.steps.x == b.steps.x).all()


def test_diverging_plant_is_reported_at_the_first_mujoco_warning_with_the_state(tmp_path):
    scenario, log = tmp_path / "wild.yaml", tmp_path / "wild.mcap"
    scenario.write_text("duration: 2.0\nplant: {mass: 0.5, inertia: 0.001, actuator: "
                        "{time_constant: 0.05, gain: 1.0}}\ncontroller: {Q: [1000, 1000, 1000, 1000, "
                        "1000, 1000], R: [0.001, 0.001]}\nabort: {position_error: 1.0e300}\n")
    result = subprocess.run([sys.executable, "-m", "planquad.cli", "run", str(scenario), "--log", str(log)],
                            cwd=REPO, capture_output=True, text=True, timeout=60)
    assert result.returncode == 1
    assert "Nan, Inf or huge value in QACC" in result.stderr and "x = [" in result.stderr
    assert "WARNING" not in result.stdout           # MuJoCo's own print is captured
    logged = read_log(log)
    assert logged.summary["outcome"] == "diverged" and len(logged.steps) == logged.summary["steps"]
    assert all(abs(v) < 1e10 for v in logged.steps.x.ravel())


def test_forced_unflyable_reference_stops_where_it_becomes_singular(tmp_path):
    scenario, log = tmp_path / "fast.yaml", tmp_path / "fast.mcap"
    scenario.write_text("duration: 5.0\ntrajectory: {type: circle, radius: 2.0, period: 6.283185307179586}\n"
                        "controller: {feedback: none}\nabort: {position_error: 1.0e300}\n")
    result = subprocess.run([sys.executable, "-m", "planquad.cli", "run", str(scenario), "--log", str(log),
                             "--force"], cwd=REPO, capture_output=True, text=True, timeout=60)
    assert result.returncode == 1 and "Traceback" not in result.stderr
    assert "free fall" in result.stderr and "met mid-run" in result.stderr
    logged = read_log(log)
    assert 0 < len(logged.steps) <= 524     # the lift 1 - 2 sin t reaches 0 at t = 0.5236 s
