"""What motors with a speed cost per step: scenarios/motors_crazyflie.yaml against the same vehicle
with the paper's first-order lag (T1 = tau_m, thrust_max = k_T omega_max^2), same process, in turn.

    python bench/bench_motor.py [--repeats 5] [--samples 1000] [--duration 2]

1. the closed loop (continuous engine, native law at every RK4 stage, no logging);
2. a sweep of --samples plants (sampled engine, native batch step, metrics only).
Prints the median ratio motor/lag of each and its range. Asserts nothing.
"""

from __future__ import annotations

import argparse
import statistics
import time

from planquad.experiments.assemble import initial_state, law_for, plant_for
from planquad.experiments.sweep import group_loop
from planquad.scenario.loader import load_resolved
from planquad.sim.continuous import simulate

LAG = {"time_constant": 0.072, "thrust_max": 4.6e-8 * 2500.0**2}


def closed_loop_seconds(scenario) -> float:
    law = law_for(scenario)
    plant = plant_for(scenario, law, artefacts=False)
    start = time.perf_counter()
    simulate(plant, law, n_steps=scenario.n_steps, x0=initial_state(scenario), max_position_error=10.0,
             sink=lambda block: None, native=True)
    return time.perf_counter() - start


def sweep_seconds(scenario, samples: int) -> float:
    loop = group_loop([scenario] * samples)
    start = time.perf_counter()
    loop.run(scenario.n_steps, lambda block: None)
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--samples", type=int, default=1000)
    parser.add_argument("--duration", type=float, default=2.0)
    args = parser.parse_args()
    motor = load_resolved("scenarios/motors_crazyflie.yaml").replace(duration=args.duration)
    lag = motor.replace(plant={"actuator": LAG}, controller={"lag_compensation": True})
    for name, timer in (("closed loop", closed_loop_seconds),
                        (f"sweep of {args.samples}", lambda s: sweep_seconds(s, args.samples))):
        timer(motor), timer(lag)                     # warm: the native build, caches
        ratios = []
        for _ in range(args.repeats):
            ratios.append(timer(motor) / timer(lag))
        print(f"{name}: motor / lag per step {statistics.median(ratios):.3f} "
              f"(range {min(ratios):.3f} .. {max(ratios):.3f}, {args.repeats} rounds, "
              f"{motor.n_steps} steps)")


if __name__ == "__main__":
    main()
