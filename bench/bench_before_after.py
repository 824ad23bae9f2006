"""The speed figures of two versions of planquad side by side, measured in one run.

    python bench/bench_before_after.py [--before 03a6845] [--rounds 3]

Checks the `--before` revision (default: the last commit before the layered
redesign) out into a temporary git worktree, then, in rounds taken in turn
(before, after, before, after, ...), runs this checkout's bench/bench_speed.py and
bench/bench_sweep.py (the same measurements: they import either layout) with each
tree first on PYTHONPATH, and prints the median of each figure for both. Every figure is already a ratio to a baseline measured in
the same process (bare mj_step, bare Batch.step, a bare Python process), so the
two columns compare like with like on this noisy, shared machine. Both trees run
in this virtual environment (the older one may need `pip install pydantic`).
Asserts nothing.
"""

from __future__ import annotations

import argparse
import os
import pathlib
import re
import statistics
import subprocess
import sys
import tempfile

REPO = pathlib.Path(__file__).resolve().parent.parent
SPEED = {
    "closed loop / bare mj_step": r"1 closed loop / bare stepping\s+([\d.]+)",
    "python law / bare mj_step": r"python law / bare stepping\s+([\d.]+)",
    "gain schedule / simulation": r"2 gain schedule / simulation\s+([\d.]+)",
    "(sim + log) / sim - 1": r"3 \(sim \+ log\) / sim - 1\s+([-\d.]+)",
    "planquad run / bare process": r"4 planquad run / bare process\s+([\d.]+)",
}
SWEEP = {
    "sweep steps/s (1000s)": r"sweep, this machine \(2 threads\)\s+[\d.]+ s\s+([\d,]+) steps/s",
    "sweep / bare Batch.step - 1 (%)": r"controller \+ metrics (?:\S+ )*?([-+][\d.]+)% \(median",
}


def _run(tree: pathlib.Path, script: str, args: list[str]) -> str:
    env = {**os.environ, "PYTHONPATH": str(tree), "PYTHONDONTWRITEBYTECODE": ""}
    done = subprocess.run([sys.executable, str(REPO / "bench" / script), *args], cwd=tree, env=env,
                          capture_output=True, text=True)
    if done.returncode:
        raise SystemExit(f"{tree}: bench/{script} failed:\n{done.stderr[-2000:]}")
    return done.stdout


def _figures(text: str, patterns: dict[str, str]) -> dict[str, float]:
    found = {}
    for name, pattern in patterns.items():
        match = re.search(pattern, text)
        if match:
            found[name] = float(match.group(1).replace(",", ""))
    return found


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--before", default="03a6845", help="git revision to compare with")
    parser.add_argument("--after", default=None,
                        help="git revision to compare (default: this working tree, which must then "
                             "stay untouched while the bench runs)")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--speed-repeat", default="3", help="bench_speed.py --repeat")
    parser.add_argument("--sweep-args", default="--samples 1000 --duration 5 --serial 2 --repeats 3 "
                                                "--repeat-samples 200")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="planquad-before-") as scratch:
        trees = {"before": pathlib.Path(scratch) / "before", "after": REPO}
        if args.after:
            trees["after"] = pathlib.Path(scratch) / "after"
        for name, rev in (("before", args.before), ("after", args.after)):
            if rev:
                subprocess.run(["git", "worktree", "add", "--detach", str(trees[name]), rev], cwd=REPO,
                               check=True, capture_output=True)
        try:
            for tree in trees.values():   # bytecode first, so no round pays for compiling
                subprocess.run([sys.executable, "-m", "compileall", "-q", "planquad"], cwd=tree, check=True)
            samples = {name: [] for name in trees}
            for round_ in range(args.rounds):
                for name, tree in trees.items():
                    text = _run(tree, "bench_speed.py", ["--repeat", args.speed_repeat])
                    text += _run(tree, "bench_sweep.py", args.sweep_args.split())
                    samples[name].append({**_figures(text, SPEED), **_figures(text, SWEEP)})
                    print(f"round {round_ + 1} {name}: {samples[name][-1]}", flush=True)
        finally:
            for tree in trees.values():
                if tree != REPO:
                    subprocess.run(["git", "worktree", "remove", "--force", str(tree)], cwd=REPO,
                                   capture_output=True)
    rev = args.after or subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=REPO, capture_output=True,
                                       text=True).stdout.strip() + " (+ working tree)"
    print(f"\nmedian of {args.rounds} rounds taken in turn; before = {args.before}, after = {rev}")
    print(f"  {'figure':36}{'before':>12}{'after':>12}")
    for name in {**SPEED, **SWEEP}:
        values = [[s[name] for s in samples[t] if name in s] for t in ("before", "after")]
        shown = [f"{statistics.median(v):12.3f}" if v else f"{'-':>12}" for v in values]
        print(f"  {name:36}{shown[0]}{shown[1]}")


if __name__ == "__main__":
    main()
