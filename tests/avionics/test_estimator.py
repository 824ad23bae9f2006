"""The Kalman filter's own consistency over a seeded Monte Carlo, and its accuracy against theory.

The plant is the filter's model: the nominal vehicle, ideal rotors, and a white force held
over each physics step whose σ/m is the filter's process noise; the sensors are white (no
bias). Then, for a consistent filter, the normalised estimation error squared averaged over
N runs, ε̄ = (1/N) Σ eᵀP⁻¹e, is χ²(6N)/N distributed at every step; and its error covariance
is what the Riccati recursion of the hover linearisation gives (written out here, by
scipy's expm, independently of the filter's own series).
"""


import numpy as np
import pytest
import scipy.linalg
import scipy.stats
from seeded_runs import seeded_runs

from planquad.scenario.loader import parse_scenario
from planquad.sim.plant import default_vehicle
from planquad.vehicle.dynamics import jacobians

RUNS = 50
SIGMA_A = 0.05             # m/s², the process noise of the filter and of the truth
SETTLED = 1000             # steps: after the start's transient (the filter starts from P(0))
NEES_SCATTER = 0.10        # relative: 50 runs' mean NEES over seeds (5.7 to 6.3 measured, 3 seed sets)
IN_BAND = 0.90             # of the steps, the mean NEES inside its 95 % band (expected: 95 %)
THEORY_TOLERANCE = 0.10    # relative, measured RMS error against the Riccati recursion: X, Ẋ, Z, Ż
# θ and θ̇ have no process noise: their errors are nearly constant within a run, so 50 runs know
# their RMS to about ±10 % (1σ); 300 runs agree to 3 % (measured).
ATTITUDE_TOLERANCE = 0.30

TEXT = f"""
duration: 3.0
trajectory: {{type: hover}}
controller: {{rate: 100}}
sensors:
  position: {{rate: 100, std: [0.005, 0.005]}}
  attitude: {{rate: 200, std: 0.002}}
  rate: {{rate: 500, std: 0.01}}
estimator: {{type: kalman, process_noise_density: [{SIGMA_A**2 * 0.001}, {SIGMA_A**2 * 0.001}, 0.0], gyro_bias: false}}
disturbances: [{{type: white_force, std: [{SIGMA_A}, {SIGMA_A}]}}]
"""


@pytest.fixture(scope="module")
def monte_carlo():
    base = parse_scenario(TEXT, source="mc.yaml", defaults=default_vehicle())
    std = [SIGMA_A * base.plant.mass] * 2
    estimates = [f"estimate_{c}" for c in ("X", "Xdot", "Z", "Zdot", "theta", "thetadot")]
    x, kept = seeded_runs(base, RUNS, [*estimates, "nees"], per_run=lambda i: {"disturbances[0].std": std})
    return base, x, np.stack([kept[name] for name in estimates], axis=-1), kept["nees"]


def test_the_mean_nees_lies_in_its_chi_square_band(monte_carlo):
    _, _, _, nees = monte_carlo
    mean = nees[SETTLED:].mean(axis=1)                                   # (steps,)
    low, high = scipy.stats.chi2.ppf([0.025, 0.975], 6 * RUNS) / RUNS
    inside = np.mean((mean >= low) & (mean <= high))
    assert inside >= IN_BAND, f"mean NEES inside [{low:.2f}, {high:.2f}] on {inside:.1%} of the steps"
    assert mean.mean() == pytest.approx(6.0, rel=NEES_SCATTER)


def _riccati(base) -> np.ndarray:
    """The filter's error covariance at hover by the Riccati recursion over the run's steps (from
    P(0), as the filter starts), averaged over the settled steps. Shape (6,)."""
    h, v = base.timestep, base.model
    A, _ = jacobians(np.zeros(6), np.array([v.mass * v.gravity, 0.0]), v)
    Phi = scipy.linalg.expm(A * h)
    Qd = np.zeros((6, 6))      # the filter's model: white acceleration of density σ²·h
    for axis, sigma in enumerate((SIGMA_A, SIGMA_A, 0.0)):
        Qd[2 * axis:2 * axis + 2, 2 * axis:2 * axis + 2] = sigma**2 * h * np.array(
            [[h**3 / 3, h**2 / 2], [h**2 / 2, h]])
    channels = [((0, 2), 10, 0.005), ((4,), 5, 0.002), ((5,), 2, 0.01)]
    P, settled = np.diag([0.01**2] * 6), []
    for step in range(base.n_steps):
        if step > 0:               # the filter's first step measures without predicting
            P = Phi @ P @ Phi.T + Qd
        for rows, every, sigma in channels:
            if step % every == 0:
                H = np.eye(6)[list(rows)]
                S = H @ P @ H.T + sigma**2 * np.eye(len(rows))
                K = P @ H.T @ np.linalg.inv(S)
                P = (np.eye(6) - K @ H) @ P
        if step >= SETTLED:
            settled.append(np.diag(P))
    return np.mean(settled, axis=0)


