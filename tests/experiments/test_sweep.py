"""Monte Carlo and grid sweeps: sampling, rows equal to single runs, shards, Dask, outputs, bad specs."""

import dataclasses
import json
import os
import subprocess
import sys

import numpy as np
import pytest

import planquad
from conftest import REPO
from sweep_resume import resumed_to_the_whole_table
from planquad.errors import CheckpointError, ScenarioError
from planquad.sim.plant import default_vehicle
from planquad.logs.reader import read_log
from planquad.sim.records import StepBlock
from planquad.experiments.assemble import initial_state, law_for, plant_for
from planquad.experiments.run import run_loaded
from planquad.scenario.loader import parse_scenario
from planquad.experiments.sweep import run_shard, run_sweep, sample_yaml
from planquad.scenario.sweep_spec import SweepSpec
from planquad.experiments.sweep_outputs import read_table

BASE = """\
duration: 1.0
plant: {mass: 0.5, gravity: 1.05, inertia: 1.7, arm: 1.01, actuator: {time_constant: 0.001, gain: 0.995}}
"""
PAPER_WEIGHTS = "controller: {Q: [10, 10, 10, 10, 10, 10], R: [1, 1]}\n"
GRID = "sweep: {grid: {plant.mass: [0.4, 0.8], plant.inertia: [0.001, 1.9]}}\n"


def scenario(extra=""):
    return parse_scenario(BASE + extra, source="s.yaml", defaults=default_vehicle())


def same_table(a, b) -> bool:
    return list(a.columns) == list(b.columns) and all(
        np.array_equal(a.columns[k], b.columns[k], equal_nan=a.columns[k].dtype.kind == "f")
        for k in a.columns)


def cli(*args, timeout=180):
    return subprocess.run([sys.executable, "-m", "planquad.cli", *map(str, args)], cwd=REPO,
                          capture_output=True, text=True, timeout=timeout)


def test_same_seed_same_table_however_the_work_is_cut():
    s = scenario("sweep: {samples: 12, seed: 3, vary: {plant.mass: {uniform: [0.3, 1.2]}, "
                 "plant.inertia: {loguniform: [1.0, 3.0]}}}\n")
    a = run_sweep(s, s.sweep)
    assert (0.3 <= a.values[:, 0]).all() and (a.values[:, 0] <= 1.2).all()
    assert same_table(a, run_sweep(s, s.sweep, nthread=1, shard_size=5))
    assert same_table(a, run_sweep(s, s.sweep, shard_size=1))
    other = run_sweep(s, dataclasses.replace(s.sweep, seed=4))
    assert not np.array_equal(a.values, other.values)


def test_grid_rows_equal_single_planquad_runs_bit_for_bit(tmp_path):
    """The issue's test: each row of a 2-field grid, exported and flown by `planquad run`."""
    path = tmp_path / "grid.yaml"
    path.write_text(BASE + PAPER_WEIGHTS + "abort: {position_error: 0.5}\n" + GRID)
    out = tmp_path / "out"
    assert cli("sweep", path, "-o", out).returncode == 0
    table = read_table(out / "results.parquet")
    assert list(table["status"]) == ["diverged", "ok", "diverged", "ok"]
    for k in range(4):
        exported = cli("sweep", path, "-o", out, "--export-sample", k)
        assert exported.returncode == 0, exported.stderr
        log = tmp_path / f"sample-{k}.mcap"
        run = cli("run", out / f"sample-{k}.yaml", "--log", log)
        assert run.returncode == (1 if table["status"][k] == "diverged" else 0), run.stderr
        error = read_log(log).summary["error"]
        assert error["rms_position_error"] == table["rms_position_error"][k]
        assert error["max_position_error"] == table["max_position_error"][k]
        assert error["X"]["rms"] == table["rms_X"][k] and error["theta"]["rms"] == table["rms_theta"][k]
        assert error["saturated_steps"] == table["saturated_steps"][k]
        assert read_log(log).summary["steps"] == table["steps"][k]


