"""Issue 25, item 3: start-up and fixed costs, each a ratio to a baseline of the same run.

    python bench/bench_fixed_costs.py [--repeat 9] [--samples 200] [--long 3000] [--skip-sweep]

  a. `planquad run scenarios/case_b.yaml` (fresh process) / a fresh process that imports
     mujoco and steps the same model bare (median of --repeat, the two taken in turn);
  b. the gain schedule for Case B's 20 s / the simulation's own time (closed loop, native law);
  c. the pre-flight check, ms per simulated second: Case B at 20 s and at --long s, and a
     non-periodic reference (scenarios/waypoint_course.yaml), each also on every grid point
     (the coarse grid off; the two in turn); and the time a --long s run takes from the
     start of the `planquad` console script (a fresh process, as a user runs it) to its first step;
  d. a sweep of --samples Case B samples (5 s) / bare `Batch.step` of the same models.
Asserts nothing: these machines are shared and noisy; compare the ratios.
"""

from __future__ import annotations

import argparse
import os
import pathlib
import platform
import statistics
import subprocess
import sys
import tempfile
import time

import mujoco
import numpy as np
from bench_speed import BARE_PROCESS, bare_batch_seconds, interleaved_medians

from planquad.experiments.assemble import initial_state, law_for, plant_for
from planquad.experiments.run import check
from planquad.experiments.sweep import run_sweep, sample_scenario
from planquad.reference import feasibility
from planquad.scenario.loader import load_resolved
from planquad.scenario.sweep_spec import SweepSpec
from planquad.sim.continuous import simulate

BLOCK = simulate.__kwdefaults__["block_steps"]

# A fresh process timed from its start to its first step, run as a user runs it: the
# `planquad` console script beside this interpreter (else `python -m planquad.cli`, the same
# console()), so its start (the collector paused over the imports, MuJoCo without GL) is
# the one measured. Nothing in planquad is patched: a sitecustomize on PYTHONPATH wraps
# mujoco's module as it is first imported so that the engine's first block, entered through
# mujoco.mj_step(..., nstep=n), prints the time since PLANQUAD_BENCH_STARTED and ends the process.
FIRST_STEP_HOOK = """
import os, sys, time

class _FirstStep:
    def find_spec(self, name, path=None, target=None):
        if name != "mujoco":
            return None
        sys.meta_path.remove(self)
        import importlib.util
        spec = importlib.util.find_spec(name)
        run = spec.loader.exec_module

        def exec_module(module):
            run(module)
            real, started = module.mj_step, float(os.environ["PLANQUAD_BENCH_STARTED"])

            def first(*args, **kwargs):
                if "nstep" not in kwargs:
                    return real(*args, **kwargs)
                print(f"{time.time() - started:.4f}", file=sys.stderr, flush=True)
                os._exit(0)
            module.mj_step = first

        spec.loader.exec_module = exec_module
        return spec

sys.meta_path.insert(0, _FirstStep())
"""


def first_step_seconds(argv: list[str], hook: pathlib.Path) -> float:
    """Seconds from starting `planquad ARGV` (the console script) to its first physics step."""
    script = pathlib.Path(sys.executable).with_name("planquad")
    command = [str(script)] if script.is_file() else [sys.executable, "-m", "planquad.cli"]
    paths = [str(hook), *filter(None, os.environ.get("PYTHONPATH", "").split(os.pathsep))]
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(paths))
    env["PLANQUAD_BENCH_STARTED"] = repr(time.time())
    out = subprocess.run([*command, *argv], capture_output=True, text=True, check=True, env=env)
    return float(out.stderr.strip().splitlines()[-1])


