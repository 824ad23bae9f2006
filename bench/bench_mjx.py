"""The MJX sweep engine's throughput on whatever JAX device is present, beside the Batch engine's.

    python bench/bench_mjx.py [--samples 200] [--duration 20] [--threads 2] [--rounds R] [--skip-batch]

scenarios/case_b_monte_carlo.yaml's sweep (mass, inertia and rotor lag drawn), the first
--samples of it, --duration seconds at 1 ms. In the same process, one after another:
  1. the Batch engine (`run_sweep`, mujoco.batch on --threads threads, the native law);
  2. the MJX engine's compilation: one block of the same shape (S samples x 2,000 steps);
  3. the MJX engine (`run_sweep_mjx`) on the same samples, with that compilation cached;
  4. with --rounds R, R more rounds taken in turn of the Batch and the MJX engine: the median
     and range of their ratio (this machine is shared: one pair of long runs can be skewed by
     other jobs starting or ending between them).
Prints jax.devices(), steps/s of each, their ratio, the compile time, and the deviation of
the MJX table from the Batch table per column (max |a - b| and max |a - b| / |b|).
Asserts nothing. A GPU run needs no change: JAX picks its first device (install jax[cuda]).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import pathlib
import platform
import time

import numpy as np

from planquad.experiments.sweep import run_sweep
from planquad.experiments.sweep_mjx import run_sweep_mjx
from planquad.scenario.loader import load_resolved

SCENARIO = pathlib.Path(__file__).resolve().parent.parent / "scenarios" / "case_b_monte_carlo.yaml"


def deviation(batch, mjx) -> list[tuple[str, float, float, str]]:
    """(column, max |a − b|, max relative, note) per metric column."""
    rows = []
    for name, b in batch.columns.items():
        a = mjx.columns[name]
        if b.dtype.kind == "f":
            both = np.isfinite(a) & np.isfinite(b)
            diff = np.abs(a[both] - b[both])
            rel = diff / np.maximum(np.abs(b[both]), np.finfo(float).tiny)
            same_nan = bool((np.isnan(a) == np.isnan(b)).all())
            rows.append((name, float(diff.max(initial=0)), float(rel.max(initial=0)),
                         "" if same_nan else "NaN where the other is not"))
        else:
            equal = int(sum(x == y for x, y in zip(a, b)))
            rows.append((name, float("nan"), float("nan"), f"{equal} of {len(b)} equal"))
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=200)
    parser.add_argument("--duration", type=float, default=20.0)
    parser.add_argument("--threads", type=int, default=2, help="the Batch engine's threads")
    parser.add_argument("--skip-batch", action="store_true", help="MJX alone (no comparison)")
    parser.add_argument("--rounds", type=int, default=0, help="interleaved rounds of both engines")
    args = parser.parse_args()

    import jax

    base = load_resolved(SCENARIO)
    scenario = base.with_overrides({"duration": args.duration})
    spec = dataclasses.replace(scenario.sweep, samples=args.samples)
    steps = args.samples * scenario.n_steps
    print(f"jax {jax.__version__}, devices {jax.devices()}; {platform.processor() or platform.machine()}, "
          f"{os.cpu_count()} CPUs; {args.samples} samples x {scenario.n_steps} steps = {steps:,} steps")

    batch = None
    if not args.skip_batch:
        t = time.perf_counter()
        batch = run_sweep(scenario, spec, nthread=args.threads)
        seconds = time.perf_counter() - t
        print(f"batch engine ({args.threads} threads): {seconds:.2f} s, {steps / seconds:,.0f} steps/s")

    warm = scenario.with_overrides({"duration": min(2.0, args.duration)})
    t = time.perf_counter()
    run_sweep_mjx(warm, spec)              # compiles the block of this shape (S x 2,000 steps)
    compile_seconds = time.perf_counter() - t
    t = time.perf_counter()
    mjx = run_sweep_mjx(scenario, spec)
    seconds = time.perf_counter() - t
    print(f"mjx engine on {jax.devices()[0]}: compile {compile_seconds:.1f} s (one block, not counted); "
          f"{seconds:.2f} s, {steps / seconds:,.0f} steps/s")
    if batch is not None:
        print(f"mjx / batch steps/s: {batch.throughput.seconds / mjx.throughput.seconds:.3f} "
              f"(flying time only: batch {batch.throughput.seconds:.2f} s, mjx {mjx.throughput.seconds:.2f} s)")
        print(f"{'column':22s} {'max |mjx - batch|':>18s} {'max relative':>13s}")
        for name, absolute, relative, note in deviation(batch, mjx):
            if name in ("sample", *spec.fields):
                continue
            print(f"{name:22s} {absolute:18.3e} {relative:13.3e}  {note}")
    ratios = []
    for r in range(args.rounds if batch is not None else 0):
        b = run_sweep(scenario, spec, nthread=args.threads).throughput.seconds
        m = run_sweep_mjx(scenario, spec).throughput.seconds
        ratios.append(b / m)
        print(f"round {r + 1}: batch {b:.2f} s ({steps / b:,.0f} steps/s), mjx {m:.2f} s ({steps / m:,.0f} "
              f"steps/s), mjx / batch steps/s {b / m:.3f}", flush=True)
    if ratios:
        print(f"mjx / batch steps/s over {len(ratios)} interleaved rounds: median {np.median(ratios):.3f} "
              f"(range {min(ratios):.3f} to {max(ratios):.3f})")


if __name__ == "__main__":
    main()