@pytest.mark.parametrize("law", ["integral: true", "adaptation: true"])
def test_rows_equal_single_runs_with_integral_action_and_seeded_disturbances(tmp_path, law):
    s = scenario(f"abort: {{position_error: 0.5}}\ncontroller: {{{law}, Q: [10, 10, 10, 10, 10, 10], R: [1, 1]}}\n"
                 "disturbances:\n  - {type: random_force, std: [0.05, 0.05], seed: 1}\n"
                 "  - {type: sensor_noise, std: [0.001, 0.001, 0.001, 0.001, 0.001, 0.001]}\n"
                 "sweep: {grid: {plant.inertia: [0.001, 1.9], disturbances.seed: [1, 2]}}\n")
    result = run_sweep(s, s.sweep)
    assert result.columns["rms_position_error"][1] != result.columns["rms_position_error"][3]   # seeds matter
    for k in range(4):
        sample = parse_scenario(sample_yaml(s, result.fields, result.values[k], k), source="x.yaml",
                                defaults=default_vehicle())
        error = run_loaded(sample, log_path=tmp_path / f"{k}.mcap").summary["error"]
        assert error["rms_position_error"] == result.columns["rms_position_error"][k]
        assert error["peak_thrust"] == result.columns["peak_thrust"][k]


def test_sampled_data_law_is_close_to_the_continuous_run():
    s = scenario()
    sweep = run_sweep(s, SweepSpec(grid=(("plant.mass", (0.5,)),)))
    from planquad.sim.continuous import simulate

    blocks = []
    simulate(plant_for(s), law_for(s), n_steps=s.n_steps, x0=initial_state(s), max_position_error=10.0,
             sink=blocks.append)
    steps = StepBlock.concat(blocks)
    continuous_max = np.hypot(*(steps.x - steps.x_ref)[:, [0, 2]].T).max()
    assert abs(sweep.columns["max_position_error"][0] - continuous_max) < 0.01 * continuous_max + 1e-4


def test_a_diverging_sample_is_a_failed_row_not_a_crash():
    s = scenario("abort: {position_error: 0.5}\nsweep: {grid: {plant.inertia: [1.7, 0.001]}}\n")
    result = run_sweep(s, s.sweep)
    assert list(result.columns["status"]) == ["ok", "diverged"]
    assert np.isnan(result.columns["diverged_at"][0]) and result.columns["diverged_at"][1] > 0
    assert "mjWARN_BADQACC" in result.columns["reason"][1]
    assert result.summary()["success_rate"] == 0.5


@pytest.fixture(scope="module")
def dask_tables():
    """The same sweep on LocalClusters of 1 and 2 worker processes, started here."""
    pytest.importorskip("distributed")
    from planquad.experiments.cluster import open_client

    s = scenario("sweep: {samples: 6, seed: 5, vary: {plant.mass: {uniform: [0.3, 1.2]}}}\n")
    tables = {}
    for workers in (1, 2):
        with open_client(workers=workers) as client:
            tables[workers] = run_sweep(s, s.sweep, client=client, shard_size=2)
    return s, tables


def test_one_and_two_dask_workers_give_the_local_table(dask_tables):
    s, tables = dask_tables
    local = run_sweep(s, s.sweep)
    assert same_table(tables[1], tables[2]) and same_table(local, tables[2])
    assert not tables[2].lost


def crash_once_then_run(marker, scenario, fields, values, first, nthread=1, on_progress=None):
    """A shard whose first attempt kills its worker process (as an OOM kill would)."""
    if first == 2 and not os.path.exists(marker):
        open(marker, "w").close()
        os._exit(1)
    return run_shard(scenario, fields, values, first, nthread)


def always_crash(scenario, fields, values, first, nthread=1, on_progress=None):
    if first == 2:
        os._exit(1)
    return run_shard(scenario, fields, values, first, nthread)


def test_a_dead_worker_loses_only_its_shard_which_is_retried(tmp_path):
    pytest.importorskip("distributed")
    import functools

    import cloudpickle
    import dask

    from planquad.experiments.cluster import open_client

    cloudpickle.register_pickle_by_value(sys.modules[__name__])
    s = scenario("sweep: {samples: 6, seed: 5, vary: {plant.mass: {uniform: [0.3, 1.2]}}}\n")
    local = run_sweep(s, s.sweep)
    with dask.config.set({"distributed.scheduler.allowed-failures": 1}), open_client(workers=2) as client:
        retried = run_sweep(s, s.sweep, client=client, shard_size=2,
                            shard_function=functools.partial(crash_once_then_run, str(tmp_path / "m")))
        lost = run_sweep(s, s.sweep, client=client, shard_size=2, shard_function=always_crash, retries=1)
    assert same_table(local, retried) and not retried.lost
    assert list(lost.columns["status"][2:4]) == ["lost", "lost"] and len(lost.lost) == 1
    assert "samples 2..3" in lost.lost[0]
    for k in (0, 1, 4, 5):
        assert lost.columns["rms_position_error"][k] == local.columns["rms_position_error"][k]
    assert lost.summary()["lost"] == 2 and lost.summary()["flown"] == 4


