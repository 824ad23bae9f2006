"""A Monte Carlo of the MPC against the clipped discrete LQR on the two saturating cases.

    python bench/mpc_monte_carlo.py [--samples 1000] [--duration 4] [--rate 100] [--horizon 10]
                                    [--cases case_b,figure_eight] [--out sweeps/mpc_mc]

For each case (Case B with its rotors at 0.3 N, scenarios/case_b_mpc.yaml; the aggressive
figure-eight at 0.45 N, scenarios/figure_eight_aggressive_mpc.yaml) the same plants, drawn as
scenarios/case_b_monte_carlo.yaml draws them (mass uniform [0.3, 1.2], inertia normal(1.7, 0.2),
the rotor lag's time constant log-uniform [0.5, 5] ms) and the arm uniform [0.96, 1.06]
(± 5 % about the cases' 1.01), seed 0, fly under each law as a `planquad sweep` does (run_sweep:
the samples of one law step together in one mujoco.batch, the MPC a solver per plant), both at
the same rate on the flight computer with the same 2 m abort. Prints per case and law: the
median and 95th percentile of the max and RMS position error over the plants, the fraction
diverged, saturated steps (median, and the fraction of plants with any), and per plant the
fraction where the MPC's RMS (and max) error is below the LQR's; and the sweep's throughput
(plant-steps per second). `--out` keeps each table as CSV. Asserts nothing.
"""

from __future__ import annotations

import argparse
import pathlib
import platform
import sys
import time

sys.path[:0] = [str(pathlib.Path(__file__).resolve().parents[1])]

import numpy as np  # noqa: E402

import planquad  # noqa: E402
from planquad.experiments.sweep import run_sweep  # noqa: E402
from planquad.scenario.loader import load_resolved  # noqa: E402
from planquad.scenario.sweep_spec import SweepSpec  # noqa: E402

CASES = {"case_b": "scenarios/case_b_mpc.yaml", "figure_eight": "scenarios/figure_eight_aggressive_mpc.yaml"}
VARY = (("plant.mass", "uniform", 0.3, 1.2), ("plant.inertia", "normal", 1.7, 0.2),
        ("plant.actuator.time_constant", "loguniform", 0.0005, 0.005), ("plant.arm", "uniform", 0.96, 1.06))


def laws(base, rate: float, horizon: int, duration: float) -> dict:
    common = {"duration": duration, "abort": {"position_error": 2.0}}
    lqr = base.with_overrides({**common, "controller": {"rate": rate, "Q": list(base.weights.Q),
                                                        "R": list(base.weights.R)}})
    mpc = base.with_overrides({**common, "controller.rate": rate, "controller.horizon": horizon})
    return {"LQR (clipped)": lqr, "MPC": mpc}


def row(columns: dict, n_steps: int) -> dict:
    flown = np.isin(columns["status"], ("ok", "diverged"))
    diverged = columns["status"][flown] == "diverged"
    peak, rms = columns["max_position_error"][flown], columns["rms_position_error"][flown]
    saturated = columns["saturated_steps"][flown]
    return {"flown": int(flown.sum()), "max_p50": np.median(peak), "max_p95": np.percentile(peak, 95),
            "rms_p50": np.median(rms), "rms_p95": np.percentile(rms, 95), "diverged": diverged.mean(),
            "sat_p50": np.median(saturated) / n_steps, "sat_any": (saturated > 0).mean()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=1000)
    parser.add_argument("--duration", type=float, default=4.0)
    parser.add_argument("--rate", type=float, default=100.0)
    parser.add_argument("--horizon", type=int, default=10)
    parser.add_argument("--cases", default="case_b,figure_eight")
    parser.add_argument("--nthread", type=int, default=2)
    parser.add_argument("--out", default=None)
    args = parser.parse_args()
    spec = SweepSpec(samples=args.samples, seed=0, vary=VARY)
    print(f"{args.samples} plants, {args.duration:g} s, {args.rate:g} Hz, MPC horizon {args.horizon}; "
          f"{platform.processor() or platform.machine()}, planquad {planquad.__version__}", flush=True)
    for case in args.cases.split(","):
        base = load_resolved(CASES[case])
        results = {}
        for name, scenario in laws(base, args.rate, args.horizon, args.duration).items():
            started = time.perf_counter()
            result = run_sweep(scenario, spec, nthread=args.nthread)
            wall = time.perf_counter() - started
            results[name] = (result, wall, scenario.n_steps)
            if args.out:
                folder = pathlib.Path(args.out)
                folder.mkdir(parents=True, exist_ok=True)
                result.to_frame().to_csv(folder / f"{case}_{name.split()[0].lower()}.csv", index=False)
        print(f"\n{case} ({CASES[case]}): rotors {base.actuator.thrust_min:g}-{base.actuator.thrust_max:g} N")
        print(f"{'law':<15}{'flown':>6}{'max p50':>9}{'max p95':>9}{'rms p50':>9}{'rms p95':>9}{'diverged':>9}"
              f"{'sat p50':>8}{'sat any':>8}{'wall s':>8}{'plant-steps/s':>14}")
        for name, (result, wall, n_steps) in results.items():
            r = row(result.columns, n_steps)
            print(f"{name:<15}{r['flown']:>6}{r['max_p50']:>9.4f}{r['max_p95']:>9.4f}{r['rms_p50']:>9.4f}"
                  f"{r['rms_p95']:>9.4f}{r['diverged']:>9.1%}{r['sat_p50']:>8.1%}{r['sat_any']:>8.1%}"
                  f"{wall:>8.1f}{result.steps_per_second:>14,.0f}")
        lqr, mpc = results["LQR (clipped)"][0].columns, results["MPC"][0].columns
        both = np.isin(lqr["status"], ("ok", "diverged")) & np.isin(mpc["status"], ("ok", "diverged"))
        better_rms = (mpc["rms_position_error"] < lqr["rms_position_error"])[both].mean()
        better_max = (mpc["max_position_error"] < lqr["max_position_error"])[both].mean()
        saved = ((lqr["status"] == "diverged") & (mpc["status"] == "ok"))[both].mean()
        lost = ((lqr["status"] == "ok") & (mpc["status"] == "diverged"))[both].mean()
        print(f"per plant ({both.sum()}): MPC's RMS error below the LQR's on {better_rms:.1%}, its max error on "
              f"{better_max:.1%}; bounded by the MPC where the LQR diverged on {saved:.1%}, the reverse on {lost:.1%}")
        heavy = np.asarray(results["MPC"][0].columns["plant.mass"]) * base.plant.gravity \
            > 2 * base.actuator.thrust_max * base.actuator.gain
        print(f"plants too heavy to hover at these rotors (m g > 2 thrust_max gain): {heavy.mean():.1%}; "
              f"of the others, MPC RMS below LQR's on "
              f"{(mpc['rms_position_error'] < lqr['rms_position_error'])[both & ~heavy].mean():.1%}, diverged "
              f"LQR {(lqr['status'] == 'diverged')[both & ~heavy].mean():.1%} / MPC "
              f"{(mpc['status'] == 'diverged')[both & ~heavy].mean():.1%}", flush=True)


if __name__ == "__main__":
    main()
