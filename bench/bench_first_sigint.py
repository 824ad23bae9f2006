"""How long `planquad sweep` goes on after a first SIGINT sent inside a block, two trees interleaved.

    python bench/bench_first_sigint.py [--baseline DIR] [--samples 1000] [--duration 2.0]
                                       [--after 1.0] [--rounds 2]

Each round runs the sweep (Case B's default scenario, plant.mass varied, `sampling: step`) once
with this tree's planquad and once with --baseline's (a `git archive` of another commit, e.g.
main's, put first on PYTHONPATH), sends SIGINT `--after` seconds after the C loop over physics
steps began the first block (a marker written by a wrapper of NativeLoop.run, which changes
nothing else), and measures the seconds from the signal to the process's exit, its exit code and
the table's statuses (a sweep of one block that finished it reads 'ok'; one stopped inside it
'interrupted'). Prints each run and the wait of each tree in the same round side by side, with
the load (`uptime`). Asserts nothing.
"""

from __future__ import annotations

import argparse
import os
import pathlib
import signal
import subprocess
import sys
import tempfile
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]
DRIVER = """\
import pathlib, sys
from planquad.sim.native import loop as native_loop
marker = pathlib.Path(sys.argv[1])
run = native_loop.NativeLoop.run
def marked(self, k0, k1):
    if not marker.exists():
        marker.write_text("in the first block")
    return run(self, k0, k1)
native_loop.NativeLoop.run = marked
from planquad.cli import main
sys.exit(main(sys.argv[2:]))
"""


def one(tree: pathlib.Path, folder: pathlib.Path, scenario: pathlib.Path, after: float) -> tuple[float, int, str]:
    """(seconds from the SIGINT to the exit, exit code, the table's statuses) of one sweep."""
    from planquad.experiments.sweep_outputs import read_table

    marker, out = folder / "marker", folder / "out"
    env = {**os.environ, "PYTHONPATH": str(tree), "PYTHONDONTWRITEBYTECODE": "1"}
    env.pop("PLANQUAD_PROGRESS", None)
    process = subprocess.Popen([sys.executable, folder / "driver.py", marker, "sweep", scenario, "-o", out],
                               cwd=folder, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=env)
    while not marker.exists() and process.poll() is None:
        time.sleep(0.01)
    time.sleep(after)
    sent = time.monotonic()
    process.send_signal(signal.SIGINT)
    _, err = process.communicate()
    waited = time.monotonic() - sent
    statuses = sorted(set(read_table(out / "results.parquet")["status"])) if (out / "results.parquet").exists() \
        else ["no table: " + err.strip()[-200:]]
    return waited, process.returncode, ",".join(statuses)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--baseline", type=pathlib.Path, required=True, help="a tree of another commit")
    parser.add_argument("--samples", type=int, default=1000)
    parser.add_argument("--duration", type=float, default=2.0)
    parser.add_argument("--after", type=float, default=1.0)
    parser.add_argument("--rounds", type=int, default=2)
    args = parser.parse_args()
    print(f"load: {os.getloadavg()[0]:.2f} {os.getloadavg()[1]:.2f} {os.getloadavg()[2]:.2f}")
    trees = {"baseline": args.baseline.resolve(), "this tree": ROOT}
    for r in range(args.rounds):
        waits = {}
        for name, tree in trees.items():
            with tempfile.TemporaryDirectory() as folder:
                folder = pathlib.Path(folder)
                (folder / "driver.py").write_text(DRIVER)
                scenario = folder / "s.yaml"
                scenario.write_text(f"name: sigint\nduration: {args.duration}\ncontroller: {{sampling: step}}\n"
                                    f"sweep: {{samples: {args.samples}, seed: 1, "
                                    f"vary: {{plant.mass: {{uniform: [0.4, 0.6]}}}}}}\n")
                waited, code, statuses = one(tree, folder, scenario, args.after)
            waits[name] = waited
            print(f"round {r} {name:9s}: exit {code} {waited:7.2f} s after the SIGINT, statuses {statuses}",
                  flush=True)
        print(f"round {r}: this tree's wait / the baseline's = {waits['this tree'] / waits['baseline']:.4f}; "
              f"load {os.getloadavg()[0]:.2f}", flush=True)


if __name__ == "__main__":
    main()
