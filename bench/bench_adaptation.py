"""The adaptation candidates on the issue's targets (docs/controllers.md, "Adaptation").

    python bench/bench_adaptation.py [--samples 1000]

For each candidate: Case B's RMS position error over the last 10 s, the aggressive
figure-eight's max error, the 1,000-plant Monte Carlo (success rate, RMS p99), the
13 × 11 mass × inertia grid (success rate), Case B with 0.45 N rotors (saturating in the
turns) and 0.3 N rotors (the nominal feedforward asks 0.54 N: saturated until the law learns
the lighter plant) and with sensor noise (1 mm, 1 mrad), and the Crazyflie-scale vehicle with a
20 % mass and 36 % inertia error. Numbers, not times: asserts nothing.
"""

from __future__ import annotations

import argparse
import pathlib
import sys

import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))

import planquad  # noqa: E402

CANDIDATES = {
    "none (the paper's law)": False,
    "MRAC, 0.2's defaults (2, 0.1, 2), δĝ free": {"rates": [2.0, 0.1, 2.0], "gravity_bound": 1e6},
    "MRAC, tuned for Case B (2, 0.3, 32), δĝ free": {"rates": [2.0, 0.3, 32.0], "gravity_bound": 1e6},
    "MRAC (2, 0.1, 64), δĝ within ±g/2": {"rates": [2.0, 0.1, 64.0]},
    "MRAC (2, 0.3, 32), δĝ within ±g/2 (default)": True,
}
NOISE = [{"type": "sensor_noise", "std": [0.001, 0.0, 0.001, 0.0, 0.001, 0.0], "seed": 1}]


def _last_half(result) -> float:
    s = result.steps
    e = s.x[:, [0, 2]] - s.x_ref[:, [0, 2]]
    return float(np.sqrt(np.sum(e[len(e) // 2:] ** 2, axis=1).mean()))


def _run(path: str, adaptation, **overrides) -> str:
    s = planquad.load_scenario(path).with_overrides({"controller.adaptation": adaptation, **overrides})
    r = planquad.fly(s, fly_unflyable=True)    # the 0.3 N rotors cannot give the nominal feedforward
    if r.outcome.status != "completed":
        return f"diverged at {r.outcome.steps * s.timestep:.1f} s"
    return f"{_last_half(r):.2e} / {r.summary.error.max_position_error:.3f}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=1000)
    args = parser.parse_args()
    print("| candidate | Case B (RMS last 10 s / max, m) | figure-eight (RMS / max) | Monte Carlo success, "
          "RMS p99 | mass × inertia grid | Case B, 0.45 N rotors | Case B, 0.3 N rotors | Case B, sensor noise | "
          "Crazyflie, model error |")
    print("|---|---|---|---|---|---|---|---|---|")
    for name, adaptation in CANDIDATES.items():
        cells = [_run("scenarios/case_b.yaml", adaptation),
                 _run("scenarios/figure_eight_aggressive.yaml", adaptation)]
        mc = planquad.load_scenario("scenarios/case_b_monte_carlo.yaml").with_overrides(
            {"controller.adaptation": adaptation})
        summary = planquad.sweep(mc, samples=args.samples).summary()
        p99 = (summary.get("rms_position_error_percentiles") or {}).get("p99")
        cells.append(f"{summary['success_rate']:.1%}, {p99:.3f}" if p99 is not None else
                     f"{summary['success_rate']:.1%}")
        grid = planquad.load_scenario("scenarios/case_b_adaptive_sweep.yaml").with_overrides(
            {"controller.adaptation": adaptation})
        cells.append(f"{planquad.sweep(grid).summary()['success_rate']:.1%}")
        cells.append(_run("scenarios/case_b.yaml", adaptation, **{"plant.actuator.thrust_max": 0.45}))
        cells.append(_run("scenarios/case_b.yaml", adaptation, **{"plant.actuator.thrust_max": 0.3}))
        cells.append(_run("scenarios/case_b.yaml", adaptation, disturbances=NOISE))
        cells.append(_run("scenarios/crazyflie.yaml", adaptation, **{"plant.mass": 0.036, "plant.inertia": 1.9e-5}))
        print(f"| {name} | " + " | ".join(cells) + " |", flush=True)


if __name__ == "__main__":
    main()
