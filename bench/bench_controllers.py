"""A user's Python controller through the harness, beside the built-in law and bare MuJoCo.

    python bench/bench_controllers.py [--repeat 3] [--samples 1000] [--duration 5]

In one process, the repeats taken in turn:
  1. `fly` of Case B (continuous engine: the law at every RK4 stage) with the built-in
     law (native), with examples/cascaded.py (a nonlinear Python law), and bare mj_step;
  2. the same with `controller.sampling: step` (the law once per physics step);
  3. a sweep of --samples Case B plants with the cascaded controller vectorised over them
     (one numpy call per step between mujoco.batch steps), beside bare Batch.step of the
     same models: simulated steps/s.
Prints the cost per step and the ratios. Asserts nothing.
"""

from __future__ import annotations

import argparse
import os
import pathlib
import platform
import sys
import time

import mujoco
import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent.parent))   # examples/

import planquad  # noqa: E402
from examples.cascaded import Cascaded  # noqa: E402
from planquad.experiments.assemble import plant_for  # noqa: E402
from planquad.experiments.sweep import sample_scenario  # noqa: E402
from bench_speed import bare_batch_seconds, bare_stepping, interleaved_medians  # noqa: E402  (this folder: the same turn-taking)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--samples", type=int, default=1000)
    parser.add_argument("--duration", type=float, default=5.0)
    args = parser.parse_args()
    case_b = planquad.load_scenario("scenarios/case_b.yaml")
    n = case_b.n_steps
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, mujoco {mujoco.__version__}, "
          f"numpy {np.__version__}; Case B, {n} steps")
    bare = bare_stepping(plant_for(case_b).model, n)

    step = case_b.with_overrides({"controller.sampling": "step"})
    t = interleaved_medians({
        "bare mj_step": bare,
        "continuous, built-in (native)": lambda: planquad.fly(case_b, keep_steps=False),
        "continuous, cascaded (Python)": lambda: planquad.fly(case_b, Cascaded(case_b), keep_steps=False),
        "step, built-in (native)": lambda: planquad.fly(step, keep_steps=False),
        "step, cascaded (Python)": lambda: planquad.fly(step, Cascaded(step), keep_steps=False),
    }, args.repeat)
    for name, seconds in t.items():
        print(f"  {name:32} {seconds * 1e3:9.1f} ms {seconds / n * 1e6:8.2f} us/step "
              f"{seconds / t['bare mj_step']:6.2f}x bare")

    sweep_base = case_b.replace(duration=args.duration)
    spec = {"samples": args.samples, "seed": 0,
            "vary": {"plant.mass": {"uniform": [0.3, 1.2]}, "plant.inertia": {"normal": [1.7, 0.2]}}}
    steps = args.samples * sweep_base.n_steps
    start = time.perf_counter()
    result = planquad.sweep(sweep_base, spec, controller=Cascaded(sweep_base))
    swept = time.perf_counter() - start
    values = result.values
    models = [plant_for(sample_scenario(sweep_base, result.fields, values[i], i)).model
              for i in range(args.samples)]
    bare_batch = bare_batch_seconds(models, sweep_base.n_steps)
    print(f"sweep: {args.samples} samples x {sweep_base.n_steps} steps, cascaded controller vectorised")
    print(f"  sweep (models, controller, metrics)  {swept:8.2f} s  {steps / swept:12,.0f} steps/s "
          f"(success rate {result.summary()['success_rate']:.3f})")
    print(f"  bare Batch.step, same models         {bare_batch:8.2f} s  {steps / bare_batch:12,.0f} steps/s")
    print(f"  harness + controller on top of bare stepping: {swept / bare_batch - 1:+.1%}")


if __name__ == "__main__":
    main()
