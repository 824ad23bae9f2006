"""scenarios/flight_computer.yaml's Kalman filter is consistent over seeds: the shipped scenario
(Case B's plant, the filter on the nominal model with its model-error states, a biased gyro,
light turbulence) flown by 50 seeds of its sensors and turbulence, 10 s each, in one sampled loop.

Measured (50 seeds, 20 s; docs/flight_computer.md): the mean NEES over the seeds averages 5.95
against 6 and lies in its 95 % χ²(300)/50 band on 95.5 % of the steps after the first second
(θ̇ stays under-confident, 0.68); Ż's error over σ averages −0.03; the
filter identifies the plant's thrust scale 1.99, torque scale 0.591 and gravity offset −0.05 m/s².
"""

import pathlib

import numpy as np
import pytest
import scipy.stats
from seeded_runs import seeded_runs

from planquad.scenario.loader import load_scenario
from planquad.sim.plant import default_vehicle

SCENARIO = pathlib.Path(__file__).resolve().parents[2] / "scenarios" / "flight_computer.yaml"
SEEDS = 50
DURATION = 10.0            # s: the circle's first 0.8 turn, past the filter's identification
SETTLED = 1000             # steps
IN_BAND = 0.93             # measured 0.955 over 20 s (0.984 over these 10 s)
COMPONENTS = ("X", "Xdot", "Z", "Zdot", "theta", "thetadot")


@pytest.fixture(scope="module")
def seeds():
    base = load_scenario(SCENARIO, defaults=default_vehicle()).with_overrides({"duration": DURATION})
    wanted = ([f"estimate_{c}" for c in COMPONENTS] + [f"variance_{c}" for c in COMPONENTS]
              + ["nees", "estimate_gyro_bias", "variance_gyro_bias"]
              + [f"{k}_{c}" for k in ("estimate", "variance") for c in ("thrust_scale", "accel_Z", "torque_scale")])
    return (base, *seeded_runs(base, SEEDS, wanted, first_seed=100))


def test_the_mean_nees_over_seeds_lies_in_its_band(seeds):
    _, _, s = seeds
    mean = s["nees"][SETTLED:].mean(axis=1)
    low, high = scipy.stats.chi2.ppf([0.025, 0.975], 6 * SEEDS) / SEEDS
    inside = np.mean((mean >= low) & (mean <= high))
    print(f"mean NEES {mean.mean():.2f}, inside [{low:.2f}, {high:.2f}] on {inside:.1%} of the steps")
    assert inside >= IN_BAND and 5.2 <= mean.mean() <= 6.5


def test_the_vertical_velocity_is_unbiased_within_its_sigma(seeds):
    _, x, s = seeds
    z = (x[SETTLED:, :, 3] - s["estimate_Zdot"][SETTLED:]) / np.sqrt(s["variance_Zdot"][SETTLED:])
    assert abs(z.mean()) < 0.1                                   # measured −0.03 (0.5.0's filter: +1.2)
    assert np.mean(np.abs(z.mean(axis=1)) < 1.0) == 1.0          # at every step, the seeds' mean error < σ
    assert np.mean(z**2) == pytest.approx(1.0, abs=0.3)                # measured 1.26 over 20 s


def test_the_filter_identifies_case_bs_mismatch_and_the_gyro_bias(seeds):
    base, _, s = seeds
    p, m, actuator = base.plant, base.model, base.actuator
    truth = {"thrust_scale": m.mass / p.mass * actuator.gain,
             "torque_scale": m.inertia / p.inertia * p.arm / m.arm * actuator.gain,
             "accel_Z": m.gravity - p.gravity}
    # The thrust scale and the vertical acceleration are nearly collinear at a near-constant thrust
    # (the turbulence's vertical force feeds both): their estimates spread about twice their σ
    # (measured: ρ_F 1.987 ± 0.03 against σ 0.017), so they are held to the plant, not to σ.
    tolerance = {"thrust_scale": 0.1, "accel_Z": 0.1, "torque_scale": 0.01}
    for name, value in truth.items():
        estimate, sigma = s[f"estimate_{name}"][-1], np.sqrt(s[f"variance_{name}"][-1])
        assert np.all(np.abs(estimate - value) < tolerance[name]), (name, estimate.mean(), value, sigma.mean())
    rho_m, sigma = s["estimate_torque_scale"][-1], np.sqrt(s["variance_torque_scale"][-1])
    assert np.mean(np.abs(rho_m - truth["torque_scale"]) < 3 * sigma) >= 0.9
    bias, sigma = s["estimate_gyro_bias"][-1], np.sqrt(s["variance_gyro_bias"][-1])
    assert np.mean(np.abs(bias - base.sensors.rate.bias[0]) < 2 * sigma) >= 0.9
