"""Sweep throughput: simulated steps per second beside bare mujoco.batch stepping, one run.

    python bench/bench_sweep.py [--samples 200] [--duration 20]

Case B's plant with mass and inertia drawn; prints steps/s of `planquad.sweep.run_sweep`
(models built, sampled-data law, metrics) and of bare `Batch.step` of the same models
with constant controls, and their ratio. Asserts nothing.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import platform
import time

import mujoco
import numpy as np
from mujoco.batch import Batch

from planquad.run import load_resolved, plant_for
from planquad.sweep import SweepSpec, run_sweep, sample_scenario


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=200)
    parser.add_argument("--duration", type=float, default=20.0)
    args = parser.parse_args()
    import pathlib

    scenario = dataclasses.replace(load_resolved(pathlib.Path("scenarios/case_b.yaml")),
                                   duration=args.duration)
    spec = SweepSpec(samples=args.samples, seed=0,
                     vary=(("plant.mass", "uniform", 0.3, 1.2), ("plant.inertia", "normal", 1.7, 0.2)))
    steps = args.samples * scenario.n_steps
    start = time.perf_counter()
    result = run_sweep(scenario, spec)
    sweep = time.perf_counter() - start
    models = [plant_for(sample_scenario(scenario, spec.fields, row, i)).model
              for i, row in enumerate(spec.draw())]
    batch = Batch(models[0], nsim=len(models), nthread=2)
    batch.set_models(models)
    batch.bind("ctrl")[:] = 0.25
    start = time.perf_counter()
    for _ in range(scenario.n_steps):
        batch.step()
    bare = time.perf_counter() - start
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, mujoco {mujoco.__version__}")
    print(f"{args.samples} samples x {scenario.n_steps} steps; success rate {result.summary()['success_rate']:.3f}")
    print(f"  sweep (models, law, metrics)   {sweep:8.2f} s  {steps / sweep:12,.0f} steps/s")
    print(f"  bare Batch.step, same models   {bare:8.2f} s  {steps / bare:12,.0f} steps/s")
    print(f"  controller + metrics on top of bare stepping: {sweep / bare - 1:+.0%}")


if __name__ == "__main__":
    main()
