"""The flight computer's cost, beside the sampled law and bare MuJoCo.

    python bench/bench_flight_computer.py [--repeat 3] [--samples 200] [--duration 5]

In one process, the repeats taken in turn: `fly` of Case B with `sampling: step`
(the native law), the same law as a flight computer at the physics rate, at 100 Hz 10 ms
late, with sensors, with sensors and the Kalman filter (each through the native loop,
planquad/sim/native/avionics.c, where it can run); and bare mj_step of the same model.
Then the simulation alone (simulate_sampled, no log) of the native law and of the flight computer
with sensors and with sensors + EKF: its Python loop, its native per-step work called once a
physics step beside Batch.step, and the C loop over a block's steps (planquad/sim/native/loop.c),
in turn with bare mj_step. Then a sweep of --samples plants with the whole flight computer,
per step (PLANQUAD_STEP_LOOP=python), with the C loop whose per-sample work runs on the caller's
thread before the threads' mj_steps (PLANQUAD_LOOP_FUSE=0) and with the C loop whose threads'
chunks take it beside the mj_steps (fused, the default), beside bare Batch.step, the repeats
taken in turn and the medians compared (--sweeps-only: these alone).
Prints the cost per step and the ratios. Asserts nothing.
"""

from __future__ import annotations

import argparse
import os
import pathlib
import platform
import sys

import mujoco
import numpy as np

sys.path[:0] = [str(pathlib.Path(__file__).resolve().parents[1]), str(pathlib.Path(__file__).parent)]

import planquad  # noqa: E402
from planquad.experiments.assemble import initial_state, law_for, plant_for  # noqa: E402
from planquad.sim.sampled import simulate_sampled  # noqa: E402
from planquad.experiments.sweep import sample_scenario  # noqa: E402
from bench_speed import bare_batch_seconds, bare_stepping, interleaved_medians  # noqa: E402  (this folder: the same turn-taking)

SENSORS = {"position": {"rate": 100, "std": [0.002, 0.002]}, "attitude": {"rate": 500, "std": 0.002},
           "rate": {"rate": 500, "std": 0.005}}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--samples", type=int, default=200)
    parser.add_argument("--duration", type=float, default=5.0)
    parser.add_argument("--sweeps-only", action="store_true", help="only the sweeps")
    args = parser.parse_args()
    case_b = planquad.load_scenario("scenarios/case_b.yaml").replace(duration=args.duration)
    n = case_b.n_steps
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, mujoco {mujoco.__version__}, "
          f"numpy {np.__version__}; Case B, {n} steps")
    bare = bare_stepping(plant_for(case_b).model, n)

    variants = {
        "step, native law": {"controller.sampling": "step"},
        "flight computer at 1000 Hz": {"controller.rate": 1000},
        "100 Hz, 10 ms late": {"controller.rate": 100, "controller.delay": 0.01},
        "+ sensors": {"controller.rate": 100, "controller.delay": 0.01, "sensors": SENSORS},
        "+ sensors + EKF": {"controller.rate": 100, "controller.delay": 0.01, "sensors": SENSORS,
                            "estimator": {"type": "kalman"}},
    }
    flights = {name: case_b.with_overrides(v) for name, v in variants.items()}
    if not args.sweeps_only:
        single_runs(args, n, bare, flights)
    sweeps(args, flights)


def single_runs(args, n: int, bare, flights: dict) -> None:
    t = interleaved_medians({"bare mj_step": bare, **{
        name: (lambda s=s: planquad.fly(s, keep_steps=False)) for name, s in flights.items()}}, args.repeat)
    for name, seconds in t.items():
        print(f"  {name:30} {seconds * 1e3:9.1f} ms {seconds / n * 1e6:8.2f} us/step "
              f"{seconds / t['bare mj_step']:7.2f}x bare")

    # The simulation alone: the Python loop, the native per-step work called once a step beside
    # Batch.step (loop=False), and the C loop over the block's steps (the same law, sensors, filter).
    loops = {}
    paths = {"Python loop": (False, False), "native, per step": (True, False), "native, C loop": (True, True)}
    for name in ("step, native law", "+ sensors", "+ sensors + EKF"):
        s = flights[name]
        law = law_for(s)
        plant = plant_for(s, law)
        for path, (native, loop) in paths.items():
            if name == "step, native law" and not native:
                continue
            loops[f"{name}, {path}"] = (
                lambda s=s, law=law, plant=plant, native=native, loop=loop: simulate_sampled(
                    plant, law, n_steps=n, x0=initial_state(s), max_position_error=10.0, sink=lambda b: None,
                    disturbances=s.disturbances, native=native, loop=loop))
    t = interleaved_medians({"bare mj_step": bare, **loops}, args.repeat)
    print("simulation alone (simulate_sampled, no log):")
    for name, seconds in t.items():
        print(f"  {name:40} {seconds * 1e3:9.1f} ms {seconds / n * 1e6:8.2f} us/step "
              f"{seconds / t['bare mj_step']:7.2f}x bare")

def sweeps(args, flights: dict) -> None:
    spec = {"samples": args.samples, "seed": 0, "vary": {"plant.mass": {"uniform": [0.3, 1.2]},
                                                          "disturbances.seed": {"integers": [0, 1000]}}}
    paths = {"sweep, per step": {"PLANQUAD_STEP_LOOP": "python"},
             "sweep, C loop, unfused": {"PLANQUAD_LOOP_FUSE": "0"}, "sweep, C loop, fused": {}}
    for name in ("+ sensors", "+ sensors + EKF"):
        whole = flights[name].with_overrides({"disturbances": [{"type": "white_force", "std": [0.01, 0.01]}]})
        steps = args.samples * whole.n_steps
        result = planquad.sweep(whole, spec)
        models = [plant_for(sample_scenario(whole, result.fields, result.values[i], i)).model
                  for i in range(args.samples)]

        def swept(env):
            os.environ.update(env)
            try:
                planquad.sweep(whole, spec)
            finally:
                for key in env:
                    os.environ.pop(key)
        t = interleaved_medians({"bare Batch.step": lambda: bare_batch_seconds(models, whole.n_steps),
                                 **{label: (lambda env=env: swept(env)) for label, env in paths.items()}},
                                args.repeat)
        bare_batch = t.pop("bare Batch.step")
        print(f"sweep: {args.samples} samples x {whole.n_steps} steps, flight computer at 100 Hz, "
              f"10 ms late, {name[2:]} (medians of {args.repeat}, in turn)")
        print(f"  {'bare Batch.step, same models':28} {bare_batch:7.2f} s  "
              f"{steps / bare_batch:12,.0f} steps/s")
        for label, seconds in t.items():
            print(f"  {label:28} {seconds:7.2f} s  {steps / seconds:12,.0f} steps/s "
                  f"(success rate {result.summary()['success_rate']:.3f}): {seconds / bare_batch:.2f}x bare "
                  f"({bare_batch / seconds:.1%} of bare Batch.step's steps/s)")


if __name__ == "__main__":
    main()
