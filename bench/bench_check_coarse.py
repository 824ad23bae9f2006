"""Issue 25, item 3: `planquad check`'s coarse grid against an earlier commit's, in one process.

    python bench/bench_check_coarse.py [--before main] [--repeat 41]

For Case B (20 s) and scenarios/waypoint_course.yaml (30 s): `planquad check`'s full report and
`planquad run`'s verdict-only pre-flight with this tree's planquad/reference/coarse_check.py and
with the --before commit's (read by `git show`, loaded as a module and passed to feasibility
in its place; the same for planquad/reference/waypoints.py's _evaluate, the minimum-snap
evaluation the waypoint course's check spends a third of its time in, and for
planquad/reference/inversion.py's reference_from_flat, as feasibility calls it), and the same
check on every grid point (the coarse grid off, with the --before commit's _evaluate and
reference_from_flat: the baseline), all taken in turn.
Prints, for each, the median wall time and the least CPU time (time.process_time) in ms and in
ms per simulated second, and each as a ratio to every grid point's; the points evaluated; the
load average before and after. Asserts nothing: compare the ratios.
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import pathlib
import statistics
import subprocess
import sys
import tempfile
import time

from planquad.experiments.run import check
from planquad.reference import feasibility, waypoints
from planquad.scenario.loader import load_resolved

SCENARIOS = ("scenarios/case_b.yaml", "scenarios/waypoint_course.yaml")


def module_of(revision: str, file: str, name: str):
    """The module planquad/reference/`file` at `revision`, loaded as `name`."""
    source = subprocess.run(["git", "show", f"{revision}:planquad/reference/{file}"],
                            check=True, capture_output=True, text=True).stdout
    path = pathlib.Path(tempfile.mkdtemp(prefix="planquad-coarse-")) / f"{name}.py"
    path.write_text(source)
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module            # its dataclasses look their module up
    spec.loader.exec_module(module)
    return module


def with_coarse(function, scenario, evaluate=None, reference=None, **kw):
    """check(scenario) with `function` as feasibility's coarse check (None: every grid point),
    `evaluate` as waypoints._evaluate and `reference` as feasibility's reference_from_flat
    (None: this tree's)."""
    real_check, real_stride, real_evaluate = feasibility.check_coarse, feasibility.node_stride, waypoints._evaluate
    real_reference = feasibility.reference_from_flat
    if function is None:
        feasibility.node_stride = lambda *a: None
    else:
        feasibility.check_coarse = function
    waypoints._evaluate = evaluate or real_evaluate
    feasibility.reference_from_flat = reference or real_reference
    try:
        return check(scenario, **kw)
    finally:
        feasibility.check_coarse, feasibility.node_stride = real_check, real_stride
        waypoints._evaluate, feasibility.reference_from_flat = real_evaluate, real_reference


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--before", default="main")
    parser.add_argument("--repeat", type=int, default=41)
    args = parser.parse_args()
    before = module_of(args.before, "coarse_check.py", "coarse_check_before").check_coarse
    evaluate = module_of(args.before, "waypoints.py", "waypoints_before")._evaluate
    reference = module_of(args.before, "inversion.py", "inversion_before").reference_from_flat
    after = feasibility.check_coarse
    print(f"load {os.getloadavg()[0]:.2f}; before = {args.before}, after = this tree; {args.repeat} in turn")
    for path in SCENARIOS:
        s = load_resolved(pathlib.Path(path))
        runs = {"every grid point": lambda s=s: with_coarse(None, s, evaluate, reference),
                "check, before": lambda s=s: with_coarse(before, s, evaluate, reference),
                "check, after": lambda s=s: with_coarse(after, s),
                "run's verdict, before": lambda s=s: with_coarse(before, s, evaluate, reference,
                                                                 verdict_only=True),
                "run's verdict, after": lambda s=s: with_coarse(after, s, verdict_only=True)}
        points = {name: run().evaluated for name, run in runs.items()}
        wall, cpu = {name: [] for name in runs}, {name: [] for name in runs}
        for _ in range(args.repeat):
            for name, run in runs.items():
                started, started_cpu = time.perf_counter(), time.process_time()
                run()
                cpu[name].append(time.process_time() - started_cpu)
                wall[name].append(time.perf_counter() - started)
        w = {name: statistics.median(v) for name, v in wall.items()}
        c = {name: min(v) for name, v in cpu.items()}
        print(f"{path} ({s.duration:g} s):")
        for name in runs:
            print(f"  {name:22} wall {w[name] * 1e3:7.2f} ms = {w[name] * 1e3 / s.duration:.4f} ms/s "
                  f"({w[name] / w['every grid point']:.3f});  CPU {c[name] * 1e3:6.2f} ms = "
                  f"{c[name] * 1e3 / s.duration:.4f} ms/s ({c[name] / c['every grid point']:.3f});  "
                  f"{points[name]:,} points")
    print(f"load {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    sys.exit(main())
