"""The MJX sweep engine (planquad sweep --engine mjx): its table against the Batch engine's
within the documented tolerance, its batched model against mjx.put_model's, and every
feature it does not fly refused in one line (those tests need no JAX)."""

import importlib.util
import subprocess
import sys

import numpy as np
import pytest

from conftest import REPO
from planquad.errors import ScenarioError
from planquad.experiments.sweep import run_sweep
from planquad.experiments.sweep_mjx import refuse_unsupported, run_sweep_mjx
from planquad.scenario.loader import parse_scenario
from planquad.sim.plant import default_vehicle

HAVE_MJX = importlib.util.find_spec("jax") is not None and importlib.util.find_spec("mujoco.mjx") is not None
needs_mjx = pytest.mark.skipif(not HAVE_MJX, reason="needs JAX and mujoco-mjx: pip install -e '.[mjx]'")

# docs/sweeps.md, "The MJX engine": the relative deviation of every float column (measured
# 1e-14 here, over 6 plants that saturate and diverge; 7.8e-14 over 1,000 Case B plants
# in bench/bench_mjx.py); counts, statuses, times and reasons equal.
RELATIVE = 1e-9

# A 3 s Case B on a grid of masses and rotor limits: two plants saturate, two diverge (the
# 0.25 m bound), one through saturation.
BASE = """\
duration: 3.0
trajectory: {type: circle, radius: 1.0, period: 12.566370614359172}
model: {mass: 1.0, gravity: 1.0, inertia: 1.0, arm: 1.0}
plant: {mass: 0.5, gravity: 1.05, inertia: 1.7, arm: 1.01, actuator: {time_constant: 0.002, gain: 0.995}}
abort: {position_error: 0.25}
"""
LAW = "controller: {feedback: lqr, Q: [10, 10, 10, 10, 10, 10], R: [1, 1]%s}\n"
GRID = "sweep: {grid: {plant.mass: [0.5, 1.0, 1.9], plant.actuator.thrust_max: [0.55, 5.0]}}\n"


def scenario(extra=GRID, law=""):
    return parse_scenario(BASE + LAW % law + extra, source="s.yaml", defaults=default_vehicle())


@needs_mjx
def test_the_mjx_table_agrees_with_the_batch_engines():
    s = scenario()
    batch, mjx = run_sweep(s, s.sweep), run_sweep_mjx(s, s.sweep)
    assert list(mjx.columns) == list(batch.columns)
    assert list(batch.columns["status"]) == ["ok"] * 4 + ["diverged"] * 2       # the case is what it says
    assert (batch.columns["saturated_steps"][[2, 4]] > 0).all()
    for name, expected in batch.columns.items():
        got = mjx.columns[name]
        if expected.dtype.kind == "f":
            np.testing.assert_allclose(got, expected, rtol=RELATIVE, atol=0, equal_nan=True, err_msg=name)
        else:
            assert list(got) == list(expected), name
    assert mjx.summary()["success_rate"] == batch.summary()["success_rate"] == 4 / 6
    assert mjx.steps_per_second > 0


@needs_mjx
def test_the_batched_model_is_what_put_model_puts_for_every_plant():
    """The plants' leaves read from their MjModels equal mjx.put_model's of each, bit for bit,
    and only the leaves that differ carry a sample axis."""
    import jax
    from mujoco import mjx

    from planquad.experiments.assemble import law_for, plant_for
    from planquad.experiments.sweep import sample_groups
    from planquad.sim.mjx_batch import batched_model

    s = scenario("sweep: {grid: {plant.mass: [0.5, 1.3], plant.inertia: [1.7, 2.5], plant.arm: [1.0, 0.9], "
                 "plant.gravity: [1.05], plant.actuator.time_constant: [0.001, 0.003]}}\n")
    values = s.sweep.draw()
    samples, groups = sample_groups(s, s.sweep.fields, values, range(len(values)))
    assert len(groups) == 1
    law = law_for(samples[0])
    plants = [plant_for(p, law, artefacts=False) for p in samples]
    model, (tree, axes) = batched_model(plants)
    leaves = jax.tree_util.tree_leaves(model)
    for i, plant in enumerate(plants):
        own = jax.tree_util.tree_leaves(mjx.put_model(plant.model, impl="jax"))
        for leaf, axis, put in zip(leaves, axes, own):
            assert np.array_equal(np.asarray(leaf)[i] if axis == 0 else np.asarray(leaf), np.asarray(put))
    names = {jax.tree_util.keystr(p) for (p, _), axis in zip(jax.tree_util.tree_flatten_with_path(model)[0], axes)
             if axis == 0}
    assert {".body_mass", ".body_inertia", ".site_pos", ".actuator_dynprm"} <= names
    assert ".opt.gravity" not in names       # one gravity on this grid: not batched


REFUSED = {
    ", rate: 100": "the flight computer",
    "sensors: {position: {rate: 100, std: [0.002, 0.002], seed: 1}}\n": "the flight computer",
    "disturbances:\n  - {type: random_force, std: [0.05, 0.05], seed: 1}\n": "disturbances (RandomForce)",
    "aerodynamics: {preset: half_kg}\n": "aerodynamics and wind",
    "aerodynamics: {preset: half_kg}\nwind: {mean: [1.0, 0.0]}\n": "aerodynamics and wind",
    ", integral: true": "integral action",
    ", adaptation: true": "adaptation",
    "integrator: implicitfast\n": "integrator implicitfast",
}


@pytest.mark.parametrize("extra", list(REFUSED))
def test_features_the_mjx_engine_does_not_fly_are_refused_in_one_line(extra):
    s = scenario(GRID, extra) if extra.startswith(",") else scenario(extra + GRID)
    with pytest.raises(ScenarioError) as error:
        run_sweep_mjx(s, s.sweep)
    message = str(error.value)
    assert REFUSED[extra] in message and "use the default engine (--engine batch)" in message
    assert "\n" not in message


