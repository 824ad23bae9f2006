"""What progress reporting costs, as a ratio to the same runs without it, measured in one run.

    python bench/bench_progress.py [--repeat 5] [--duration 20]

Flies Case B (native law) with progress=False, with a progress callback, and with a
tqdm bar (progress=True, drawn to a file here), interleaved, and prints the median of each,
the ratios to progress=False, and the steps/s each run reports (RunResult.steps_per_second).
A sweep of 40 samples does the same with its callback. Asserts nothing: shared machines.
"""

from __future__ import annotations

import argparse
import pathlib
import statistics
import sys
import time

import planquad  # noqa: F401  (before numpy: it pins numpy's kernels)

REPO = pathlib.Path(__file__).resolve().parent.parent


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--duration", type=float, default=20.0)
    args = parser.parse_args()
    scenario = planquad.load_scenario(REPO / "scenarios" / "case_b.yaml").replace(duration=args.duration)
    ways = {"progress=False": False, "callback": lambda done, total: None, "tqdm bar": True}
    seconds = {name: [] for name in ways}
    rates = {name: [] for name in ways}
    for _ in range(args.repeat):
        for name, progress in ways.items():
            started = time.perf_counter()
            result = planquad.fly(scenario, progress=progress, keep_steps=False)
            seconds[name].append(time.perf_counter() - started)
            rates[name].append(result.steps_per_second)
    base = statistics.median(seconds["progress=False"])
    print(f"Case B, {args.duration:g} s at 1 ms ({scenario.n_steps} steps), median of {args.repeat}:")
    for name in ways:
        print(f"  {name:16} {statistics.median(seconds[name]):7.3f} s  x{statistics.median(seconds[name]) / base:.3f}"
              f"  {statistics.median(rates[name]):>10,.0f} steps/s reported")
    spec = {"samples": 40, "seed": 0, "vary": {"plant.mass": {"uniform": [0.4, 0.6]}}}
    short = scenario.replace(duration=min(args.duration, 5.0))
    timed = {}
    for name, progress in (("progress=False", False), ("callback", lambda done, total: None)):
        started = time.perf_counter()
        result = planquad.sweep(short, spec, progress=progress)
        timed[name] = (time.perf_counter() - started, result.steps_per_second)
    print(f"sweep, 40 samples of {short.duration:g} s:")
    for name, (wall, rate) in timed.items():
        print(f"  {name:16} {wall:7.3f} s  x{wall / timed['progress=False'][0]:.3f}  {rate:>10,.0f} steps/s reported")


if __name__ == "__main__":
    sys.exit(main())
