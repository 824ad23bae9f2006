"""What OSQP's settings cost and change in the MPC: one run per variant of SETTINGS.

    python bench/bench_mpc_settings.py [--scenario scenarios/case_b_mpc.yaml] [--duration 2]

For each variant (planquad.controllers.mpc_options.CONDENSED_SETTINGS, the condensed QP's, with one
or two entries changed):
OSQP's mean and max iterations, the wall time per solve (update + solve, CondensedMpc.timing()),
the run's real-time factor, and how far its rotor commands and its position error move from
the shipped settings' (max |Δ thrust_cmd| over the run, N; Δ RMS error, m). A variant's log
would not verify as the shipped settings' (they are recorded in the summary): this only
measures. Asserts nothing; wall times are this machine's (compare the ratios).
"""

from __future__ import annotations

import argparse
import pathlib
import sys
import tempfile
import time

sys.path[:0] = [str(pathlib.Path(__file__).resolve().parents[1])]

import numpy as np  # noqa: E402

import planquad  # noqa: E402
from planquad.controllers import mpc as mpc_module  # noqa: E402
# 0.7.0's QP, condensed onto the commands: its settings (0.6.0's sparse QP used mpc_options.SETTINGS)
from planquad.controllers.mpc_options import CONDENSED_SETTINGS as SETTINGS  # noqa: E402
from planquad.scenario.loader import load_resolved  # noqa: E402

VARIANTS = {
    "shipped": {},
    "check_termination 5": {"check_termination": 5},
    "check_termination 10": {"check_termination": 10},
    "eps 1e-5": {"eps_abs": 1e-5, "eps_rel": 1e-5},
    "eps 1e-5, check 5": {"eps_abs": 1e-5, "eps_rel": 1e-5, "check_termination": 5},
    "polishing": {"polishing": True},
    "no adaptive rho": {"adaptive_rho": False},
    "rho 1 (the sparse QP's)": {"rho": 1.0},
    "cold start": {"warm_starting": False},
}

BOUND: list = []
_bind = mpc_module.MpcLaw.bind


def _recording_bind(self, S):
    BOUND.append(_bind(self, S))
    return BOUND[-1]


mpc_module.MpcLaw.bind = _recording_bind


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="scenarios/case_b_mpc.yaml")
    parser.add_argument("--duration", type=float, default=2.0)
    args = parser.parse_args()
    base = load_resolved(args.scenario)
    shipped = dict(SETTINGS)
    print(f"{args.scenario}, {args.duration:g} s, planquad {planquad.__version__}")
    print(f"{'variant':<24}{'iter':>7}{'max':>6}{'solve ms':>10}{'RTF':>7}{'max |dF| N':>12}{'d rms e m':>11}{'fallb':>6}")
    reference = None
    with tempfile.TemporaryDirectory() as folder:
        for name, change in VARIANTS.items():
            SETTINGS.clear()
            SETTINGS.update({**shipped, **change})
            s = base.with_overrides({"duration": args.duration, "log": f"{folder}/{len(BOUND)}.mcap"})
            BOUND.clear()
            started = time.perf_counter()
            result = planquad.fly(s, fly_unflyable=True)
            wall = time.perf_counter() - started
            steps = result.steps
            timing, section = BOUND[-1].timing(), result.summary.raw["mpc"]
            rms = result.summary["error"]["rms_position_error"]
            if reference is None:
                reference = (steps.thrust_cmd.copy(), rms)
            dF = float(np.abs(steps.thrust_cmd - reference[0]).max())
            print(f"{name:<24}{section['mean_iterations']:>7.1f}{section['max_iterations']:>6}"
                  f"{timing['mean'] * 1e3:>10.3f}{args.duration / wall:>7.2f}{dF:>12.2e}{rms - reference[1]:>11.1e}"
                  f"{section['fallbacks']:>6}")
    SETTINGS.clear()
    SETTINGS.update(shipped)


if __name__ == "__main__":
    main()
