"""A first SIGINT stops a sweep inside the block the C loop over physics steps is running.

signals.py's handler only sets a flag, and the sampled engine looked at it between blocks: a
1,000-plant sweep's block is 2,000 steps of 1,000 plants (40-50 s here), so the first Ctrl-C
waited for the rest of it. The loop now polls stop() between the C loop's calls (every
LOOP_CALL_STEPS mj_steps, where Python's handlers run) and drops the block it is in: what is
kept (the table, the checkpoint) ends on the block's start, as before, and resumes to the table
an uninterrupted sweep writes, byte for byte.
"""

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from conftest import REPO
from planquad.experiments.sweep import run_sweep
from planquad.experiments.sweep_evidence import load_checkpoint
from planquad.experiments.sweep_outputs import read_table, write_csv
from planquad.scenario.loader import parse_scenario
from planquad.sim import sampled
from planquad.sim.native import loop as native_loop
from planquad.sim.plant import default_vehicle
from sweep_resume import resumed_to_the_whole_table

# 40 plants: LOOP_CALL_STEPS // 40 = 500 steps a C call, four calls a block, two blocks.
SWEEP = """\
name: first_sigint
duration: 4.0
plant: {mass: 0.5, actuator: {time_constant: 0.002}}
controller: {feedback: lqr, sampling: step}
disturbances: [{type: random_force, std: [0.02, 0.02], seed: 1}]
sweep: {samples: 40, seed: 3, vary: {plant.mass: {uniform: [0.4, 0.6]}, disturbances.seed: {integers: [0, 9]}}}
"""
CALLS_A_BLOCK = 2000 // (sampled.LOOP_CALL_STEPS // 40)


LOSS_AT_2S = "  - {type: rotor_loss, rotor: 1, fraction: 0.2, at: 2.0}\n"


@pytest.fixture(scope="module")
def uninterrupted():
    """SWEEP flown without a stop: the table each stop of it here resumes to (the command's
    results.csv is its write_csv, byte for byte)."""
    s = parse_scenario(SWEEP, source="s.yaml", defaults=default_vehicle())
    return run_sweep(s, s.sweep, shard_size=40)


def _stopped(s, shard_size, calls_before_stop, monkeypatch):
    """run_sweep of s with stop() true once the C loop was called calls_before_stop times: the
    cut sweep and the calls' (k0, k1)."""
    calls = []
    run = native_loop.NativeLoop.run

    def counted(self, k0, k1):
        calls.append((k0, k1))
        return run(self, k0, k1)

    monkeypatch.setattr(native_loop.NativeLoop, "run", counted)
    cut = run_sweep(s, s.sweep, shard_size=shard_size, stop=lambda: len(calls) >= calls_before_stop)
    monkeypatch.setattr(native_loop.NativeLoop, "run", run)
    return cut, calls


@pytest.mark.parametrize("calls_before_stop, start, loss", [(2, 0, False), (6, 2000, True)])
def test_a_stop_inside_a_block_drops_it_and_resumes_to_the_uninterrupted_table(tmp_path, monkeypatch, uninterrupted,
                                                                              calls_before_stop, start, loss):
    """stop() turns true while a block's second C call runs (the first block's; the second's, which
    starts at a rotor loss): no further call is made, the checkpoint is the block's start (its
    metrics those of the blocks before, the loss not yet applied), and the sweep resumed from it
    writes the uninterrupted sweep's table byte for byte."""
    text = SWEEP.replace("disturbances: [{type: random_force, std: [0.02, 0.02], seed: 1}]\n",
                         "disturbances:\n  - {type: random_force, std: [0.02, 0.02], seed: 1}\n"
                         + (LOSS_AT_2S if loss else ""))
    s = parse_scenario(text, source="s.yaml", defaults=default_vehicle())
    whole = run_sweep(s, s.sweep, shard_size=40) if loss else uninterrupted     # without the loss: SWEEP's
    cut, calls = _stopped(s, 40, calls_before_stop, monkeypatch)
    assert len(calls) == calls_before_stop and calls_before_stop % CALLS_A_BLOCK != 0, calls   # inside a block
    assert set(cut.columns["status"]) == {"interrupted"}
    flight = cut.checkpoint.interrupted[0].checkpoint
    assert int(flight["start"]) == start and (flight["stats.steps"] == start).all()
    if loss:        # the loss is applied where the resumed loop starts its block
        assert (flight["gains"][:, 0] == flight["gains"][:, 1]).all()
    resumed_to_the_whole_table(whole, cut, s, 40, tmp_path)


MPC_SWEEP = """\
name: first_sigint_mpc
duration: 1.0
plant: {mass: 0.5}
controller: {feedback: mpc, rate: 100}
sweep: {samples: 12, seed: 3, vary: {plant.mass: {uniform: [0.4, 0.6]}}}
"""


def test_a_stop_between_the_mpcs_ticks_drops_the_block_and_resumes(tmp_path, monkeypatch):
    """The MPC's held steps: the C loop returns at each control tick (sim.native.held), where the
    stop is polled too; stopped at its fifth call, the shard is back at step 0 and resumes to the
    uninterrupted table byte for byte."""
    s = parse_scenario(MPC_SWEEP, source="s.yaml", defaults=default_vehicle())
    whole = run_sweep(s, s.sweep, shard_size=12)
    cut, calls = _stopped(s, 12, 5, monkeypatch)
    assert len(calls) == 5, calls
    flight = cut.checkpoint.interrupted[0].checkpoint
    assert int(flight["start"]) == 0 and set(cut.columns["status"]) == {"interrupted"}
    resumed_to_the_whole_table(whole, cut, s, 12, tmp_path)


