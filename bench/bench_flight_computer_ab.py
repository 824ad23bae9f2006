"""The flight-computer sweep of two checkouts, taken in turn: each a ratio to bare `Batch.step`.

    python bench/bench_flight_computer_ab.py BEFORE_TREE [AFTER_TREE] [--samples 200] [--duration 1]
        [--repeat 3] [--ekf-only]

For A/B figures of a change in the native per-step work (planquad/sim/native: ekf.c, avionics.c,
loop.c) whose two versions cannot be loaded in one process (the law's unit is one compiled
module). Each round runs, in turn, one child process per tree (the tree's own .venv/bin/python,
its own planquad); a child times bare `Batch.step` of the sweep's models and the sweep itself
(bench_flight_computer.py's sweep: Case B's flight computer at 100 Hz, 10 ms late, the three
sensors, with and without the EKF, a white force, the fused C loop), interleaved, and prints the
ratio. Reported: the median over rounds of each tree's ratio (steps/s as a share of bare
`Batch.step`'s, in the same process) and AFTER / BEFORE, by wall time and by the process's CPU
time (less moved by a loaded machine's descheduling; bare's CPU time taken before the
sweep's); and the same two shares for the C loop's calls alone (NativeLoop.run, timed in the
child: the sweep less its Python setup, which a short sweep of many plants is mostly). AFTER_TREE
defaults to this checkout.
Asserts nothing.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import statistics
import subprocess

CHILD = r'''
import json, sys, time
sys.path[:0] = [".", "bench"]
import planquad
from planquad.experiments.assemble import plant_for
from planquad.experiments.sweep import sample_scenario
from bench_speed import bare_batch_seconds
from planquad.sim.native import loop as native_loop
inside = {"wall": 0.0, "cpu": 0.0}      # the C loop's own calls (NativeLoop.run): the sweep less its setup
run_block = native_loop.NativeLoop.run
def timed_run(self, k0, k1):
    wall, cpu = time.perf_counter(), time.process_time()
    try:
        return run_block(self, k0, k1)
    finally:
        inside["wall"] += time.perf_counter() - wall
        inside["cpu"] += time.process_time() - cpu
native_loop.NativeLoop.run = timed_run
samples, duration, ekf_only = int(sys.argv[1]), float(sys.argv[2]), sys.argv[3] == "1"
SENSORS = {"position": {"rate": 100, "std": [0.002, 0.002]}, "attitude": {"rate": 500, "std": 0.002},
           "rate": {"rate": 500, "std": 0.005}}
base = {"controller.rate": 100, "controller.delay": 0.01, "sensors": SENSORS,
        "disturbances": [{"type": "white_force", "std": [0.01, 0.01]}]}
variants = {"sensors + EKF": {**base, "estimator": {"type": "kalman"}}}
if not ekf_only:
    variants = {"sensors": base, **variants}
spec = {"samples": samples, "seed": 0, "vary": {"plant.mass": {"uniform": [0.3, 1.2]},
                                               "disturbances.seed": {"integers": [0, 1000]}}}
out = {}
for name, overrides in variants.items():
    whole = planquad.load_scenario("scenarios/case_b.yaml").replace(duration=duration).with_overrides(overrides)
    result = planquad.sweep(whole, spec)                       # warm: the native unit compiled
    models = [plant_for(sample_scenario(whole, result.fields, result.values[i], i)).model
              for i in range(samples)]
    cpu = time.process_time()
    bare = bare_batch_seconds(models, whole.n_steps)
    start, cpu_bare = time.perf_counter(), time.process_time() - cpu
    inside.update(wall=0.0, cpu=0.0)
    planquad.sweep(whole, spec)
    swept, cpu_swept = time.perf_counter() - start, time.process_time() - cpu - cpu_bare
    bare = (bare + bare_batch_seconds(models, whole.n_steps)) / 2   # before and after the sweep
    out[name] = {"bare_s": bare, "sweep_s": swept, "share": bare / swept, "cpu_share": cpu_bare / cpu_swept,
                 "loop_share": bare / inside["wall"], "loop_cpu_share": cpu_bare / inside["cpu"]}
print(json.dumps(out))
'''


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("before", type=pathlib.Path)
    parser.add_argument("after", type=pathlib.Path, nargs="?", default=pathlib.Path(__file__).resolve().parents[1])
    parser.add_argument("--samples", type=int, default=200)
    parser.add_argument("--duration", type=float, default=1.0)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--ekf-only", action="store_true")
    args = parser.parse_args()
    trees = {"before": args.before.resolve(), "after": args.after.resolve()}
    shares: dict = {label: {} for label in trees}
    for _ in range(args.repeat):
        for label, tree in trees.items():
            run = subprocess.run([str(tree / ".venv/bin/python"), "-c", CHILD, str(args.samples), str(args.duration),
                                  "1" if args.ekf_only else "0"], cwd=tree, check=True, capture_output=True, text=True)
            for name, figures in json.loads(run.stdout.splitlines()[-1]).items():
                shares[label].setdefault(name, []).append(figures)
    print(f"{args.samples} samples x {args.duration} s, fused C loop, medians of {args.repeat} rounds "
          f"(before = {trees['before']}, after = {trees['after']})")
    for name in shares["after"]:
        b, a = (statistics.median(f["share"] for f in shares[label][name]) for label in ("before", "after"))
        bare = {label: statistics.median(f["bare_s"] for f in shares[label][name]) for label in trees}
        cb, ca = (statistics.median(f["cpu_share"] for f in shares[label][name]) for label in ("before", "after"))
        print(f"  {name:14} before {b:6.1%}  after {a:6.1%} of bare Batch.step's steps/s  (after / before "
              f"{a / b:.3f}; bare Batch.step {bare['before']:.2f} / {bare['after']:.2f} s); by CPU time "
              f"(the process's, both threads) before {cb:6.1%} after {ca:6.1%} ({ca / cb:.3f})")
        lb, la, lcb, lca = (statistics.median(f[key] for f in shares[label][name])
                            for key in ("loop_share", "loop_cpu_share") for label in ("before", "after"))
        print(f"  {'':14} the C loop's calls alone (the sweep less its Python setup): before {lb:6.1%} after "
              f"{la:6.1%} ({la / lb:.3f}); by CPU time before {lcb:6.1%} after {lca:6.1%} ({lca / lcb:.3f})")


if __name__ == "__main__":
    main()
