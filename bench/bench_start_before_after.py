"""Start-up and fixed costs before and after, in one run (issue 25, item 3).

    python bench/bench_start_before_after.py BEFORE [AFTER] [--repeat 9]

Each commit (AFTER default: HEAD) is exported with `git archive` into a temporary folder and
byte-compiled, and run from there with PYTHONPATH (both trees alike, not through the editable
install; bench/before_after.py). In turn, --repeat times: a fresh process that imports mujoco and steps Case B's
model bare, and `planquad run scenarios/case_b.yaml` of each tree (the two trees' order
alternating from one round to the next). Then, once per tree in a
fresh process: the pre-flight check of Case B at 20 s and 3,000 s and of
scenarios/waypoint_course.yaml (ms per simulated second, median of 3), and the gain
schedule of Case B's 20 s over the simulation's own time (median of 5 in turn), and a sweep
of --samples Case B samples (--sweep-duration s) over bare `Batch.step` of the same models
(--rounds in turn).
Prints medians and ratios (wall clock; the processes' CPU time beside). Asserts nothing.
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import time

from before_after import CASE_B, REPO, child_env, export_both, run_child
from bench_speed import BARE_PROCESS

PHASES = CASE_B + r"""
from planquad.experiments.run import check

def median(fn, r):
    times = []
    for _ in range(r):
        start = time.perf_counter(); fn(); times.append(time.perf_counter() - start)
    return statistics.median(times)

for name, sc in (("check Case B 20 s", s), ("check Case B 3000 s", s.replace(duration=3000.0)),
                 ("check waypoint course 30 s", load_resolved("scenarios/waypoint_course.yaml"))):
    print(f"{name}: {median(lambda: check(sc), 3) * 1e3 / sc.duration:.4f} ms per simulated second")
loop()
t = {"loop": [], "gains": []}
for _ in range(5):
    for k, fn in (("loop", loop), ("gains", gains)):
        start = time.perf_counter(); fn(); t[k].append(time.perf_counter() - start)
print(f"gain schedule / simulation: {statistics.median(t['gains']) / statistics.median(t['loop']):.4f} "
      f"({statistics.median(t['gains']) * 1e3:.1f} / {statistics.median(t['loop']) * 1e3:.1f} ms)")
samples, duration, rounds = map(float, sys.argv[1:4])
if samples:
    from mujoco.batch import Batch
    from planquad.experiments.sweep import run_sweep, sample_scenario
    from planquad.scenario.sweep_spec import SweepSpec
    base = s.replace(duration=duration)
    spec = SweepSpec(samples=int(samples), seed=0,
                     vary=(("plant.mass", "uniform", 0.3, 1.2), ("plant.inertia", "normal", 1.7, 0.2)))
    models = [plant_for(x).model for x in (sample_scenario(base, spec.fields, row, i)
                                            for i, row in enumerate(spec.draw()))]
    def bare():
        batch = Batch(models[0], nsim=len(models), nthread=2)
        batch.set_models(models)
        batch.bind("ctrl")[:] = 0.25
        for _ in range(base.n_steps):
            batch.step()
    ratios = []
    for _ in range(int(rounds)):
        sweep = median(lambda: run_sweep(base, spec, nthread=2), 1)
        ratios.append(sweep / median(bare, 1))
    print(f"sweep {int(samples)} x {duration:g} s / bare Batch.step: {statistics.median(ratios) - 1:+.1%} "
          f"(median of {int(rounds)} in turn, {min(ratios) - 1:+.1%} to {max(ratios) - 1:+.1%})")
"""


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("before")
    parser.add_argument("after", nargs="?", default="HEAD")
    parser.add_argument("--repeat", type=int, default=9)
    parser.add_argument("--samples", type=int, default=200, help="sweep samples (0: no sweep)")
    parser.add_argument("--sweep-duration", type=float, default=2.0)
    parser.add_argument("--rounds", type=int, default=3, help="sweep / bare Batch.step rounds in turn")
    args = parser.parse_args()
    tmp, trees = export_both(args.before, args.after, "planquad-start-")
    env = child_env()

    sys.path.insert(0, str(trees["after"]))
    from planquad.experiments.assemble import plant_for
    from planquad.scenario.loader import load_resolved

    scenario = load_resolved(trees["after"] / "scenarios/case_b.yaml")
    (tmp / "model.mjb").write_bytes(plant_for(scenario).mjb)
    hover = scenario.model.mass * scenario.model.gravity / 2

    cpu = {"bare": [], "before": [], "after": []}

    def timed(argv, tree=None, name=None):
        """Wall seconds of the process; its CPU seconds (user + sys, every thread) go to cpu[name]."""
        run_env = dict(env, PYTHONPATH=str(tree)) if tree is not None else env
        used = resource.getrusage(resource.RUSAGE_CHILDREN)
        start = time.perf_counter()
        subprocess.run([sys.executable, *argv], check=True, stdout=subprocess.DEVNULL, env=run_env,
                       cwd=tree or REPO)
        seconds = time.perf_counter() - start
        now = resource.getrusage(resource.RUSAGE_CHILDREN)
        if name is not None:
            cpu[name].append(now.ru_utime + now.ru_stime - used.ru_utime - used.ru_stime)
        return seconds

    for name, tree in trees.items():     # compiles each tree's native law into the cache first
        timed(["-m", "planquad.cli", "run", "scenarios/case_b.yaml", "--log", str(tmp / "warm.mcap"),
               "--force"], tree)
    times = {"bare": [], "before": [], "after": []}
    for round_ in range(args.repeat):
        times["bare"].append(timed(["-c", BARE_PROCESS, str(tmp / "model.mjb"), str(scenario.n_steps),
                                    str(hover)], name="bare"))
        # The two trees' order alternates: with a fixed order the second tree's CPU time read
        # 0.03-0.19 s higher in six of seven runs here (load 3-10); alternating takes the
        # position out of the comparison.
        for name, tree in (list(trees.items()) if round_ % 2 == 0 else list(trees.items())[::-1]):
            times[name].append(timed(["-m", "planquad.cli", "run", "scenarios/case_b.yaml", "--log",
                                      str(tmp / f"{name}.mcap"), "--force"], tree, name))
    med = {k: statistics.median(v) for k, v in times.items()}
    print(f"load {os.getloadavg()[0]:.1f}; median of {args.repeat} in turn:")
    print(f"  bare process (import mujoco + {scenario.n_steps} bare steps)   {med['bare'] * 1e3:7.1f} ms")
    for name in trees:
        print(f"  planquad run, {name:6} ({(args.before if name == 'before' else args.after)[:10]})"
              f"          {med[name] * 1e3:7.1f} ms   {med[name] / med['bare']:.3f}x bare")
    # CPU time moves less with the machine's load than the wall clock (but counts every thread:
    # the log's and the tables' threads overlap the stepping on a free core, so it is no target).
    used = {k: statistics.median(v) for k, v in cpu.items()}
    print(f"  CPU (user + sys, median): bare {used['bare'] * 1e3:.1f} ms, before {used['before'] * 1e3:.1f} ms "
          f"({used['before'] / used['bare']:.3f}x), after {used['after'] * 1e3:.1f} ms "
          f"({used['after'] / used['bare']:.3f}x)")
    for name, tree in trees.items():
        out = run_child(PHASES, tree, env, args.samples, args.sweep_duration, args.rounds)
        print(f"  {name}:")
        for line in out.splitlines():
            print(f"    {line}")


if __name__ == "__main__":
    main()
