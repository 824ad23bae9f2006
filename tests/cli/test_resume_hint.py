"""The line an interrupted sweep prints names the command that resumes it.

A new user's finding (user33): `planquad sweep case_b_monte_carlo.yaml -o DIR --samples 200`, stopped by
Ctrl-C, printed `... resumes it: planquad sweep case_b_monte_carlo.yaml -o DIR --resume`; that command,
run as printed, was refused ("the checkpoint is of another sweep"), since it sweeps 1,000 samples. The
hint now carries every option that shapes the checkpoint's sweep (--samples, --seed, --shard-size, --set)
or lets its scenario load (--trust, --trust-code, --allow-files).
"""
import os
import shlex
import signal
import subprocess
import sys
import time

from planquad.cli.app import _parser, _resume_command

SCENARIO = """\
duration: 10.0
plant: {mass: 0.5, gravity: 1.05, inertia: 1.7, arm: 1.01, actuator: {time_constant: 0.001, gain: 0.995}}
sweep: {samples: 1000, seed: 0, vary: {plant.mass: {uniform: [0.4, 0.6]}}}
"""


def _parsed(words):
    return _parser().parse_args(words)


def test_the_hint_parses_back_to_the_same_sweep_with_resume():
    given = ["sweep", "my dir/s.yaml", "-o", "out dir", "--samples", "200", "--seed", "7", "--shard-size", "50",
             "--set", "plant.mass=0.6", "--set", "controller.Q=[1, 1, 1, 1, 1, 1]", "--trust", "examples.lqi",
             "--allow-files", "data", "--threads", "1"]
    args = _parsed(given)
    words = shlex.split(_resume_command(args))
    assert words[0] == "planquad"
    again = _parsed(words[1:])
    for name in ("scenario", "output", "samples", "seed", "shard_size", "overrides", "trust", "trust_code",
                 "allow_files"):
        assert getattr(again, name) == getattr(args, name), name
    assert again.resume and not args.resume


def test_the_hint_of_a_plain_sweep_is_the_plain_command():
    args = _parsed(["sweep", "scenarios/case_b_monte_carlo.yaml", "-o", "sweeps/mc"])
    assert _resume_command(args) == "planquad sweep scenarios/case_b_monte_carlo.yaml -o sweeps/mc --resume"


def test_the_printed_command_resumes_a_sweep_cut_by_sigint(tmp_path):
    """--samples 60 --shard-size 20 of a 1,000-sample file: SIGINT after the first shard, then the
    printed command, run as printed, finishes it to the table of the uninterrupted sweep."""
    (tmp_path / "s.yaml").write_text(SCENARIO)
    options = ["--samples", "60", "--shard-size", "20", "--set", "plant.inertia=1.6"]
    whole = subprocess.run([sys.executable, "-m", "planquad.cli", "sweep", "s.yaml", "-o", "whole", *options],
                           cwd=tmp_path, capture_output=True, text=True, timeout=180)
    assert whole.returncode == 0, whole.stderr
    errors = open(tmp_path / "stderr.txt", "w")
    run = subprocess.Popen([sys.executable, "-m", "planquad.cli", "sweep", "s.yaml", "-o", "cut", *options],
                           cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=errors,
                           env={**os.environ, "PLANQUAD_PROGRESS": "1"})
    deadline = time.monotonic() + 120
    while "20/60" not in (tmp_path / "stderr.txt").read_text() and time.monotonic() < deadline:
        time.sleep(0.02)                 # the first shard is done: the second is in flight
    run.send_signal(signal.SIGINT)
    assert run.wait(timeout=60) == 130
    line = next(text for text in (tmp_path / "stderr.txt").read_text().splitlines() if "resumes it: " in text)
    words = shlex.split(line.split("resumes it: ", 1)[1])
    assert words[:2] == ["planquad", "sweep"]
    resumed = subprocess.run([sys.executable, "-m", "planquad.cli", *words[1:]], cwd=tmp_path,
                             capture_output=True, text=True, timeout=180)
    assert resumed.returncode == 0, resumed.stderr
    assert (tmp_path / "cut" / "results.csv").read_bytes() == (tmp_path / "whole" / "results.csv").read_bytes()