def full_grid_check(scenario):
    """The pre-flight check evaluated at every grid point, as before the coarse grid."""
    real = feasibility.node_stride
    feasibility.node_stride = lambda *a: None
    try:
        return check(scenario)
    finally:
        feasibility.node_stride = real


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=9)
    parser.add_argument("--samples", type=int, default=200)
    parser.add_argument("--sweep-duration", type=float, default=5.0)
    parser.add_argument("--long", type=float, default=3000.0)
    parser.add_argument("--skip-sweep", action="store_true")
    args = parser.parse_args()
    r = args.repeat
    tmp = pathlib.Path(tempfile.mkdtemp(prefix="planquad-fixed-"))
    case_b = pathlib.Path("scenarios/case_b.yaml")
    scenario = load_resolved(case_b)
    n, h = scenario.n_steps, scenario.timestep
    law, x0 = law_for(scenario), initial_state(scenario)
    plant = plant_for(scenario, law)
    (tmp / "model.mjb").write_bytes(plant.mjb)
    hover = scenario.model.mass * scenario.model.gravity / 2
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, load {os.getloadavg()[0]:.1f}; "
          f"Python {platform.python_version()}, mujoco {mujoco.__version__}, numpy {np.__version__}")

    def process(argv):
        return lambda: subprocess.run([sys.executable, *argv], check=True, stdout=subprocess.DEVNULL)

    # a. start-up, the two processes in turn
    t = interleaved_medians({
        "bare": process(["-c", BARE_PROCESS, str(tmp / "model.mjb"), str(n), str(hover)]),
        "run": process(["-m", "planquad.cli", "run", str(case_b), "--log", str(tmp / "run.mcap"), "--force"]),
    }, r)
    print(f"a  planquad run {t['run'] * 1e3:7.1f} ms / bare process {t['bare'] * 1e3:7.1f} ms = "
          f"{t['run'] / t['bare']:.3f}   (target <= 1.4; median of {r} in turn)")

    # b. gain schedule / simulation
    def closed_loop():
        simulate(plant, law, n_steps=n, x0=x0, max_position_error=1e9, sink=lambda block: None)

    def gain_schedule():
        fresh = law_for(scenario)      # no knots cached from an earlier repeat
        for start in range(0, n, BLOCK):
            fresh.gains((2 * start + np.arange(2 * min(BLOCK, n - start) + 1)) * (h / 2))
    closed_loop()
    t = interleaved_medians({"loop": closed_loop, "gains": gain_schedule}, r)
    print(f"b  gain schedule {t['gains'] * 1e3:7.2f} ms / simulation {t['loop'] * 1e3:7.1f} ms = "
          f"{t['gains'] / t['loop']:.3f}   (target <= 0.08)")

    # c. the pre-flight check
    long = scenario.replace(duration=args.long)
    waypoints = load_resolved(pathlib.Path("scenarios/waypoint_course.yaml"))
    for name, s in (("Case B 20 s", scenario), (f"Case B {args.long:g} s", long),
                    (f"waypoint course {waypoints.duration:g} s", waypoints)):
        # The check as it is, and the same on every grid point (the coarse grid of
        # planquad.reference.coarse_check switched off), taken in turn.
        t = interleaved_medians({"check": lambda s=s: check(s), "full": lambda s=s: full_grid_check(s)}, r)
        print(f"c  check, {name:30} {t['check'] * 1e3:8.2f} ms = {t['check'] * 1e3 / s.duration:.4f} ms per "
              f"simulated second   (target <= 0.1; every grid point: {t['full'] * 1e3 / s.duration:.4f} ms/s, "
              f"ratio {t['check'] / t['full']:.3f}; {check(s).evaluated:,} grid points evaluated)")
        seconds = interleaved_medians({"run": lambda s=s: check(s, verdict_only=True)}, r)["run"]
        print(f"c  the same, run's pre-flight (verdict only) {seconds * 1e3:8.2f} ms = "
              f"{seconds * 1e3 / s.duration:.4f} ms per simulated second")
    long_file = tmp / "long.yaml"
    long_file.write_text(case_b.read_text().replace("duration: 20.0", f"duration: {args.long:g}"))
    hook = tmp / "first_step"
    hook.mkdir()
    (hook / "sitecustomize.py").write_text(FIRST_STEP_HOOK)
    firsts = [first_step_seconds(["run", str(long_file), "--log", str(tmp / f"long{k}.mcap")], hook)
              for k in range(3)]     # no --force: it would skip the check
    print(f"c  a {args.long:g} s run: its first step {statistics.median(firsts):.3f} s after the `planquad` "
          f"process started (the console script; median of 3; target < 1 s)")

    if args.skip_sweep:
        return
    # d. a sweep of --samples / bare Batch.step of the same models, in turn
    base = scenario.replace(duration=args.sweep_duration)
    spec = SweepSpec(samples=args.samples, seed=0,
                     vary=(("plant.mass", "uniform", 0.3, 1.2), ("plant.inertia", "normal", 1.7, 0.2)))
    samples = [sample_scenario(base, spec.fields, row, i) for i, row in enumerate(spec.draw())]
    models = [plant_for(s).model for s in samples]
    ratios, sweeps, bares = [], [], []
    for _ in range(max(3, r // 3)):
        start = time.perf_counter()
        run_sweep(base, spec, nthread=2)
        sweeps.append(time.perf_counter() - start)
        bares.append(bare_batch_seconds(models, base.n_steps))
        ratios.append(sweeps[-1] / bares[-1])
    print(f"d  sweep of {args.samples} x {args.sweep_duration:g} s {statistics.median(sweeps):6.2f} s / bare "
          f"Batch.step {statistics.median(bares):6.2f} s: {statistics.median(ratios) - 1:+.1%} (median of "
          f"{len(ratios)} in turn; {min(ratios) - 1:+.1%} to {max(ratios) - 1:+.1%}; target <= +10 %)")


if __name__ == "__main__":
    main()
