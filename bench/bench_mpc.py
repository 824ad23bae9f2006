"""The MPC's speed: real-time factor of one run and its solve times, beside the LQR at the same rate.

    python bench/bench_mpc.py [--scenario scenarios/case_b_mpc.yaml] [--duration 5] [--horizons 10,20,40]
                              [--rates 50,100] [--variants daqp,osqp,sparse] [--sweep 20]

For each horizon and rate: one `fly` of the scenario by the MPC (logged, as `planquad run` does),
its real-time factor (simulated / wall seconds) and that as a ratio to the LQR's in the same run
(×LQR), the solver's mean iterations, and the wall time per solve (the solver's call, mean and
max: timing() of the running MPC, never logged); and the same scenario flown by the discrete LQR at the same
rate (the paper's law on the flight computer, its commands clipped by the rotors). With --sweep S:
a sweep of S plants (mass uniform [0.4, 0.6], 1 s) under each law at each rate and the largest
horizon, its throughput in plant-steps per second (run_sweep, as `planquad sweep` flies it).
Prints the tables. Asserts nothing; wall times are this machine's (the ratios are what compares).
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


# The MPC the runs fly: "daqp" (0.8.0's default), "osqp" (controller.solver: osqp, 0.7.0's condensed
# QP) or "sparse" (0.6.0's QP on OSQP, bound here: not a scenario field).
FORMULATION = ["daqp"]


def _recording_bind(self, S):
    if FORMULATION[0] == "sparse":
        self.last = mpc_module.RunningMpc(self, S)
        BOUND.append(self.last)
    else:
        BOUND.append(_bind(self, S))
    return BOUND[-1]


mpc_module.MpcLaw.bind = _recording_bind


CPU: list = []            # the process's CPU seconds of the latest fly (beside its wall seconds)


def fly(scenario):
    started, cpu = time.perf_counter(), time.process_time()
    result = planquad.fly(scenario, fly_unflyable=True, log=scenario.log, force=True)
    CPU[:] = [time.process_time() - cpu]
    return result, time.perf_counter() - started


def sweep_throughput(scenario, samples: int) -> float:
    """Plant-steps per second of a sweep of `samples` plants of the scenario, 1 s each."""
    from planquad.experiments.sweep import run_sweep
    from planquad.scenario.sweep_spec import SweepSpec

    spec = SweepSpec(samples=samples, seed=0, vary=(("plant.mass", "uniform", 0.4, 0.6),))
    return run_sweep(scenario.with_overrides({"duration": 1.0}), spec, nthread=2).steps_per_second


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="scenarios/case_b_mpc.yaml")
    parser.add_argument("--duration", type=float, default=5.0)
    parser.add_argument("--horizons", default="10,20,40")
    parser.add_argument("--rates", default="50,100")
    parser.add_argument("--variants", default="daqp",
                        help="the MPCs: daqp (0.8.0's), osqp (0.7.0's condensed QP), sparse (0.6.0's), e.g. daqp,osqp")
    parser.add_argument("--sweep", type=int, default=0, help="plants in a sweep per law (0: none)")
    args = parser.parse_args()
    base = load_resolved(args.scenario)
    print(f"{args.scenario}, {args.duration:g} s; {platform.processor() or platform.machine()}, "
          f"planquad {planquad.__version__}")
    print(f"{'law':<16}{'rate':>6}{'N':>5}{'outcome':>11}{'max e':>9}{'rms e':>9}{'sat':>7}"
          f"{'RTF':>8}{'xLQR':>7}{'iter':>7}{'solve ms':>10}{'max ms':>9}{'CPU RTF':>9}{'xLQR':>7}")
    throughput = {}
    with tempfile.TemporaryDirectory() as folder:
        for law in ({"controller.horizon": 10}, {"controller": {"rate": 100.0, "Q": list(base.weights.Q),
                                                                "R": list(base.weights.R)}}):
            fly(base.with_overrides({"duration": 0.1, "log": f"{folder}/warm.mcap", **law}))   # imports, first use
        for rate in (float(r) for r in args.rates.split(",")):
            common = {"duration": args.duration, "controller.rate": rate, "log": f"{folder}/run.mcap"}
            lqr = base.with_overrides({**common, "controller": {"rate": rate, "Q": list(base.weights.Q),
                                                                 "R": list(base.weights.R)}})
            result, wall = fly(lqr)
            rtf_lqr, cpu_lqr = args.duration / wall, args.duration / CPU[0]
            e = result.summary["error"]
            print(f"{'LQR (clipped)':<16}{rate:>6g}{'-':>5}{result.summary['outcome']:>11}"
                  f"{e['max_position_error']:>9.4f}{e['rms_position_error']:>9.4f}{e['saturated_steps']:>7}"
                  f"{rtf_lqr:>8.2f}{'':>33}{cpu_lqr:>9.2f}")
            for horizon, formulation in ((int(n), f) for n in args.horizons.split(",")
                                         for f in args.variants.split(",")):
                mpc = base.with_overrides({**common, "controller.horizon": horizon,
                                           "controller.solver": "daqp" if formulation == "daqp" else "osqp"})
                FORMULATION[0] = formulation
                BOUND.clear()
                result, wall = fly(mpc)
                timing = BOUND[-1].timing() if BOUND else None
                section = result.summary.raw.get("mpc", {})
                e = result.summary["error"]
                print(f"{'MPC ' + formulation:<16}{rate:>6g}{horizon:>5}{result.summary['outcome']:>11}"
                      f"{e['max_position_error']:>9.4f}{e['rms_position_error']:>9.4f}{e['saturated_steps']:>7}"
                      f"{args.duration / wall:>8.2f}{args.duration / wall / rtf_lqr:>7.3f}"
                  f"{section.get('mean_iterations', 0):>7.1f}"
                      + ("" if timing is None else f"{timing['mean'] * 1e3:>10.3f}{timing['max'] * 1e3:>9.3f}")
                      + f"{args.duration / CPU[0]:>9.2f}{args.duration / CPU[0] / cpu_lqr:>7.3f}")
            if args.sweep:                          # the first variant named (0.8.0's by default)
                FORMULATION[0] = args.variants.split(",")[0]
                mpc = mpc.with_overrides({"controller.solver": "daqp" if FORMULATION[0] == "daqp" else "osqp"})
                throughput[rate] = (sweep_throughput(lqr, args.sweep), sweep_throughput(mpc, args.sweep), horizon)
    for rate, (lqr_rate, mpc_rate, horizon) in throughput.items():
        print(f"sweep of {args.sweep} plants, 1 s, {rate:g} Hz: LQR {lqr_rate:,.0f} plant-steps/s, MPC (N = {horizon}) "
              f"{mpc_rate:,.0f} plant-steps/s ({mpc_rate / lqr_rate:.3f}x)")


if __name__ == "__main__":
    main()
