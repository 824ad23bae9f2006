"""planquad.gym's vector environment beside bare Batch.step of the same models.

    python bench/bench_gym.py [--envs 1000] [--steps 500] [--residual]

Random actions; environment steps per second (one step of every env counts num_envs), and
the ratio to bare Batch.step of the same S models measured in the same run. Asserts nothing.
"""

from __future__ import annotations

import argparse
import pathlib
import sys
import time

import numpy as np

sys.path[:0] = [str(pathlib.Path(__file__).resolve().parents[1]), str(pathlib.Path(__file__).parent)]

import planquad.gym  # noqa: E402
from bench_speed import bare_batch_seconds  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--envs", type=int, default=1000)
    parser.add_argument("--steps", type=int, default=500)
    parser.add_argument("--residual", action="store_true")
    args = parser.parse_args()
    envs = planquad.gym.TrackVectorEnv("scenarios/case_b.yaml", num_envs=args.envs, residual=args.residual)
    envs.reset(seed=0)
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (args.steps, args.envs, 2))
    start = time.perf_counter()
    for k in range(args.steps):
        envs.step(actions[k])
    env_seconds = time.perf_counter() - start
    bare = bare_batch_seconds([p.model for p in envs.core.plants], args.steps)
    steps = args.envs * args.steps
    print(f"vector env, {args.envs} envs x {args.steps} steps ({'residual' if args.residual else 'thrust'} actions)")
    print(f"  TrackVectorEnv.step   {env_seconds:7.2f} s  {steps / env_seconds:12,.0f} env steps/s")
    print(f"  bare Batch.step       {bare:7.2f} s  {steps / bare:12,.0f} steps/s")
    print(f"  ratio {env_seconds / bare:.2f}x bare")


if __name__ == "__main__":
    main()
