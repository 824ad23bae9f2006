"""A residual on top of the paper's law, found by random search in a few seconds.

    python examples/gym_random_search.py [--iterations 20]

The policy is linear in the observation, a = W·obs (W 2×16), added to planquad's own law
(residual=True, so W = 0 is the paper's law exactly). Each iteration perturbs W, flies one
short Case B episode per sign (antithetic pairs) and keeps the better W: nothing heavy, but
the whole loop of a learning study: reset, step, reward, terminated/truncated.
"""

from __future__ import annotations

import argparse
import pathlib
import sys

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))

import planquad  # noqa: E402  (before numpy: planquad pins numpy's kernels, docs/api.md)
import planquad.gym  # noqa: E402

import numpy as np  # noqa: E402


def episode(env, W: np.ndarray) -> float:
    obs, _ = env.reset(seed=0)
    total, done = 0.0, False
    while not done:
        obs, reward, terminated, truncated, _ = env.step(np.clip(W @ obs, -1.0, 1.0))
        total, done = total + reward, terminated or truncated
    return total


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--iterations", type=int, default=20)
    args = parser.parse_args()
    scenario = planquad.load_scenario("scenarios/case_b.yaml").replace(duration=2.0)
    env = planquad.gym.TrackEnv(scenario, residual=True, control_rate=100)
    rng = np.random.default_rng(0)
    W = np.zeros((2, 16))
    best = episode(env, W)
    print(f"the paper's law (W = 0): return {best:.1f}")
    for i in range(args.iterations):
        delta = rng.normal(0.0, 0.1, W.shape)     # the observation is scaled: entries of order 1
        for candidate in (W + delta, W - delta):
            score = episode(env, candidate)
            if score > best:
                W, best = candidate, score
        print(f"iteration {i + 1}: best return {best:.1f}")


if __name__ == "__main__":
    main()
