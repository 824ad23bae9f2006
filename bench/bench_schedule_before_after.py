"""The gain schedule's share of the simulation, two commits in turn (issue 25, item 3, line b).

    python bench/bench_schedule_before_after.py BEFORE [AFTER] [--rounds 7] [--repeat 3]

Each commit (AFTER default: HEAD) is exported with `git archive` and run from its folder with
PYTHONPATH (bench/before_after.py, shared with bench_start_before_after.py). --rounds times, the
two trees in turn, a fresh process of each measures, --repeat times in turn, Case B's closed loop
(native law, the 20 s run) and the gain schedule of bench_fixed_costs.py's line b (a fresh law's
GainSchedule asked for each block's half-step times); and, as the simulation asks for it, the schedule with κ⁺ at the step
starts (TrackingLaw.tabulate's gains and kappa_plus, a fresh law each time). Prints per tree the
median over rounds of each process's median ratios. Asserts nothing.
"""

from __future__ import annotations

import argparse
import os
import statistics

from before_after import CASE_B, child_env, export_both, run_child

ROUND = CASE_B + r"""
def with_kappa():
    fresh = law_for(s)
    for start in range(0, n, 2000):
        t = (2 * start + np.arange(2 * min(2000, n - start) + 1)) * (h / 2)
        fresh.gains.kappa_plus(t[::2])
        fresh.gains(t)
loop(); gains(); with_kappa()
t = {"loop": [], "gains": [], "kappa": []}
for _ in range(int(sys.argv[1])):
    for k, fn in (("loop", loop), ("gains", gains), ("kappa", with_kappa)):
        start = time.perf_counter(); fn(); t[k].append(time.perf_counter() - start)
m = {k: statistics.median(v) for k, v in t.items()}
print(m["loop"], m["gains"], m["kappa"])
"""


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("before")
    parser.add_argument("after", nargs="?", default="HEAD")
    parser.add_argument("--rounds", type=int, default=7)
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    _, trees = export_both(args.before, args.after, "planquad-schedule-")
    env = child_env()
    results: dict[str, list[tuple[float, float, float]]] = {name: [] for name in trees}
    loads = [os.getloadavg()[0]]
    for _ in range(args.rounds):
        for name, tree in trees.items():
            out = run_child(ROUND, tree, env, args.repeat)
            results[name].append(tuple(map(float, out.split())))
        loads.append(os.getloadavg()[0])
    print(f"load {min(loads):.1f}-{max(loads):.1f}; {args.rounds} rounds in turn, each the median of "
          f"{args.repeat} in turn in a fresh process; medians over rounds (range):")
    for name in trees:
        rows = results[name]
        loop = statistics.median(r[0] for r in rows)
        for k, label in ((1, "gain schedule (line b)"), (2, "the same with kappa+")):
            ratios = [r[k] / r[0] for r in rows]
            print(f"  {name:6} {(args.before if name == 'before' else args.after)[:10]:10} {label:24} "
                  f"{statistics.median(r[k] for r in rows) * 1e3:6.2f} ms / simulation {loop * 1e3:6.1f} ms = "
                  f"{statistics.median(ratios):.4f} ({min(ratios):.4f}-{max(ratios):.4f})")


if __name__ == "__main__":
    main()