@pytest.mark.parametrize("block, message", [
    ("{vary: {plant.mass: {uniform: [1.2, 0.3]}}}", "expected low < high"),
    ("{vary: {plant.mass: {normal: [1, -1]}}}", "standard deviation > 0"),
    ("{vary: {plant.mass: {loguniform: [0, 1]}}}", "loguniform needs low > 0"),
    ("{vary: {plant.mass: {integers: [3, 1]}}}", "integers needs whole numbers low <= high"),
    ("{vary: {disturbances.seed: {uniform: [0, 9]}}}", "a seed takes"),
    ("{vary: {plant..mass: {uniform: [0, 1]}}}", "expected a field path"),
    ("{samples: 0}", "sweep.samples"),
])
def test_bad_sweep_specs_are_refused_with_the_field(block, message):
    with pytest.raises(ScenarioError, match=message):
        scenario(f"sweep: {block}\n")


def test_a_field_the_scenario_has_not_is_refused_before_any_work_naming_it():
    s = scenario("sweep: {samples: 3, vary: {plant.color: {uniform: [0, 1]}}}\n")
    with pytest.raises(ScenarioError, match=r"^sweep sample 0: plant.color: unknown field \(expected one of: "
                                            r"mass, gravity, inertia, arm, actuator\)"):
        run_sweep(s, s.sweep)


def test_a_non_physical_sample_is_refused_before_any_work():
    s = scenario("sweep: {samples: 200, seed: 0, vary: {plant.mass: {normal: [0.1, 0.2]}}}\n")
    with pytest.raises(ScenarioError, match=r"sweep sample \d+: plant.mass = -"):
        run_sweep(s, s.sweep)
    seeds = scenario("sweep: {grid: {disturbances.seed: [1, 2]}}\n")
    with pytest.raises(ScenarioError, match="disturbances.seed needs a seeded disturbance"):
        run_sweep(seeds, seeds.sweep)


