"""scenarios/air_and_motors.yaml: wind (profile, von Kármán turbulence with its rotational gust, a
1 − cos gust), the aerodynamics and motors with a speed in one run, as issue 24 asks: it flies,
its log verifies bit for bit, a sweep over the wind and the rotors re-simulates row for row, and
it renders."""

from __future__ import annotations

import json

import numpy as np
import pytest

from tests.conftest import REPO, planquad

SCENARIO = REPO / "scenarios" / "air_and_motors.yaml"
SHORT = ("--set", "duration=1.0", "--set", "wind.gusts[0].start=0.4")


@pytest.fixture(scope="module")
def flown(tmp_path_factory):
    folder = tmp_path_factory.mktemp("air_and_motors")
    log = folder / "am.mcap"
    result = planquad("run", SCENARIO, *SHORT, "--log", log, timeout=300)
    assert result.returncode == 0, result.stderr
    return log, result.stdout


def test_it_flies_with_every_part_of_the_air_and_the_rotors_on(flown):
    import planquad as pq

    log, out = flown
    assert "completed: 1.000 s simulated" in out
    run = pq.read_log(log)
    aero = run.steps.aero     # wind_X, wind_Z, gust_q, airspeed_1, airspeed_3, force_X, force_Z, moment_y, omega_1, omega_2
    assert aero is not None and run.steps.motor is not None
    wind_X, gust_q, force_X = aero[:, 0], aero[:, 2], aero[:, 5]
    assert np.ptp(wind_X) > 0.5              # turbulence and the gust move the wind
    assert np.abs(gust_q).max() > 0          # von Kármán's rotational component
    air_X = run.steps.x[:, 1] - wind_X       # the airspeed along X, world frame
    assert (np.sign(force_X) == -np.sign(air_X)).mean() > 0.9   # the drag opposes it
    omega = aero[:, 8:10]
    np.testing.assert_array_equal(omega, run.steps.motor[:, :2])   # the aerodynamics read the motors' speeds


def test_its_log_verifies_bit_for_bit(flown):
    result = planquad("replay", flown[0], "--verify", timeout=300)
    assert result.returncode == 0, result.stderr
    assert "reproduced bit for bit" in result.stdout


def test_a_sweep_over_the_wind_and_the_motors_re_simulates_row_for_row(tmp_path):
    text = SCENARIO.read_text() + ("sweep:\n  samples: 3\n  seed: 5\n  vary:\n"
                                   "    wind.mean[0]: {uniform: [0.0, 3.0]}\n"
                                   "    plant.actuator.time_constant: {uniform: [0.004, 0.008]}\n"
                                   "    wind.turbulence.seed: {integers: [1, 1000]}\n")
    scenario = tmp_path / "am_sweep.yaml"
    scenario.write_text(text)
    out = tmp_path / "sweep"
    result = planquad("sweep", scenario, *SHORT, "-o", out, timeout=600)
    assert result.returncode == 0, result.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["success_rate"] == 1.0
    check = planquad("sweep", scenario, *SHORT, "-o", out, "--verify", timeout=600)
    assert check.returncode == 0, check.stderr


def test_it_renders(flown, tmp_path):
    video = tmp_path / "am.gif"
    result = planquad("render", flown[0], "-o", video, "--width", "160", "--height", "120", "--fps", "10",
                      timeout=300)
    assert result.returncode == 0, result.stderr
    assert video.stat().st_size > 1000


def test_the_sweeps_seed_field_reseeds_the_wind_turbulence():
    import planquad as pq
    from planquad.experiments.sweep import sample_overrides

    scenario = pq.load_scenario(SCENARIO)
    overrides = sample_overrides(scenario, ["disturbances.seed", "wind.turbulence.seed"], np.array([7.0, 9.0]), 0)
    assert overrides["wind.turbulence.seed"] == 9 and isinstance(overrides["wind.turbulence.seed"], int)
    assert sample_overrides(scenario, ["disturbances.seed"], np.array([7.0]), 0)["wind.turbulence.seed"] == 7
