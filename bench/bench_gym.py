"""planquad.gym's vector environment beside bare Batch.step of the same models.

    python bench/bench_gym.py [--envs 1000] [--steps 500] [--residual] [--control-rate HZ] [--sample-plants]
                              [--flight-computer [--python-loop]] [--rounds R]

Random actions; physics steps per second of all envs together (an environment step at a control
rate counts its physics steps), and the ratio to bare Batch.step of the same S models measured
in the same run. --sample-plants: scenarios/case_b_monte_carlo.yaml's plants (one per env).
--flight-computer: Case B flown by a 100 Hz flight computer, 10 ms late, from three sensors (the
action joins its command; an environment step is its 10 physics steps), its loop in C over all envs
(planquad.gym.native), an environment step in one C call where it can (planquad_gym_env_step;
PLANQUAD_STEP_LOOP=python: one C call and one Batch.step a physics step) or, with --python-loop,
each env's computer in Python (the reference). Asserts nothing.
"""

from __future__ import annotations

import argparse
import pathlib
import sys
import time

sys.path[:0] = [str(pathlib.Path(__file__).resolve().parents[1]), str(pathlib.Path(__file__).parent)]

import planquad  # noqa: E402
import planquad.gym  # noqa: E402

import numpy as np  # noqa: E402
from bench_speed import bare_batch_seconds  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--envs", type=int, default=1000)
    parser.add_argument("--steps", type=int, default=500, help="physics steps per env")
    parser.add_argument("--residual", action="store_true")
    parser.add_argument("--control-rate", type=float, default=None, help="Hz (default: the physics rate)")
    parser.add_argument("--sample-plants", action="store_true")
    parser.add_argument("--flight-computer", action="store_true")
    parser.add_argument("--python-loop", action="store_true", help="the flight computers in Python")
    parser.add_argument("--rounds", type=int, default=1, help="env and bare timed in this many alternating rounds")
    args = parser.parse_args()
    name = "case_b_monte_carlo" if args.sample_plants else "case_b"
    scenario = f"scenarios/{name}.yaml"
    if args.flight_computer:
        sensors = {"position": {"rate": 100, "std": [0.002, 0.002]}, "attitude": {"rate": 500, "std": 0.002},
                   "rate": {"rate": 500, "std": 0.005}}
        scenario = planquad.load_scenario(scenario).with_overrides(
            {"controller.rate": 100, "controller.delay": 0.01, "sensors": sensors})
    envs = planquad.gym.TrackVectorEnv(scenario, num_envs=args.envs, residual=args.residual,
                                       sample_plants=args.sample_plants, control_rate=args.control_rate,
                                       native=False if args.python_loop else None)
    envs.reset(seed=0)
    n = args.steps // envs.repeat
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (n, args.envs, 2))
    # In rounds, each env round followed by bare Batch.step of as many steps: on a loaded machine the
    # two see the same load; the ratio is the median of the rounds'.
    rounds = max(1, min(args.rounds, n))
    env_seconds = bare = 0.0
    ratios = []
    models = [p.model for p in envs.core.plants]
    for part in np.array_split(np.arange(n), rounds):
        start = time.perf_counter()
        for k in part:
            envs.step(actions[k])
        spent = time.perf_counter() - start
        base = bare_batch_seconds(models, len(part) * envs.repeat)
        env_seconds, bare = env_seconds + spent, bare + base
        ratios.append(spent / base)
    physics = args.envs * n * envs.repeat
    native = envs.core.native
    loop = "Python: " + str(envs.core.not_native_because) if native is None else (
        "C, the env step in one call" if native.loop is not None else f"C, one call a physics step: {native.not_loop_because}")
    mode = ("residual" if args.residual else "thrust") + (f", flight computer ({loop})" if args.flight_computer else "")
    print(f"vector env, {args.envs} envs x {n} steps of {envs.repeat} physics steps ({mode} actions)")
    print(f"  TrackVectorEnv.step   {env_seconds:7.2f} s  {physics / env_seconds:12,.0f} physics steps/s  "
          f"{args.envs * n / env_seconds:10,.0f} env steps/s")
    print(f"  bare Batch.step       {bare:7.2f} s  {physics / bare:12,.0f} steps/s")
    print(f"  ratio {env_seconds / bare:.2f}x bare (median of {rounds} interleaved rounds: {np.median(ratios):.2f}x)")


if __name__ == "__main__":
    main()