def test_the_estimate_beats_the_sensors_by_the_factor_theory_predicts(monte_carlo):
    base, x, estimate, _ = monte_carlo
    error = x[SETTLED:] - estimate[SETTLED:]                              # (steps, runs, 6)
    measured = np.sqrt(np.mean(error**2, axis=(0, 1)))
    predicted = np.sqrt(_riccati(base))
    np.testing.assert_allclose(measured[:4], predicted[:4], rtol=THEORY_TOLERANCE)
    np.testing.assert_allclose(measured[4:], predicted[4:], rtol=ATTITUDE_TOLERANCE)
    # Position: the filter averages the 100 Hz fixes through the model, well below their 5 mm.
    assert measured[0] / 0.005 == pytest.approx(predicted[0] / 0.005, rel=THEORY_TOLERANCE)
    assert measured[0] < 0.6 * 0.005 and measured[4] < 0.6 * 0.002
    print("position RMS / sensor sigma:", measured[[0, 2]] / 0.005, "theory", predicted[[0, 2]] / 0.005)
    print("theta RMS / sensor sigma:", measured[4] / 0.002, "theory", predicted[4] / 0.002)


def test_a_samples_estimate_does_not_depend_on_its_batch():
    """Regression: the filter's products went through numpy's matmul, which hands a batch of one
    to BLAS and a batch of six not, so a sweep row with a Kalman filter differed in its last bits
    from the same sample flown alone (and from a resume's spot check). Now bit for bit."""
    from planquad.avionics.estimator import EstimatorOptions, ExtendedKalmanFilter
    from planquad.vehicle.params import Vehicle

    rng = np.random.default_rng(7)
    S, nominal = 6, Vehicle(mass=1.0, gravity=1.0, inertia=1.0, arm=1.0)
    x0, std = rng.normal(0, 0.1, (S, 6)), {"position": rng.uniform(0.001, 0.01, (2, S)),
                                           "rate": rng.uniform(0.001, 0.01, (1, S))}
    options = EstimatorOptions(process_noise_density=(0.3, 0.2, 0.1))
    walk = rng.uniform(0, 0.01, S)
    batch = ExtendedKalmanFilter(options, nominal, 0.001, x0, std, gyro_walk=walk)
    alone = [ExtendedKalmanFilter(options, nominal, 0.001, x0[i:i + 1], {k: v[:, i:i + 1] for k, v in std.items()},
                                  gyro_walk=walk[i:i + 1]) for i in range(S)]
    for step in range(50):
        u = np.column_stack([rng.uniform(0.5, 1.5, S), rng.normal(0, 0.1, S)])
        z = {"position": rng.normal(0, 0.01, (2, S)), "rate": rng.normal(0, 0.01, (1, S))}
        for f, rows in [(batch, slice(None))] + [(a, slice(i, i + 1)) for i, a in enumerate(alone)]:
            f.predict(u[rows])
            f.update("position", z["position"][:, rows])
            if step % 3 == 0:
                f.update("rate", z["rate"][:, rows])
    for i, a in enumerate(alone):
        assert batch.x[i].tobytes() == a.x[0].tobytes() and batch.P[i].tobytes() == a.P[0].tobytes()


def _runs(text: str, runs: int = RUNS, *, writer=None, per_run=lambda i: {}, signals=("nees",)):
    """`runs` seeded runs of `text` in one loop: (scenario, x (steps, runs, 6), {signal: (steps, runs)})."""
    base = parse_scenario(text, source="mc.yaml", defaults=default_vehicle(), writer=writer)
    return (base, *seeded_runs(base, runs, signals, per_run=per_run))


def _in_band(mean: np.ndarray, runs: int, dof: int = 6) -> float:
    low, high = scipy.stats.chi2.ppf([0.025, 0.975], dof * runs) / runs
    return float(np.mean((mean >= low) & (mean <= high)))