def test_motors_and_a_users_controller_are_refused():
    from planquad.api import load_scenario

    motors = load_scenario(REPO / "scenarios" / "motors_crazyflie.yaml")
    with pytest.raises(ScenarioError, match="motors with a speed"):
        refuse_unsupported(motors)
    s = scenario()
    with pytest.raises(ScenarioError, match="a user's controller"):
        run_sweep_mjx(s, s.sweep, controller=object())


def test_the_command_line_refuses_in_one_line_with_exit_2(tmp_path):
    """Through the CLI, before any work and without JAX: a feature, and an option of the Batch engine."""
    path = tmp_path / "s.yaml"
    path.write_text(BASE + LAW % ", rate: 100" + GRID)
    done = subprocess.run([sys.executable, "-m", "planquad.cli", "sweep", str(path), "-o", str(tmp_path / "out"),
                           "--engine", "mjx"], cwd=REPO, capture_output=True, text=True, timeout=120)
    assert done.returncode == 2, done.stderr
    assert done.stderr.count("\n") == 1 and "the flight computer" in done.stderr and "--engine batch" in done.stderr
    path.write_text(BASE + LAW % "" + GRID)
    done = subprocess.run([sys.executable, "-m", "planquad.cli", "sweep", str(path), "-o", str(tmp_path / "out"),
                           "--engine", "mjx", "--workers", "2"], cwd=REPO, capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 2 and done.stderr.count("\n") == 1 and "--workers" in done.stderr, done.stderr
    # each option's own reason: --workers is refused for the shards, not for bit-exactness (--verify's)
    assert "not cut into shards" in done.stderr and "bit-exact" not in done.stderr, done.stderr
    done = subprocess.run([sys.executable, "-m", "planquad.cli", "sweep", str(path), "-o", str(tmp_path / "out"),
                           "--engine", "mjx", "--verify"], cwd=REPO, capture_output=True, text=True, timeout=120)
    assert done.returncode == 2 and done.stderr.count("\n") == 1, done.stderr
    assert "bit-exact" in done.stderr and "shards" not in done.stderr, done.stderr
    assert not (tmp_path / "out").exists()


@needs_mjx
def test_a_stop_before_the_first_block_leaves_every_row_interrupted():
    s = scenario()
    table = run_sweep_mjx(s, s.sweep, stop=lambda: True)
    assert list(table.columns["status"]) == ["interrupted"] * 6
    assert (table.columns["steps"] == -1).all() and np.isnan(table.columns["rms_position_error"]).all()
    assert table.summary()["success_rate"] is None


def test_without_the_extra_the_engine_is_refused_in_one_line(tmp_path):
    """JAX made unimportable: `--engine mjx` says what to install, exit 2, no traceback."""
    path = tmp_path / "s.yaml"
    path.write_text(BASE + LAW % "" + GRID)
    code = ("import sys; sys.modules['jax'] = None; from planquad.cli import main; "
            f"sys.exit(main(['sweep', {str(path)!r}, '-o', {str(tmp_path / 'out')!r}, '--engine', 'mjx']))")
    done = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, timeout=120)
    assert done.returncode == 2, done.stderr
    assert done.stderr.count("\n") == 1 and "pip install 'planquad[mjx]'" in done.stderr, done.stderr


@needs_mjx
def test_the_command_line_writes_the_mjx_table_and_names_the_engine(tmp_path):
    import json

    from planquad.experiments.sweep_outputs import read_table

    path = tmp_path / "s.yaml"
    path.write_text(BASE + LAW % "" + GRID)
    done = subprocess.run([sys.executable, "-m", "planquad.cli", "sweep", str(path), "-o", str(tmp_path / "out"),
                           "--engine", "mjx"], cwd=REPO, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    assert "(mjx (" in done.stdout.splitlines()[0]
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["engine"].startswith("mjx (") and summary["success_rate"] == 4 / 6
    s = scenario()
    batch = run_sweep(s, s.sweep)
    table = read_table(tmp_path / "out" / "results.parquet")
    np.testing.assert_allclose(np.asarray(table["rms_position_error"], dtype=float),
                               batch.columns["rms_position_error"], rtol=RELATIVE, atol=0)
    assert list(table["status"]) == list(batch.columns["status"])


@needs_mjx
def test_the_command_says_xla_compiles_before_anything_flies(tmp_path, monkeypatch, capsys):
    """`sweep --engine mjx` sat silent for 40-150 s of XLA compilation (8 plants x 0.5 s here:
    "4,000 steps in 53.94 s: 74 steps/s") with nothing saying why: a line on stderr says so
    before the compile starts, and how to keep compilations."""
    import planquad.experiments.sweep_mjx as sweep_mjx
    from planquad.cli.app import main
    from planquad.errors import SweepFailed

    def compile_here(*args, **kwargs):
        raise SweepFailed("stopped where the compile would start")

    monkeypatch.setattr(sweep_mjx, "run_sweep_mjx", compile_here)
    monkeypatch.delenv("JAX_COMPILATION_CACHE_DIR", raising=False)
    path = tmp_path / "s.yaml"
    path.write_text(BASE + LAW % "" + GRID)
    assert main(["sweep", str(path), "-o", str(tmp_path / "out"), "--engine", "mjx"]) != 0
    notice, error = capsys.readouterr().err.splitlines()[:2]
    assert notice.startswith("planquad sweep: --engine mjx: XLA compiles the first block") and "40-150 s" in notice
    assert "JAX_COMPILATION_CACHE_DIR=DIR keeps them across runs" in notice and "stopped where" in error
