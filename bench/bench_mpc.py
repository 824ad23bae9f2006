"""The MPC's speed: real-time factor of one run and its solve times, beside the LQR at the same rate.

    python bench/bench_mpc.py [--scenario scenarios/case_b_mpc.yaml] [--duration 5] [--horizons 10,20,40]
                              [--rates 50,100]

For each horizon and rate: one `fly` of the scenario by the MPC (logged, as `planquad run` does),
its real-time factor (simulated / wall seconds), OSQP's mean iterations, and the wall time per
solve (update + solve, mean and max: RunningMpc.timing(), never logged); and the same scenario
flown by the discrete LQR at the same rate (the paper's law on the flight computer, its commands
clipped by the rotors) for the ratio. Prints the table. Asserts nothing; wall times are this
machine's (the ratios are what compares).
"""

from __future__ import annotations

import argparse
import pathlib
import platform
import sys
import tempfile
import time

sys.path[:0] = [str(pathlib.Path(__file__).resolve().parents[1])]

import planquad  # noqa: E402
from planquad.controllers import mpc as mpc_module  # noqa: E402
from planquad.scenario.loader import load_resolved  # noqa: E402

BOUND: list = []          # every running MPC the runs bind: their timing() after the run
_bind = mpc_module.MpcLaw.bind


def _recording_bind(self, S):
    BOUND.append(_bind(self, S))
    return BOUND[-1]


mpc_module.MpcLaw.bind = _recording_bind


def fly(scenario):
    started = time.perf_counter()
    result = planquad.fly(scenario, fly_unflyable=True)
    return result, time.perf_counter() - started


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="scenarios/case_b_mpc.yaml")
    parser.add_argument("--duration", type=float, default=5.0)
    parser.add_argument("--horizons", default="10,20,40")
    parser.add_argument("--rates", default="50,100")
    args = parser.parse_args()
    base = load_resolved(args.scenario)
    print(f"{args.scenario}, {args.duration:g} s; {platform.processor() or platform.machine()}, "
          f"planquad {planquad.__version__}")
    print(f"{'law':<16}{'rate':>6}{'N':>5}{'outcome':>11}{'max e':>9}{'rms e':>9}{'sat':>7}"
          f"{'RTF':>8}{'iter':>7}{'solve ms':>10}{'max ms':>9}")
    with tempfile.TemporaryDirectory() as folder:
        for rate in (float(r) for r in args.rates.split(",")):
            common = {"duration": args.duration, "controller.rate": rate, "log": f"{folder}/run.mcap"}
            lqr = base.with_overrides({**common, "controller": {"rate": rate, "Q": list(base.weights.Q),
                                                                 "R": list(base.weights.R)}})
            result, wall = fly(lqr)
            rtf_lqr = args.duration / wall
            e = result.summary["error"]
            print(f"{'LQR (clipped)':<16}{rate:>6g}{'-':>5}{result.summary['outcome']:>11}"
                  f"{e['max_position_error']:>9.4f}{e['rms_position_error']:>9.4f}{e['saturated_steps']:>7}"
                  f"{rtf_lqr:>8.2f}")
            for horizon in (int(n) for n in args.horizons.split(",")):
                mpc = base.with_overrides({**common, "controller.horizon": horizon})
                BOUND.clear()
                result, wall = fly(mpc)
                timing = BOUND[-1].timing() if BOUND else None
                section = result.summary.raw.get("mpc", {})
                e = result.summary["error"]
                print(f"{'MPC':<16}{rate:>6g}{horizon:>5}{result.summary['outcome']:>11}"
                      f"{e['max_position_error']:>9.4f}{e['rms_position_error']:>9.4f}{e['saturated_steps']:>7}"
                      f"{args.duration / wall:>8.2f}{section.get('mean_iterations', 0):>7.1f}"
                      + ("" if timing is None else f"{timing['mean'] * 1e3:>10.3f}{timing['max'] * 1e3:>9.3f}"))


if __name__ == "__main__":
    main()