def test_sweep_command_writes_table_summary_and_figures(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text(BASE + PAPER_WEIGHTS + "abort: {position_error: 0.5}\n" + GRID)
    out = tmp_path / "out"
    result = cli("sweep", path, "-o", out, "--logs", "failures")
    assert result.returncode == 0, result.stderr
    rows = (out / "results.csv").read_text().splitlines()
    assert len(rows) == 5 and rows[0].startswith("sample,plant.mass,plant.inertia,rms_position_error")
    table = read_table(out / "results.parquet")
    csv_rms = [float(r.split(",")[3]) for r in rows[1:]]
    assert csv_rms == list(table["rms_position_error"])          # repr floats: exact round trip
    summary = json.loads((out / "summary.json").read_text())
    assert summary["success_rate"] == 0.5 and summary["engine"] == "local"
    assert summary["lyapunov_margin"]["kappa_plus_min"] > 0
    for figure in ("rms_histogram.png", "heatmap.png"):
        assert (out / figure).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert sorted(p.name for p in (out / "logs").iterdir()) == ["sample-0.mcap", "sample-2.mcap"]
    again = cli("sweep", path, "-o", out)
    assert again.returncode == 2 and "--force" in again.stderr and "Traceback" not in again.stderr


def test_sweep_command_refuses_bad_requests_cleanly(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text(BASE + GRID)
    for args, message in (((path, "-o", tmp_path, "--export-sample", 9), "samples 0..3"),
                          ((path, "-o", tmp_path, "--scheduler", "tcp://127.0.0.1:9"), "cannot reach"),
                          ((path, "-o", tmp_path, "--samples", "5"), "sweep is a grid"),
                          ((REPO / "scenarios" / "case_b.yaml", "-o", tmp_path), "no `sweep:` block")):
        result = cli("sweep", *args, timeout=60)
        assert result.returncode == 2 and message in result.stderr and "Traceback" not in result.stderr


def test_a_sweep_made_with_set_says_to_repeat_it_when_the_file_has_no_sweep_block(tmp_path):
    """`sweep FILE -o DIR --set sweep={...}` writes DIR; `--verify` (or --resume, --export-sample)
    without that --set was refused "no `sweep:` block" with no word of the edit to repeat."""
    result = cli("sweep", REPO / "scenarios" / "case_b.yaml", "-o", tmp_path, "--verify", timeout=60)
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert "no `sweep:` block" in result.stderr and "with the same --set" in result.stderr
    assert "--set 'sweep={samples: 100, vary: {plant.mass: {uniform: [0.4, 0.6]}}}'" in result.stderr


def test_a_stopped_sweep_keeps_the_finished_shards():
    s = scenario("sweep: {samples: 4, seed: 1, vary: {plant.mass: {uniform: [0.4, 0.9]}}}\n")
    full = run_sweep(s, s.sweep)
    calls = []

    def stop():     # true from the second shard's first poll on
        calls.append(1)
        return len(calls) > 2

    cut = run_sweep(s, s.sweep, shard_size=2, stop=stop)
    assert list(cut.columns["status"]) == ["ok", "ok", "interrupted", "interrupted"]
    assert list(cut.columns["rms_position_error"][:2]) == list(full.columns["rms_position_error"][:2])
    assert cut.summary()["interrupted"] == 2 and cut.summary()["flown"] == 2


def test_sigint_ends_a_sweep_with_its_table_written(tmp_path):
    import signal
    import threading
    import time

    path = tmp_path / "s.yaml"
    path.write_text(BASE.replace("duration: 1.0", "duration: 20.0")
                    + "sweep: {samples: 40, seed: 1, vary: {plant.mass: {uniform: [0.4, 0.9]}}}\n")
    process = subprocess.Popen([sys.executable, "-m", "planquad.cli", "sweep", str(path), "-o",
                                str(tmp_path / "out"), "--shard-size", "1"], cwd=REPO,
                               env={**os.environ, "PLANQUAD_PROGRESS": "1"},   # the bar, read below
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    stderr = []
    reader = threading.Thread(target=lambda: stderr.extend(iter(lambda: process.stderr.read(64), "")))
    reader.start()
    deadline = time.monotonic() + 60
    while "| 3/40" not in "".join(stderr) and time.monotonic() < deadline:   # 2.5 samples flown
        time.sleep(0.05)
    process.send_signal(signal.SIGINT)
    process.wait(timeout=60)
    reader.join(timeout=10)
    text = "".join(stderr)
    assert process.returncode == 130, text
    assert "interrupted by SIGINT" in text and "Traceback" not in text
    table = read_table(tmp_path / "out" / "results.parquet")
    assert set(table["status"]) == {"ok", "interrupted"} and list(table["status"][:2]) == ["ok", "ok"]


def test_the_rotor_limit_can_vary_and_saturation_is_counted():
    s = scenario("sweep: {grid: {plant.actuator.thrust_max: [0.3, 5.0]}}\n")
    result = run_sweep(s, s.sweep)
    tight, loose = result.columns["saturated_steps"]
    assert tight > 0 and loose == 0
    assert result.columns["peak_thrust"][0] <= 0.995 * 0.3 + 1e-12 < result.columns["peak_thrust"][1]


def test_sweep_command_on_a_local_dask_cluster_writes_the_same_table(tmp_path):
    pytest.importorskip("distributed")
    path = tmp_path / "s.yaml"
    path.write_text(BASE + "sweep: {samples: 4, seed: 7, vary: {plant.inertia: {loguniform: [1.0, 3.0]}}}\n")
    local = cli("sweep", path, "-o", tmp_path / "local")
    cluster = cli("sweep", path, "-o", tmp_path / "cluster", "--workers", "2", "--shard-size", "1")
    assert local.returncode == 0 and cluster.returncode == 0, cluster.stderr
    assert (tmp_path / "local" / "results.csv").read_bytes() == (tmp_path / "cluster" / "results.csv").read_bytes()
    summary = json.loads((tmp_path / "cluster" / "summary.json").read_text())
    assert summary["engine"] == "LocalCluster(2)"


def test_an_interrupted_sweep_resumes_to_the_table_of_an_uninterrupted_one(tmp_path):
    """Stopped mid-shard (mid-group), checkpointed to disk, resumed: the same table, bit for bit."""
    from planquad.experiments.sweep_evidence import load_checkpoint

    text = ("duration: 3.0\nplant: {mass: 0.5, actuator: {time_constant: 0.002}}\n"
            "disturbances: [{type: random_force, std: [0.02, 0.02], seed: 1},"
            " {type: rotor_loss, rotor: 1, fraction: 0.2, at: 1.5}]\n"
            "sweep: {samples: 12, seed: 5, vary: {plant.mass: {uniform: [0.4, 0.6]},"
            " disturbances.seed: {integers: [0, 9]}}}\n")
    s = parse_scenario(text, source="s.yaml", defaults=default_vehicle())
    whole = run_sweep(s, s.sweep, shard_size=5)
    polls = {"n": 0}

    def stop_after_a_while():
        polls["n"] += 1
        return polls["n"] > 5          # inside the second shard, between two of its blocks

    cut = run_sweep(s, s.sweep, shard_size=5, stop=stop_after_a_while)
    assert cut.checkpoint is not None and (cut.columns["status"] == "interrupted").any()
    assert any(shard.checkpoint is not None for shard in cut.checkpoint.interrupted.values())  # mid-flight
    assert cut.summary()["flown"] < 12
    assert resumed_to_the_whole_table(whole, cut, s, 5, tmp_path).checkpoint is None
    other = parse_scenario(text.replace("seed: 5", "seed: 6"), source="s.yaml", defaults=default_vehicle())
    with pytest.raises(CheckpointError, match="^the scenario s.yaml changed .* since the sweep was interrupted"):
        run_sweep(other, other.sweep, shard_size=5, resume=load_checkpoint(tmp_path, s, s.sweep, shard_size=5)[0])
    with pytest.raises(CheckpointError, match="^the checkpoint is of another sweep"):
        run_sweep(s, s.sweep, shard_size=4, resume=load_checkpoint(tmp_path, s, s.sweep, shard_size=5)[0])


def test_a_flight_computer_sweep_resumes_to_the_same_table(tmp_path):
    """The flight computer's state (commands in flight, the filter, the sensors' biases) goes
    into the checkpoint: resumed mid-group, the same table bit for bit."""
    text = ("duration: 5.0\nplant: {mass: 0.6}\ncontroller: {rate: 200, delay: 0.012, gain: discrete}\n"
            "sensors: {position: {rate: 100, std: [0.003, 0.003]}, rate: {std: 0.01, bias_walk: 0.01}}\n"
            "estimator: {type: kalman, process_noise_density: [0.001, 0.001, 0.001]}\n"
            "disturbances: [{type: dryden, intensity: [0.2, 0.1], seed: 1}]\n"
            "sweep: {samples: 6, seed: 5, vary: {plant.mass: {uniform: [0.5, 0.7]}, "
            "disturbances.seed: {integers: [0, 9]}}}\n")
    s = parse_scenario(text, source="s.yaml", defaults=default_vehicle())
    whole = run_sweep(s, s.sweep, shard_size=6)
    polls = {"n": 0}

    def stop_mid_group():
        polls["n"] += 1
        return polls["n"] > 2          # after the group's first block (the shard polls once first)

    cut = run_sweep(s, s.sweep, shard_size=6, stop=stop_mid_group)
    flight = cut.checkpoint.interrupted[0].checkpoint
    assert int(flight["start"]) == 2000 and "law.filter.P" in flight and "law.in_flight.cmd" in flight
    resumed_to_the_whole_table(whole, cut, s, 6, tmp_path)


def test_the_sweep_command_resumes_after_sigint_to_the_same_table(tmp_path):
    import signal
    import time

    (tmp_path / "s.yaml").write_text(BASE.replace("duration: 1.0", "duration: 4.0")
                                     + "sweep: {samples: 300, seed: 2, vary: {plant.mass: {uniform: [0.4, 0.6]}}}\n")
    whole = cli("sweep", tmp_path / "s.yaml", "-o", tmp_path / "whole", "--shard-size", "100")
    assert whole.returncode == 0, whole.stderr
    errors = open(tmp_path / "stderr.txt", "w")
    run = subprocess.Popen([sys.executable, "-m", "planquad.cli", "sweep", tmp_path / "s.yaml", "-o",
                            tmp_path / "cut", "--shard-size", "100"], cwd=REPO, stdout=subprocess.DEVNULL,
                           stderr=errors, env={**os.environ, "PLANQUAD_PROGRESS": "1"})   # the bar, read below
    deadline = time.monotonic() + 60
    while "100/300" not in (tmp_path / "stderr.txt").read_text() and time.monotonic() < deadline:
        time.sleep(0.05)                 # the first shard is done: the second is in flight
    run.send_signal(signal.SIGINT)
    assert run.wait(timeout=60) == 130
    assert (tmp_path / "cut" / "checkpoint.npz").is_file() and "--resume" in (tmp_path / "stderr.txt").read_text()
    resumed = cli("sweep", tmp_path / "s.yaml", "-o", tmp_path / "cut", "--shard-size", "100", "--resume")
    assert resumed.returncode == 0, resumed.stderr
    assert (tmp_path / "cut" / "results.csv").read_bytes() == (tmp_path / "whole" / "results.csv").read_bytes()
    assert not (tmp_path / "cut" / "checkpoint.npz").exists()


def test_ctrl_c_stops_a_dask_sweep_with_no_worker_tracebacks(tmp_path):
    """Ctrl-C reaches the whole process group (client and workers): one line, exit 130, the
    finished shards kept and a checkpoint written, nothing from the workers."""
    import signal
    import time

    import re

    (tmp_path / "s.yaml").write_text(BASE.replace("duration: 1.0", "duration: 150.0")
                                     + "sweep: {samples: 40, seed: 2, vary: {plant.mass: {uniform: [0.4, 0.6]}}}\n")
    errors = open(tmp_path / "stderr.txt", "w")
    run = subprocess.Popen([sys.executable, "-m", "planquad.cli", "sweep", tmp_path / "s.yaml", "-o",
                            tmp_path / "cut", "--shard-size", "2", "--workers", "2"], cwd=REPO,
                           stdout=subprocess.DEVNULL, stderr=errors, start_new_session=True,
                           env={**os.environ, "PLANQUAD_PROGRESS": "1"})   # the bar, read below

    def flown() -> int:
        return max(map(int, re.findall(r"\| (\d+)/40", (tmp_path / "stderr.txt").read_text())), default=0)

    deadline = time.monotonic() + 90
    while flown() < 4 and time.monotonic() < deadline:
        time.sleep(0.05)                 # two shards done or more, two in flight on the workers
    os.killpg(run.pid, signal.SIGINT)
    assert run.wait(timeout=60) == 130
    text = (tmp_path / "stderr.txt").read_text()
    assert "interrupted by SIGINT" in text and "Traceback" not in text and "KeyboardInterrupt" not in text
    table = read_table(tmp_path / "cut" / "results.parquet")
    assert list(table["status"]).count("ok") >= 4 and "interrupted" in set(table["status"])
    assert (tmp_path / "cut" / "checkpoint.npz").is_file()


def test_a_seed_by_its_path_takes_whole_numbers_from_integers_and_grids():
    """wind.turbulence.seed (or any `.seed` path) is set as an int: the schema's seeds refuse 85.0."""
    from planquad.experiments.sweep import sample_overrides
    from planquad.scenario.sweep_spec import SweepSpec

    scenario = planquad.parse_scenario(
        "duration: 1\naerodynamics: {preset: half_kg}\n"
        "wind: {turbulence: {model: von_karman, seed: 1}}\n")
    spec = SweepSpec(samples=4, seed=0, vary=(("wind.turbulence.seed", "integers", 0, 100),))
    for index, row in enumerate(spec.draw()):
        value = sample_overrides(scenario, spec.fields, row, index)["wind.turbulence.seed"]
        assert type(value) is int and value == row[0]
        assert scenario.with_overrides({"wind.turbulence.seed": value})
    with pytest.raises(ScenarioError, match="integers"):
        SweepSpec(samples=4, vary=(("wind.turbulence.seed", "uniform", 0, 100),))
