"""The MPC's real-time factor in a single run, CPU and wall, beside the clipped LQR, interleaved.

    python bench/bench_mpc_rtf.py [--scenario scenarios/case_b_mpc.yaml] [--duration 20]
                                  [--laws lqr,daqp,osqp] [--rounds 2]

Each round flies the scenario once per law, in this order, in one process after a warm-up of
each (imports, first use): `lqr` the discrete LQR at the scenario's controller.rate (clipped by
the rotors), `daqp` and `osqp` the MPC with that controller.solver, `mpc` the scenario as it is
(for a release without controller.solver: run with PYTHONPATH at its `git archive`, e.g. 0.7.0's
e7f4860, and --laws lqr,mpc). Each run is logged as `planquad run` logs it. Prints per run the
real-time factor in wall time and in the process's CPU time (simulated s / CPU s): on a machine
shared with other jobs only the CPU one says what the code costs. Asserts nothing.
"""

from __future__ import annotations

import argparse
import pathlib
import sys
import tempfile
import time

sys.path.append(str(pathlib.Path(__file__).resolve().parents[1]))     # after PYTHONPATH: another release's

import planquad  # noqa: E402
from planquad.scenario.loader import load_resolved  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="scenarios/case_b_mpc.yaml")
    parser.add_argument("--duration", type=float, default=20.0)
    parser.add_argument("--laws", default="lqr,daqp,osqp")
    parser.add_argument("--rounds", type=int, default=2)
    args = parser.parse_args()
    base = load_resolved(args.scenario)
    overrides = {"lqr": {"controller": {"rate": base.controller.rate, "Q": list(base.weights.Q),
                                        "R": list(base.weights.R)}},
                 "daqp": {"controller.solver": "daqp"}, "osqp": {"controller.solver": "osqp"}, "mpc": {}}
    laws = args.laws.split(",")
    print(f"{args.scenario}, {args.duration:g} s; planquad {planquad.__version__} ({planquad.__file__})")
    with tempfile.TemporaryDirectory() as folder:
        log = f"{folder}/run.mcap"

        def fly(law: str, duration: float) -> tuple[float, float]:
            scenario = base.with_overrides({"duration": duration, "log": log, **overrides[law]})
            started, cpu = time.perf_counter(), time.process_time()
            planquad.fly(scenario, fly_unflyable=True, force=True, log=log)
            return time.perf_counter() - started, time.process_time() - cpu

        for law in laws:
            fly(law, 0.1)
        for _ in range(args.rounds):
            for law in laws:
                wall, cpu = fly(law, args.duration)
                print(f"{law:5s}  wall RTF {args.duration / wall:6.2f}  CPU RTF {args.duration / cpu:6.2f}  "
                      f"CPU {cpu:.2f} s", flush=True)


if __name__ == "__main__":
    main()
