"""Monte Carlo sweeps (issue 7, first part): sampling, the batched engine, outputs, bad specs."""

import dataclasses
import subprocess
import sys

import numpy as np
import pytest

from conftest import REPO
from planquad.errors import ScenarioError
from planquad.plant import default_vehicle
from planquad.recording import StepBlock
from planquad.run import initial_state, law_for, plant_for
from planquad.scenario import parse_scenario
from planquad.sweep import SweepSpec, run_sweep

BASE = """\
duration: 1.0
plant: {mass: 0.5, gravity: 1.05, inertia: 1.7, arm: 1.01, actuator: {time_constant: 0.001, gain: 0.995}}
"""


def scenario(extra=""):
    return parse_scenario(BASE + extra, source="s.yaml", defaults=default_vehicle())


def test_same_seed_same_samples_and_results():
    s = scenario("sweep: {samples: 12, seed: 3, vary: {plant.mass: {uniform: [0.3, 1.2]}, "
                 "plant.inertia: {loguniform: [1.0, 3.0]}}}\n")
    a, b = run_sweep(s, s.sweep), run_sweep(s, s.sweep)
    np.testing.assert_array_equal(a.values, b.values)
    np.testing.assert_array_equal(a.rms_error, b.rms_error)
    assert (0.3 <= a.values[:, 0]).all() and (a.values[:, 0] <= 1.2).all()
    other = run_sweep(s, dataclasses.replace(s.sweep, seed=4))
    assert not np.array_equal(a.values, other.values)
    one_thread = run_sweep(s, s.sweep, nthread=1)
    np.testing.assert_array_equal(a.rms_error, one_thread.rms_error)


def test_a_sample_row_equals_the_same_plant_swept_alone():
    """The engine on one sample reproduces that sample's row of a larger sweep bit for bit."""
    s = scenario("sweep: {grid: {plant.mass: [0.4, 0.5, 0.8], plant.inertia: [1.5, 1.9]}}\n")
    full = run_sweep(s, s.sweep)
    assert len(full.values) == 6
    k = 4
    alone = SweepSpec(grid=tuple((f, (float(v),)) for f, v in zip(full.fields, full.values[k])))
    single = run_sweep(s, alone)
    assert single.rms_error[0] == full.rms_error[k] and single.max_error[0] == full.max_error[k]


def test_sampled_data_law_is_close_to_the_continuous_run():
    s = scenario()
    sweep = run_sweep(s, SweepSpec(grid=(("plant.mass", (0.5,)),)))
    from planquad.sim import simulate

    blocks = []
    simulate(plant_for(s), law_for(s), n_steps=s.n_steps, x0=initial_state(s), max_position_error=10.0,
             sink=blocks.append)
    steps = StepBlock.concat(blocks)
    continuous_max = np.hypot(*(steps.x - steps.x_ref)[:, [0, 2]].T).max()
    assert abs(sweep.max_error[0] - continuous_max) < 0.01 * continuous_max + 1e-4


def test_a_diverging_sample_is_a_failed_row_not_a_crash():
    s = scenario("abort: {position_error: 0.5}\nsweep: {grid: {plant.inertia: [1.7, 0.001]}}\n")
    result = run_sweep(s, s.sweep)
    assert list(result.diverged) == [False, True] and np.isnan(result.diverged_at[0])
    assert result.diverged_at[1] > 0 and result.summary()["success_rate"] == 0.5


@pytest.mark.parametrize("block, message", [
    ("{vary: {plant.mass: {uniform: [1.2, 0.3]}}}", "expected low < high"),
    ("{vary: {plant.mass: {normal: [1, -1]}}}", "standard deviation > 0"),
    ("{vary: {plant.mass: {loguniform: [0, 1]}}}", "loguniform needs low > 0"),
    ("{vary: {plant.color: {uniform: [0, 1]}}}", "unknown field 'plant.color'"),
    ("{samples: 0}", "sweep.samples"),
])
def test_bad_sweep_specs_are_refused_with_the_field(block, message):
    with pytest.raises(ScenarioError, match=message):
        scenario(f"sweep: {block}\n")


def test_a_non_physical_sample_is_refused_before_any_work():
    s = scenario("sweep: {samples: 200, seed: 0, vary: {plant.mass: {normal: [0.1, 0.2]}}}\n")
    with pytest.raises(ScenarioError, match=r"sweep sample \d+: plant.mass = -"):
        run_sweep(s, s.sweep)


def test_sweep_command_writes_the_table_and_summary(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text(BASE + "sweep: {samples: 8, seed: 2, vary: {plant.mass: {uniform: [0.4, 0.9]}}}\n")
    result = subprocess.run([sys.executable, "-m", "planquad.cli", "sweep", str(path), "--samples", "5",
                             "-o", str(tmp_path / "out")], cwd=REPO, capture_output=True, text=True,
                            timeout=120)
    assert result.returncode == 0, result.stderr
    rows = (tmp_path / "out" / "results.csv").read_text().splitlines()
    assert len(rows) == 6 and rows[0].startswith("sample,plant.mass,rms_error")
    assert '"success_rate": 1.0' in result.stdout
    again = subprocess.run([sys.executable, "-m", "planquad.cli", "sweep", str(path), "-o",
                            str(tmp_path / "out")], cwd=REPO, capture_output=True, text=True, timeout=120)
    assert again.returncode == 2 and "--force" in again.stderr
