"""A turbulent run's start before and after the all-pole lfilter in C, in one run (issue 25, item 3).

    python bench/bench_turbulence_start.py BEFORE [AFTER] [--repeat 6] [--duration 2]

Each commit (AFTER default: HEAD) is exported and byte-compiled (bench/before_after.py), and
`planquad run scenarios/wind_hover.yaml` (light Dryden wind, half_kg aerodynamics) of --duration s
is run from each tree in turn, --repeat rounds, with and without `--set wind.turbulence=null`
(the trees' order alternating from one round to the next). Each child reports its wall time,
the run's own "N steps in X s" figure and whether scipy.signal was imported. Prints medians and
the ratios to the run without turbulence of the same tree and round. Asserts nothing.
"""

from __future__ import annotations

import argparse
import os
import re
import statistics
import shutil

from before_after import child_env, export_both, run_child

CHILD = r"""
import atexit, sys, time
start = time.perf_counter()
def done():
    print("BENCH", time.perf_counter() - start, "scipy.signal" in sys.modules, flush=True)
atexit.register(done)
sys.argv = ["planquad", "run", "scenarios/wind_hover.yaml", "--log", sys.argv[1], "--force",
            "--set", "duration=" + sys.argv[2], *sys.argv[3:]]
from planquad.cli.app import console
console()
"""


def one(tree, env, log, duration, *extra):
    out = run_child(CHILD, tree, env, log, duration, *extra)
    wall, signal = re.search(r"^BENCH (\S+) (\S+)$", out, re.M).groups()
    steps = float(re.search(r"steps in ([0-9.]+) s", out).group(1))
    return float(wall), steps, signal == "True"


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("before")
    parser.add_argument("after", nargs="?", default="HEAD")
    parser.add_argument("--repeat", type=int, default=6)
    parser.add_argument("--duration", default="2.0")
    args = parser.parse_args()
    tmp, trees = export_both(args.before, args.after, "bench_turbulence_")
    env = child_env()
    print(f"load {os.getloadavg()}")
    rows = {(name, turb): [] for name in trees for turb in (True, False)}
    try:
        for r in range(args.repeat):
            order = list(trees) if r % 2 == 0 else list(reversed(trees))
            for name in order:
                log = tmp / f"{name}.mcap"
                rows[name, True].append(one(trees[name], env, log, args.duration))
                rows[name, False].append(one(trees[name], env, log, args.duration, "--set", "wind.turbulence=null"))
        print(f"load {os.getloadavg()}")
        for name in trees:
            t, n = rows[name, True], rows[name, False]
            print(f"{name:6s} turbulence: wall {statistics.median(w for w, _, _ in t):.3f} s, steps "
                  f"{statistics.median(s for _, s, _ in t):.3f} s (each {[round(s, 2) for _, s, _ in t]}), "
                  f"scipy.signal {sorted({x for *_, x in t})}; none: wall {statistics.median(w for w, _, _ in n):.3f} s, "
                  f"steps {statistics.median(s for _, s, _ in n):.3f} s; steps ratio "
                  f"{statistics.median(a[1] / b[1] for a, b in zip(t, n)):.2f}x")
        b, a = rows["before", True], rows["after", True]
        print(f"after / before, turbulence, paired by round: wall "
              f"{statistics.median(x[0] / y[0] for x, y in zip(a, b)):.3f}, steps "
              f"{statistics.median(x[1] / y[1] for x, y in zip(a, b)):.3f}")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
