"""A user's controller at native speed: compiled (numba, from C) beside Python, the built-in law, bare MuJoCo.

    python bench/bench_user_controller.py [--repeat 3] [--samples 1000] [--duration 0.5] [--sweep-repeat 5]

In one process, the repeats taken in turn (this machine is shared: medians, and ratios
of measurements taken side by side):
  1. Case B's 20 s (20,000 RK4 steps, the law at every stage: 4 calls a step) in the
     continuous engine alone (`simulate`, records handed to a sink that drops them): bare
     mj_step of the same model, the built-in law (native C), examples/cascaded.py (plain
     Python, S = 1) and examples/cascaded_native.py (the same law compiled); then the same
     four through `fly` (tables, pre-flight check, results; no log);
  2. a sweep of --samples Case B plants (mass and inertia drawn) of --duration s with the
     built-in law and with the compiled controller: simulated steps/s, and bare Batch.step
     of the same models.
Compile time is kept out of the timings (one warm-up run of each first) and printed.
Prints per-step costs and ratios, by wall time and by this process's CPU time. Asserts nothing.
"""

from __future__ import annotations

import argparse
import os
import pathlib
import platform
import sys
import time

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent.parent))   # examples/

import planquad  # noqa: I001  (before numpy: planquad pins numpy's kernels)
import mujoco
import numpy as np
from bench_speed import bare_batch_seconds, bare_stepping  # this folder

from examples.cascaded import Cascaded
from examples.cascaded_native import CascadedNative
from planquad.experiments.assemble import initial_state, law_for, plant_for
from planquad.experiments.sweep import sample_scenario
from planquad.sim.continuous import simulate


def interleaved_medians(functions: dict, repeat: int) -> tuple[dict, dict]:
    """Median wall and CPU (all threads of this process) seconds of each function, the repeats
    taken in turn (a b c a b c ...). CPU time is the steadier of the two on a shared machine:
    it does not count the time other processes hold the cores."""
    import statistics

    wall, cpu = {name: [] for name in functions}, {name: [] for name in functions}
    for _ in range(repeat):
        for name, fn in functions.items():
            start, start_cpu = time.perf_counter(), time.process_time()
            fn()
            wall[name].append(time.perf_counter() - start)
            cpu[name].append(time.process_time() - start_cpu)
    return ({name: statistics.median(v) for name, v in wall.items()},
            {name: statistics.median(v) for name, v in cpu.items()})


def engine_run(scenario, controller=None):
    """A function that flies the scenario in the continuous engine alone (its law built once)."""
    law = law_for(scenario, controller)
    plant, x0 = plant_for(scenario, law), initial_state(scenario)

    def run():
        outcome = simulate(plant, law, n_steps=scenario.n_steps, x0=x0,
                           max_position_error=scenario.abort_position_error, sink=lambda block: None)
        assert outcome.status == "completed", outcome
        return outcome
    return run


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--samples", type=int, default=1000)
    parser.add_argument("--duration", type=float, default=0.5)
    parser.add_argument("--sweep-repeat", type=int, default=5, help="rounds of the two sweeps, in turn")
    args = parser.parse_args()
    import numba

    case_b = planquad.load_scenario("scenarios/case_b.yaml")
    n = case_b.n_steps
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, {platform.processor() or ''} "
          f"mujoco {mujoco.__version__}, numpy {np.__version__}, numba {numba.__version__}; Case B, {n} steps")

    start = time.perf_counter()
    compiled = engine_run(case_b, CascadedNative(case_b))
    assert compiled().law == "native"
    print(f"  first compiled run (numba compiles the kernel's cfunc; njit cached on disk): "
          f"{time.perf_counter() - start:.2f} s")
    engines = {
        "bare mj_step": bare_stepping(plant_for(case_b).model, n),
        "built-in law (native C)": engine_run(case_b),
        "cascaded, plain Python": engine_run(case_b, Cascaded(case_b)),
        "cascaded, compiled": compiled,
    }
    assert engines["built-in law (native C)"]().law == "native"
    flights = {
        "fly: built-in law": lambda: planquad.fly(case_b, keep_steps=False),
        "fly: cascaded, plain Python": lambda: planquad.fly(case_b, Cascaded(case_b), keep_steps=False),
        "fly: cascaded, compiled": lambda: planquad.fly(case_b, CascadedNative(case_b), keep_steps=False),
    }
    t, cpu = interleaved_medians({**engines, **flights}, args.repeat)
    builtin, builtin_cpu = t["built-in law (native C)"], cpu["built-in law (native C)"]
    print("continuous engine, 20 s of Case B (medians of interleaved repeats; wall, then CPU):")
    for name, seconds in t.items():
        if name.startswith("fly"):
            continue
        print(f"  {name:30} {seconds * 1e3:8.1f} ms {seconds / n * 1e6:7.2f} us/step "
              f"{seconds / t['bare mj_step']:6.2f}x bare {seconds / builtin:6.2f}x built-in | CPU "
              f"{cpu[name] / n * 1e6:7.2f} us/step {cpu[name] / builtin_cpu:6.2f}x built-in")
    print("through fly (tables, pre-flight check, results; no log):")
    for name, seconds in t.items():
        if name.startswith("fly"):
            print(f"  {name:30} {seconds * 1e3:8.1f} ms {seconds / t['fly: built-in law']:6.2f}x built-in | CPU "
                  f"{cpu[name] / cpu['fly: built-in law']:6.2f}x built-in")

    base = case_b.replace(duration=args.duration)
    spec = {"samples": args.samples, "seed": 0,
            "vary": {"plant.mass": {"uniform": [0.3, 1.2]}, "plant.inertia": {"normal": [1.7, 0.2]}}}
    steps = args.samples * base.n_steps
    sweeps = {"sweep: built-in law": lambda: planquad.sweep(base, spec),
              "sweep: cascaded, compiled": lambda: planquad.sweep(base, spec, controller=CascadedNative(base))}
    results = {name: fn() for name, fn in sweeps.items()}       # warm-up, and the success rates
    s, s_cpu = interleaved_medians(sweeps, args.sweep_repeat)
    result = results["sweep: built-in law"]
    models = [plant_for(sample_scenario(base, result.fields, result.values[i], i)).model
              for i in range(args.samples)]
    s["bare Batch.step, same models"] = bare_batch_seconds(models, base.n_steps)     # wall only
    print(f"sweep: {args.samples} samples x {base.n_steps} steps = {steps:,} simulated steps")
    for name, seconds in s.items():
        rate = results[name].summary()["success_rate"] if name in results else None
        line = (f"  {name:30} {seconds:7.2f} s {steps / seconds:12,.0f} steps/s "
                f"{s['sweep: built-in law'] / seconds:6.1%} of the built-in law's steps/s")
        if name in s_cpu:
            line += (f" | CPU {s_cpu[name]:7.2f} s {steps / s_cpu[name]:10,.0f} steps/CPU-s "
                     f"{s_cpu['sweep: built-in law'] / s_cpu[name]:6.1%} of the built-in law's")
        print(line + (f"  (success rate {rate:.3f})" if rate is not None else ""))


if __name__ == "__main__":
    main()
