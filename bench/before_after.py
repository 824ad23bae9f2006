"""Two commits side by side, for bench_start_before_after.py and bench_schedule_before_after.py.

Each commit is exported with `git archive` (planquad and scenarios) into a temporary folder and
byte-compiled there; child programs run from that folder with PYTHONPATH pointing at it (both
trees alike, not through the editable install). CASE_B is the child programs' shared opening:
Case B's closed loop (native law, the 20 s run) as `loop` and bench_fixed_costs.py's line b, a
fresh law's GainSchedule asked for each block's half-step times, as `gains`.
"""

from __future__ import annotations

import os
import pathlib
import subprocess
import sys
import tempfile

REPO = pathlib.Path(__file__).resolve().parents[1]

CASE_B = r"""
import statistics, sys, time
import numpy as np
from planquad.experiments.assemble import initial_state, law_for, plant_for
from planquad.scenario.loader import load_resolved
from planquad.sim.continuous import simulate

s = load_resolved("scenarios/case_b.yaml")
n, h = s.n_steps, s.timestep
law, x0 = law_for(s), initial_state(s)
plant = plant_for(s, law)
loop = lambda: simulate(plant, law, n_steps=n, x0=x0, max_position_error=1e9, sink=lambda b: None)
def gains():
    fresh = law_for(s)
    for start in range(0, n, 2000):
        fresh.gains((2 * start + np.arange(2 * min(2000, n - start) + 1)) * (h / 2))
"""


def export(commit: str, into: pathlib.Path) -> pathlib.Path:
    """Commit's planquad and scenarios in into/commit[:12], byte-compiled."""
    tree = into / commit[:12]
    tree.mkdir()
    archive = subprocess.run(["git", "-C", str(REPO), "archive", commit, "planquad", "scenarios"],
                             capture_output=True, check=True).stdout
    subprocess.run(["tar", "-x", "-C", str(tree)], input=archive, check=True)
    subprocess.run([sys.executable, "-m", "compileall", "-q", str(tree / "planquad")], check=True,
                   stdout=subprocess.DEVNULL)
    return tree


def export_both(before: str, after: str, prefix: str) -> tuple[pathlib.Path, dict[str, pathlib.Path]]:
    """A fresh temporary folder (named from prefix) and {"before": tree, "after": tree} in it."""
    tmp = pathlib.Path(tempfile.mkdtemp(prefix=prefix))
    return tmp, {name: export(commit, tmp) for name, commit in (("before", before), ("after", after))}


def child_env() -> dict[str, str]:
    """This process's environment without what would change a child's imports or bytecode."""
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYTHONPATH")}
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    return env


def run_child(program: str, tree: pathlib.Path, env: dict[str, str], *args: object) -> str:
    """stdout of `python -c program args...` run from tree with PYTHONPATH=tree."""
    return subprocess.run([sys.executable, "-c", program, *map(str, args)], capture_output=True, text=True,
                          check=True, env=dict(env, PYTHONPATH=str(tree)), cwd=tree).stdout