@pytest.mark.parametrize("h", [0.0005, 0.001, 0.004])
def test_the_discrete_process_noise_is_the_densitys_exact_integral(h):
    """Q_d = ∫₀ʰ e^{Aτ} G q Gᵀ e^{Aᵀτ} dτ of the double integrator per axis, by Van Loan's
    method (scipy's expm), independently of the closed form; Q_d / h → q on the velocities at
    every step: the density is a per-second quantity."""
    from planquad.avionics.estimator import EstimatorOptions, discrete_process_noise

    q = np.array([0.3, 0.02, 0.5])
    Qd = discrete_process_noise(EstimatorOptions(process_noise_density=tuple(q)), h)
    A, G = np.array([[0.0, 1.0], [0.0, 0.0]]), np.array([[0.0], [1.0]])
    for axis in range(3):
        M = np.block([[-A, G @ G.T * q[axis]], [np.zeros((2, 2)), A.T]]) * h
        E = scipy.linalg.expm(M)
        reference = E[2:, 2:].T @ E[:2, 2:]
        block = Qd[2 * axis:2 * axis + 2, 2 * axis:2 * axis + 2]
        np.testing.assert_allclose(block, reference, rtol=1e-10, atol=0)
        assert block[1, 1] / h == pytest.approx(q[axis], rel=1e-14)


TWO_STEPS = """
duration: 3.0
timestep: {h}
trajectory: {{type: hover}}
controller: {{rate: 100}}
sensors:
  position: {{rate: 100, std: [0.005, 0.005]}}
  attitude: {{rate: 100, std: 0.002}}
  rate: {{rate: 250, std: 0.01}}
estimator: {{type: kalman, {noise}, gyro_bias: false}}
disturbances: [{{type: white_force, std: [{force}, {force}], hold: 0.002}}]
"""


def test_the_same_density_gives_the_same_nees_at_two_timesteps():
    """The truth is the same at 1 and 2 ms (a white force held 2 ms: density σ²·2 ms); the
    filter's density is that, so its mean NEES is 6 at both steps. The per-step σ of 0.5.0
    (a log's scenario, writer 0.5.0) meant half the density at 1 ms: there the NEES is off."""
    mass = default_vehicle().mass
    density = SIGMA_A**2 * 0.002
    means = {}
    for h in (0.001, 0.002):
        text = TWO_STEPS.format(h=h, force=SIGMA_A * mass,
                                noise=f"process_noise_density: [{density}, {density}, 0.0]")
        _, _, signals = _runs(text)
        settled = signals["nees"][round(1.0 / h):].mean(axis=1)
        assert _in_band(settled, RUNS) >= IN_BAND, h
        means[h] = settled.mean()
    # 50 runs' mean NEES scatters over seeds by about ±5 % (5.7 to 6.3 measured); the two
    # steps see the same draws (counter-based), so they agree far closer than that.
    assert means[0.001] == pytest.approx(6.0, rel=NEES_SCATTER) and means[0.002] == pytest.approx(6.0, rel=NEES_SCATTER)
    assert means[0.001] == pytest.approx(means[0.002], rel=0.02)
    legacy = TWO_STEPS.format(h=0.001, force=SIGMA_A * mass, noise=f"process_noise: [{SIGMA_A}, {SIGMA_A}, 0.0]")
    legacy = legacy.replace(", gyro_bias: false", "")
    _, _, signals = _runs(legacy, writer="0.5.0")
    assert signals["nees"][1000:].mean() > 1.15 * means[0.001]
    print("mean NEES at 1 ms, 2 ms:", means, "with 0.5.0's per-step sigma at 1 ms:", signals["nees"][1000:].mean())


