"""What the aerodynamics cost per step: all terms on against none, same process, same plant.

    python bench/bench_aero.py [--repeat 5] [--samples 1000]

(1) The closed loop in the continuous native engine (the C stage callback, wrench at every RK4
stage): scenarios/wind_hover.yaml with every aerodynamic term on (half_kg, flapping and ground
effect added, mean wind, profile and Dryden turbulence), against the same run without an
`aerodynamics:` block. (2) A sweep's sampled native step (mujoco.batch, metrics only, as
`planquad sweep` runs it) over `--samples` plants, with and without. Each pair is timed
alternately in process CPU time (other sessions' load on a shared machine moves wall time by
tens of percent), the best of `--repeat`; the ratios are printed (the issue's target: <= 1.10).
Prints numbers, asserts nothing.
"""

from __future__ import annotations

import argparse
import dataclasses
import pathlib
import sys
import time


sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))

from planquad.experiments.assemble import initial_state, law_for, plant_for  # noqa: E402
from planquad.scenario.loader import load_resolved  # noqa: E402
from planquad.sim.continuous import simulate  # noqa: E402
from planquad.sim.sampled import SampledLoop  # noqa: E402

ALL_ON = {"aerodynamics.flapping": 1e-5, "aerodynamics.ground_effect": True,
          "wind.profile": {"speed": 1.0, "height": 10.0}}


def _scenarios():
    s = load_resolved("scenarios/wind_hover.yaml").with_overrides(ALL_ON)
    assert s.disturbances.air is not None and s.disturbances.air.params.ground_effect
    still = dataclasses.replace(s, disturbances=dataclasses.replace(s.disturbances, air=None))
    return s, still


def _closed_loop(s, plant, law, steps: int) -> float:
    start = time.process_time()
    outcome = simulate(plant, law, n_steps=steps, x0=initial_state(s), max_position_error=10.0,
                       sink=lambda block: None, native=True, disturbances=s.disturbances)
    assert outcome.law == "native" and outcome.status == "completed", outcome
    return time.process_time() - start


def _sweep(s, plants, law, steps: int) -> float:
    loop = SampledLoop(plants, law, initial_state(s), max_position_error=10.0,
                       disturbances=[s.disturbances] * len(plants), native=True, record=False)
    assert loop.native is not None
    start = time.process_time()
    loop.run(steps, lambda block: None)
    return time.process_time() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--samples", type=int, default=1000)
    parser.add_argument("--steps", type=int, default=10000, help="closed-loop steps per run")
    parser.add_argument("--sweep-steps", type=int, default=500, help="steps of each sweep sample")
    args = parser.parse_args()
    on, off = _scenarios()
    law = law_for(on)
    plant = plant_for(on, law)              # the ground plane: both fly the same model
    times = {"on": [], "off": []}
    for _ in range(args.repeat):
        for name, s in (("off", off), ("on", on)):
            times[name].append(_closed_loop(s, plant, law, args.steps))
    loop_ratio = min(times["on"]) / min(times["off"])
    print(f"closed loop, continuous native engine, {args.steps} steps: {min(times['off']) / args.steps * 1e6:.2f} us "
          f"a step without, {min(times['on']) / args.steps * 1e6:.2f} us with: ratio {loop_ratio:.3f}")
    plants = [plant_for(on, law, artefacts=False) for _ in range(args.samples)]
    sweep = {"on": [], "off": []}
    for _ in range(max(2, args.repeat // 2)):
        for name, s in (("off", off), ("on", on)):
            sweep[name].append(_sweep(s, plants, law, args.sweep_steps))
    sweep_ratio = min(sweep["on"]) / min(sweep["off"])
    print(f"sweep, sampled native step, {args.samples} samples x {args.sweep_steps} steps: "
          f"{min(sweep['off']):.3f} s without, {min(sweep['on']):.3f} s with: ratio {sweep_ratio:.3f}")
    print(f"target <= 1.10: closed loop {'met' if loop_ratio <= 1.10 else 'NOT met'}, "
          f"sweep {'met' if sweep_ratio <= 1.10 else 'NOT met'}")


if __name__ == "__main__":
    main()