def test_the_python_and_per_step_paths_poll_inside_a_block_too():
    """Without the C loop (the native per-step path, the Python law) the same: stopped after as
    many steps as one C call takes, the loop is back at its block's start, bit for bit."""
    from planquad.experiments.assemble import initial_state, law_for, plant_for
    from planquad.experiments.sweep import sample_groups

    s = parse_scenario(SWEEP, source="s.yaml", defaults=default_vehicle())
    values = s.sweep.draw()
    samples, _ = sample_groups(s, s.sweep.fields, values, range(len(values)))
    for native, loop in ((True, False), (False, None)):
        law = law_for(samples[0])
        flying = sampled.SampledLoop([plant_for(x, law, artefacts=False) for x in samples], law,
                                     initial_state(samples[0]), max_position_error=s.abort_position_error,
                                     disturbances=[x.disturbances for x in samples], record=False,
                                     native=native, loop=loop, warning_field=s.warning_field)
        assert flying.loop is None and (flying.native is None) == (not native)
        start = flying.checkpoint()
        polls = []

        def stop():
            polls.append(getattr(flying, "done", 0))
            return len(polls) >= 2          # the block's start, then one C call's worth of steps in

        assert flying.run(s.n_steps, lambda block: None, stop=stop) == "interrupted"
        assert polls[-1] == sampled.LOOP_CALL_STEPS // 40 and flying.start == 0, (native, polls)
        after = flying.checkpoint()
        assert start.keys() == after.keys()
        for name, value in start.items():
            a, b = np.asarray(value), np.asarray(after[name])      # bit for bit (NaN where NaN)
            assert a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes(), (native, name)


DRIVER = """\
import pathlib, sys, time
from planquad.experiments import signals
from planquad.sim.native import loop as native_loop

calls, ready = pathlib.Path(sys.argv[1]), pathlib.Path(sys.argv[2])
run = native_loop.NativeLoop.run

def counted(self, k0, k1):
    n = int(calls.read_text()) + 1 if calls.exists() else 1
    calls.write_text(str(n))
    if n == 1:          # the first block is in the C loop: hold its first call until the SIGINT came
        ready.write_text("in the first block")
        deadline = time.monotonic() + 60
        while signals.received() is None and time.monotonic() < deadline:
            time.sleep(0.01)
    return run(self, k0, k1)

native_loop.NativeLoop.run = counted
from planquad.cli import main
sys.exit(main(sys.argv[3:]))
"""


def test_a_first_sigint_ends_the_sweep_in_its_first_block_with_its_outputs(tmp_path, uninterrupted):
    """A real SIGINT from this process while the sweep's C loop runs its first block: the loop
    makes no C call after the one the signal came in (four a block), exit 130, one line on
    stderr, the table reads back with every row 'interrupted', and --resume finishes it to the
    uninterrupted sweep's table."""
    (tmp_path / "s.yaml").write_text(SWEEP)
    (tmp_path / "driver.py").write_text(DRIVER)
    env = {k: v for k, v in os.environ.items() if k not in ("PLANQUAD_PROGRESS", "PLANQUAD_STEP_LOOP")}
    process = subprocess.Popen([sys.executable, tmp_path / "driver.py", tmp_path / "calls", tmp_path / "ready",
                                "sweep", tmp_path / "s.yaml", "-o", tmp_path / "cut"], cwd=REPO,
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    try:
        deadline = time.monotonic() + 120
        while not (tmp_path / "ready").exists() and process.poll() is None and time.monotonic() < deadline:
            time.sleep(0.02)
        assert (tmp_path / "ready").exists(), process.communicate()
        process.send_signal(signal.SIGINT)
        _, err = process.communicate(timeout=120)
    finally:
        if process.poll() is None:
            process.kill()
    assert process.returncode == 130, err
    assert int((tmp_path / "calls").read_text()) == 1 < CALLS_A_BLOCK
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("planquad: sweep interrupted by SIGINT: 40 samples not "
                                                   "finished"), err
    table = read_table(tmp_path / "cut" / "results.parquet")
    assert list(table["status"]) == ["interrupted"] * 40
    s = parse_scenario(SWEEP, source="s.yaml", defaults=default_vehicle())
    resume = load_checkpoint(tmp_path / "cut", s, s.sweep)[0]
    assert int(resume.interrupted[0].checkpoint["start"]) == 0
    resumed = subprocess.run([sys.executable, "-m", "planquad.cli", "sweep", tmp_path / "s.yaml", "-o",
                              tmp_path / "cut", "--resume"], cwd=REPO, capture_output=True, text=True, env=env)
    assert resumed.returncode == 0, resumed.stderr
    write_csv(uninterrupted, tmp_path / "whole.csv")
    assert (tmp_path / "cut" / "results.csv").read_bytes() == (tmp_path / "whole.csv").read_bytes()
