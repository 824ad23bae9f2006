"""Sweep throughput: simulated steps per second beside bare mujoco.batch stepping, one run.

    python bench/bench_sweep.py [--samples 1000] [--duration 20] [--serial 10] [--workers 2]

Case B's plant with mass and inertia drawn (scenarios/case_b_monte_carlo.yaml's spec).
In the same process, one after another:
  1. the sweep on this machine (`run_sweep`: models built, sampled-data law, metrics);
  2. bare `Batch.step` of the same models, controls held constant (the physics alone);
  3. the serial callback path: `--serial` of the samples flown one by one as `planquad run`
     flies them (native continuous law at every RK4 stage, no logging), extrapolated;
  4. with --repeats R, R rounds taken in turn of the sweep and of bare stepping on
     --repeat-samples of the samples: the median and range of their ratio (this machine
     is shared and noisy; one pair of long runs moves by several per cent);
  5. with --workers N, the sweep on a Dask LocalCluster of N processes (started first, not timed).
Prints steps/s, the ratios and the wall time of the whole sweep. Asserts nothing.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import pathlib
import platform
import time

import mujoco
import numpy as np
from bench_speed import bare_batch_seconds  # this folder: one bare Batch.step timer

try:
    from planquad.experiments.assemble import initial_state, law_for, plant_for
    from planquad.experiments.sweep import run_sweep, sample_scenario
    from planquad.scenario.loader import load_resolved
    from planquad.scenario.sweep_spec import SweepSpec
    from planquad.sim.continuous import simulate
except ImportError:   # planquad before the layered redesign: bench_before_after.py runs this file on it
    from planquad.run import initial_state, law_for, load_resolved, plant_for
    from planquad.sim import simulate
    from planquad.sweep import SweepSpec, run_sweep, sample_scenario

SPEC = SweepSpec(samples=1000, seed=0,
                 vary=(("plant.mass", "uniform", 0.3, 1.2), ("plant.inertia", "normal", 1.7, 0.2)))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=SPEC.samples)
    parser.add_argument("--duration", type=float, default=20.0)
    parser.add_argument("--serial", type=int, default=10, help="samples flown one by one (callback path)")
    parser.add_argument("--repeats", type=int, default=5, help="rounds of sweep/bare taken in turn")
    parser.add_argument("--repeat-samples", type=int, default=200, help="samples in each round")
    parser.add_argument("--workers", type=int, default=0, help="also time a Dask LocalCluster of N")
    args = parser.parse_args()

    base = load_resolved(pathlib.Path("scenarios/case_b.yaml"))
    # The scenario editor where there is one (its samples are edits of the scenario's text).
    scenario = (base.replace(duration=args.duration) if hasattr(base, "with_overrides")
                else dataclasses.replace(base, duration=args.duration))
    spec = dataclasses.replace(SPEC, samples=args.samples)
    steps = args.samples * scenario.n_steps
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, mujoco {mujoco.__version__}, "
          f"numpy {np.__version__}")
    print(f"{args.samples} Case B samples x {scenario.n_steps} steps ({args.duration:g} s at "
          f"{scenario.timestep * 1e3:g} ms) = {steps:,} simulated steps")

    start = time.perf_counter()
    result = run_sweep(scenario, spec, nthread=2)
    sweep = time.perf_counter() - start
    print(f"  success rate {result.summary()['success_rate']:.3f}")

    samples = [sample_scenario(scenario, spec.fields, row, i) for i, row in enumerate(spec.draw())]
    models = [plant_for(s).model for s in samples]
    bare = bare_batch_seconds(models, scenario.n_steps)

    law, x0 = law_for(scenario), initial_state(scenario)
    serial_n = min(args.serial, len(samples))
    start = time.perf_counter()
    for s in samples[:serial_n]:
        simulate(plant_for(s), law, n_steps=s.n_steps, x0=x0, max_position_error=s.abort_position_error,
                 sink=lambda block: None)
    serial = (time.perf_counter() - start) / serial_n * args.samples

    print(f"  sweep, this machine (2 threads)    {sweep:8.2f} s  {steps / sweep:12,.0f} steps/s")
    print(f"  bare Batch.step, same models       {bare:8.2f} s  {steps / bare:12,.0f} steps/s")
    print(f"  serial callback path (from {serial_n:>3})    {serial:8.2f} s  {steps / serial:12,.0f} steps/s")
    print(f"  controller + metrics on top of bare stepping: {sweep / bare - 1:+.1%}")
    print(f"  sweep / serial callback path: {serial / sweep:.2f}x faster")
    if args.repeats:
        part = dataclasses.replace(spec, samples=args.repeat_samples)
        ratios = []
        for _ in range(args.repeats):
            start = time.perf_counter()
            run_sweep(scenario, part, nthread=2)
            ratios.append((time.perf_counter() - start) / bare_batch_seconds(models[:args.repeat_samples], scenario.n_steps))
        print(f"  {args.repeats} rounds in turn, {args.repeat_samples} samples each: controller + metrics "
              f"{np.median(ratios) - 1:+.1%} (median; {min(ratios) - 1:+.1%} to {max(ratios) - 1:+.1%})")
    if args.workers:
        from planquad.experiments.cluster import open_client

        with open_client(workers=args.workers) as client:
            start = time.perf_counter()
            clustered = run_sweep(scenario, spec, client=client)
            dask = time.perf_counter() - start
        same = all(np.array_equal(result.columns[k], clustered.columns[k],
                                  equal_nan=result.columns[k].dtype.kind == "f") for k in result.columns)
        print(f"  Dask LocalCluster({args.workers})              {dask:8.2f} s  {steps / dask:12,.0f} steps/s"
              f"  (same table: {same})")


if __name__ == "__main__":
    main()
