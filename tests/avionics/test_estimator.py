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

from planquad.experiments.assemble import initial_state, law_for, plant_for
from planquad.scenario.loader import parse_scenario
from planquad.sim.plant import default_vehicle
from planquad.sim.sampled import SampledLoop
from planquad.vehicle.dynamics import jacobians

RUNS = 50
SIGMA_A = 0.05             # m/s², the process noise of the filter and of the truth
SETTLED = 1000             # steps: after the start's transient (the filter starts from P(0))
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
estimator: {{type: kalman, process_noise: [{SIGMA_A}, {SIGMA_A}, 0.0]}}
disturbances: [{{type: white_force, std: [{SIGMA_A}, {SIGMA_A}]}}]
"""


@pytest.fixture(scope="module")
def monte_carlo():
    base = parse_scenario(TEXT, source="mc.yaml", defaults=default_vehicle())
    mass = base.plant.mass
    samples = [base.with_overrides({"disturbances[0].seed": i, "disturbances[0].std": [SIGMA_A * mass] * 2,
                                    **{f"sensors.{c}.seed": 1000 * (j + 1) + i
                                       for j, c in enumerate(("position", "attitude", "rate"))}})
               for i in range(RUNS)]
    law = law_for(samples[0])
    loop = SampledLoop([plant_for(s, law, artefacts=False) for s in samples], law, initial_state(base),
                       max_position_error=10.0, disturbances=[s.disturbances for s in samples],
                       sensors=[s.sensors for s in samples])
    names = loop.law.signal_names
    estimate = [names.index(f"estimate_{c}") for c in ("X", "Xdot", "Z", "Zdot", "theta", "thetadot")]
    xs, estimates, nees = [], [], []

    def keep(block):
        xs.append(block.x.copy())
        estimates.append(block.signals[:, :, estimate].copy())
        nees.append(block.signals[:, :, names.index("nees")].copy())

    assert loop.run(base.n_steps, keep) == "completed"
    return base, np.concatenate(xs), np.concatenate(estimates), np.concatenate(nees)


def test_the_mean_nees_lies_in_its_chi_square_band(monte_carlo):
    _, _, _, nees = monte_carlo
    mean = nees[SETTLED:].mean(axis=1)                                   # (steps,)
    low, high = scipy.stats.chi2.ppf([0.025, 0.975], 6 * RUNS) / RUNS
    inside = np.mean((mean >= low) & (mean <= high))
    assert inside >= IN_BAND, f"mean NEES inside [{low:.2f}, {high:.2f}] on {inside:.1%} of the steps"
    assert mean.mean() == pytest.approx(6.0, rel=0.05)


def _riccati(base) -> np.ndarray:
    """The filter's error covariance at hover by the Riccati recursion over the run's steps (from
    P(0), as the filter starts), averaged over the settled steps. Shape (6,)."""
    h, v = base.timestep, base.model
    A, _ = jacobians(np.zeros(6), np.array([v.mass * v.gravity, 0.0]), v)
    Phi = scipy.linalg.expm(A * h)
    Qd = np.zeros((6, 6))
    for axis, sigma in enumerate((SIGMA_A, SIGMA_A, 0.0)):
        Qd[2 * axis:2 * axis + 2, 2 * axis:2 * axis + 2] = sigma**2 * np.array(
            [[h**4 / 4, h**3 / 2], [h**3 / 2, h**2]])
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
    options = EstimatorOptions(process_noise=(0.3, 0.2, 0.1))
    batch = ExtendedKalmanFilter(options, nominal, 0.001, x0, std)
    alone = [ExtendedKalmanFilter(options, nominal, 0.001, x0[i:i + 1], {k: v[:, i:i + 1] for k, v in std.items()})
             for i in range(S)]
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