def test_the_gyro_bias_is_estimated_within_its_sigma():
    """Each run's gyro has its own bias, drawn from the filter's prior N(0, 0.01²); the filter's
    bias estimate errs by its σ ((b̂ − b)²/σ_b² averages 1: χ²(1) over runs) and its NEES of
    the vehicle's state stays in its band. Without the bias state the same runs are far off."""
    text = TEXT.replace("gyro_bias: false", "gyro_bias: true, gyro_bias_std: 0.01")
    biases = np.random.default_rng(11).normal(0.0, 0.01, RUNS)
    mass = default_vehicle().mass
    base, _, signals = _runs(text, per_run=lambda i: {"sensors.rate.bias": float(biases[i]),
                                                     "disturbances[0].std": [SIGMA_A * mass] * 2},
                             signals=("nees", "estimate_gyro_bias", "variance_gyro_bias"))
    settled = slice(SETTLED, None)
    normalised = (signals["estimate_gyro_bias"][settled] - biases) ** 2 / signals["variance_gyro_bias"][settled]
    # χ²(1) over 50 runs: its 99 % band (over three sets of seeds and biases: 1.41, 1.18, 1.07)
    low, high = scipy.stats.chi2.ppf([0.005, 0.995], RUNS) / RUNS
    assert low <= normalised.mean() <= high and low <= normalised[-1].mean() <= high, normalised.mean()
    assert np.mean(np.abs(signals["estimate_gyro_bias"][-1] - biases) < 2 * np.sqrt(signals["variance_gyro_bias"][-1])) >= 0.9
    mean = signals["nees"][settled].mean(axis=1)
    assert _in_band(mean, RUNS) >= IN_BAND and mean.mean() == pytest.approx(6.0, rel=NEES_SCATTER)
    _, _, without = _runs(TEXT, per_run=lambda i: {"sensors.rate.bias": float(biases[i]),
                                                  "disturbances[0].std": [SIGMA_A * mass] * 2})
    assert without["nees"][settled].mean() > 3 * mean.mean()
    print("bias: normalised error", normalised.mean(), "NEES", mean.mean(), "without the state",
          without["nees"][settled].mean())


FLIGHT_COMPUTER = """\
duration: 0.05
trajectory: {type: circle, radius: 1.0, period: 12.566370614359172}
model: {mass: 1.0, gravity: 1.0, inertia: 1.0, arm: 1.0}
plant: {actuator: {time_constant: 0.001}}
controller: {Q: [10, 10, 10, 10, 10, 10], R: [1, 1], rate: 100}
sensors:
  position: {rate: 100, std: [0.002, 0.002], seed: 1}
  attitude: {rate: 500, std: 0.002, seed: 2}
  rate: {rate: 500, std: 0.005, seed: 3}
estimator: {type: kalman, process_noise_density: [3.0e-6, 1.0e-5, 0.0]}
"""


@pytest.mark.parametrize("change, code, message", [
    # an exact attitude sensor with no attitude process noise: S = H P Hᵀ + R singular
    # (flown, or stopped where the estimate stops being finite: exit 1, one line)
    ({"std: 0.002,": "std: 0.0,"}, (0, 1), None),
    ({"std: [0.002, 0.002]": "std: [1.0e-300, 1.0e-300]"}, (0, 1), None),   # σ² underflows to 0
    ({"estimator: {type: kalman,": "estimator: {type: kalman, initial_std: [1.0e-300, 1, 1, 1, 1, 1],"}, (0, 1),
     None),
    # a covariance that overflows: NaN estimates and commands, once reported as "completed"
    ({"estimator: {type: kalman,": "estimator: {type: kalman, initial_std: [1.0e308, 1, 1, 1, 1, 1],"}, 1,
     "the estimator's state or covariance is not finite at step 0"),
], ids=["exact attitude", "underflowing position std", "underflowing initial std", "overflowing initial std"])
def test_a_singular_or_overflowing_covariance_is_never_a_traceback(tmp_path, capsys, change, code, message):
    """numpy's LinAlgError ('Singular matrix') in the update or the NEES ended such runs with a traceback."""
    from planquad.cli import main

    text = FLIGHT_COMPUTER
    for old, new in change.items():
        assert old in text
        text = text.replace(old, new, 1)
    (tmp_path / "fc.yaml").write_text(text)
    with np.errstate(all="ignore"):
        assert main(["run", str(tmp_path / "fc.yaml"), "--log", str(tmp_path / "fc.mcap")]) in (
            code if isinstance(code, tuple) else (code,))
    err = capsys.readouterr().err
    assert "Traceback" not in err and len(err.strip().splitlines()) <= 1, err
    if message:
        assert message in err.strip().splitlines()[-1]


def test_the_singular_fallback_solves_each_sample_as_numpy_does():
    """The solve of 0.6.0's logs (numpy_solve, planquad.version.BEFORE_FIXED_SOLVE): only a
    singular sample takes the pseudo-inverse; the others keep numpy's bits."""
    from planquad.avionics.estimator import _solve

    rng = np.random.default_rng(0)
    a, b = rng.normal(size=(4, 3, 3)), rng.normal(size=(4, 3, 2))
    a[2] = 0.0
    a[2, 0, 0] = 2.0
    out = _solve(a, b, fixed=False)
    for s in (0, 1, 3):
        assert np.array_equal(out[s], np.linalg.solve(a[s], b[s]))
    assert np.array_equal(out[2], np.linalg.pinv(a[2]) @ b[2])
