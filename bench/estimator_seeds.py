"""The Kalman filter's figures over sets of seeds, not one (docs/flight_computer.md, "The Kalman
filter"): tests/avionics/test_estimator.py's hover Monte Carlo (50 runs of 3 s) repeated with
`--sets` disjoint sets of seeds. Prints, per set, the mean NEES after the first second, the share
of steps whose 50-run mean lies in its 95 % χ² band, and the RMS position error over the sensor's
σ; then the mean and the 2.5–97.5 % range over the sets."""

import argparse
import pathlib
import sys

import numpy as np
import scipy.stats

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "tests" / "avionics"))
from test_estimator import RUNS, SETTLED, SIGMA_A, TEXT, _runs  # noqa: E402

from planquad.sim.plant import default_vehicle  # noqa: E402


def one_set(k: int) -> tuple[float, float, float]:
    mass, first = default_vehicle().mass, 1_000_000 * (k + 1)
    _, x, s = _runs(TEXT, per_run=lambda i: {
        "disturbances[0].seed": first + i, "disturbances[0].std": [SIGMA_A * mass] * 2,
        **{f"sensors.{c}.seed": first + 1000 * (j + 1) + i for j, c in enumerate(("position", "attitude", "rate"))}},
        signals=("nees", "estimate_X"))
    mean = s["nees"][SETTLED:].mean(axis=1)
    low, high = scipy.stats.chi2.ppf([0.025, 0.975], 6 * RUNS) / RUNS
    rms = np.sqrt(np.mean((x[SETTLED:, :, 0] - s["estimate_X"][SETTLED:]) ** 2)) / 0.005
    return float(mean.mean()), float(np.mean((mean >= low) & (mean <= high))), float(rms)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--sets", type=int, default=10)
    rows = np.array([one_set(k) for k in range(parser.parse_args().sets)])
    for row in rows:
        print("mean NEES %.3f  in band %.1f %%  RMS X / sigma %.4f" % (row[0], 100 * row[1], row[2]))
    for name, column in zip(("mean NEES", "in band", "RMS X / sigma"), rows.T):
        print(f"{name}: mean {column.mean():.4f}, 2.5-97.5 % {np.percentile(column, 2.5):.4f} .. "
              f"{np.percentile(column, 97.5):.4f}")


if __name__ == "__main__":
    main()
