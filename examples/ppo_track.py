"""PPO learns a residual over the paper's law on Case B's uncertain plants (pip install 'planquad[rl]').

    python examples/ppo_track.py                    # ~15 min on 2 CPU cores; writes docs/images/ppo_track.png
    python examples/ppo_track.py --smoke            # a few thousand steps: it runs and is deterministic

Training: stable-baselines3 PPO on planquad.gym.TrackVectorEnv through its SB3 adapter, residual
mode at 50 Hz (the law at 1 kHz, the action held 20 steps), each episode a plant drawn from
scenarios/case_b_monte_carlo.yaml's `sweep:` block (mass U(0.3, 1.2), inertia N(1.7, 0.2), rotor
lag log-U(0.5, 5 ms)), 2 s of the circle. Evaluation: the deterministic policy and the zero
residual (the paper's law) on the same held-out plants, drawn from another seed than training's.
Prints one JSON line per evaluation, and the summary last.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import sys
import time

REPO = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

import planquad  # noqa: E402  (before numpy: planquad pins numpy's kernels, docs/api.md)
import planquad.gym  # noqa: E402

import numpy as np  # noqa: E402

CONTROL_RATE = 50.0        # Hz
RESIDUAL_SCALE = 1.0       # the residual's full scale: the hover thrust per rotor (the lightest plants need −0.7 of it)
EVAL_SEED = 1_000_003      # held-out plants: a generator training never uses


def scenario(duration: float):
    return planquad.load_scenario(REPO / "scenarios" / "case_b_monte_carlo.yaml").replace(duration=duration)


def make_envs(s, num_envs: int):
    return planquad.gym.TrackVectorEnv(s, num_envs=num_envs, residual=True, sample_plants=True, nthread=1,
                                       control_rate=CONTROL_RATE, residual_scale=RESIDUAL_SCALE)


def evaluate(envs, policy=None) -> np.ndarray:
    """One episode per env from the held-out seed; policy(obs (S, 16)) -> actions (S, 2), None: the
    zero residual. Returns each env's return (S,)."""
    obs, _ = envs.reset(seed=EVAL_SEED)
    total, done = np.zeros(envs.num_envs), np.zeros(envs.num_envs, dtype=bool)
    while not done.all():
        actions = np.zeros((envs.num_envs, 2)) if policy is None else policy(obs)
        obs, reward, terminated, truncated = envs.advance(actions, np.flatnonzero(~done))
        total += np.where(done, 0.0, reward)
        done |= terminated | truncated
    return total


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--timesteps", type=int, default=150_000, help="agent steps of training")
    parser.add_argument("--envs", type=int, default=16)
    parser.add_argument("--eval-plants", type=int, default=64)
    parser.add_argument("--evals", type=int, default=10, help="evaluations on the held-out plants during training")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--duration", type=float, default=2.0, help="s per episode")
    parser.add_argument("--threads", type=int, default=1, help="torch threads")
    parser.add_argument("--figure", type=pathlib.Path, default=REPO / "docs" / "images" / "ppo_track.png")
    parser.add_argument("--blind", action="store_true",
                        help="zero the observation's integral and previous action (the ablation of docs/gym.md)")
    parser.add_argument("--smoke", action="store_true", help="4 envs, 0.2 s episodes, 1,024 steps, no figure")
    args = parser.parse_args()
    if args.smoke:
        args.timesteps, args.envs, args.eval_plants, args.evals, args.duration = 1024, 4, 4, 1, 0.2
    try:
        import torch
        from stable_baselines3 import PPO
        from stable_baselines3.common.callbacks import BaseCallback
        from stable_baselines3.common.vec_env import VecNormalize

        from planquad.gym.sb3 import TrackVecEnv
    except ImportError as error:
        print(f"ppo_track: {error.name} is missing; pip install 'planquad[rl]'", file=sys.stderr)
        return 2
    torch.set_num_threads(args.threads)          # the machine is shared: small and deterministic
    s = scenario(args.duration)
    held_out = make_envs(s, args.eval_plants)
    law = evaluate(held_out)
    venv = TrackVecEnv(make_envs(s, args.envs))
    venv.seed(args.seed)
    if args.blind:
        venv = Blind(venv)
    # Returns of −1 to −100 per step: the value function learns the normalised reward.
    venv = VecNormalize(venv, norm_obs=False, norm_reward=True, gamma=0.99)
    n_steps = 64 if args.smoke else 256
    model = PPO("MlpPolicy", venv, n_steps=n_steps, batch_size=256 if not args.smoke else 64,
                n_epochs=2 if args.smoke else 10,
                learning_rate=3e-4, gamma=0.99, gae_lambda=0.95, clip_range=0.2, ent_coef=0.0, seed=args.seed,
                policy_kwargs={"net_arch": [64, 64], "log_std_init": -1.0}, device="cpu", verbose=0)

    def policy(obs):
        return model.predict(blind(obs) if args.blind else obs, deterministic=True)[0]

    curve = [{"timesteps": 0, "policy": float(law.mean()), "law": float(law.mean()), "train_s": 0.0}]
    print(json.dumps(curve[0]), flush=True)
    every = max(n_steps * args.envs, args.timesteps // args.evals // (n_steps * args.envs) * n_steps * args.envs)

    class Curve(BaseCallback):
        """Evaluates on the held-out plants every `every` steps; its time is not training's."""

        def __init__(self):
            super().__init__()
            self.eval_s, self.last = 0.0, 0

        def _on_step(self) -> bool:
            if self.num_timesteps - self.last >= every:
                self.last = self.num_timesteps
                start = time.perf_counter()
                score = evaluate(held_out, policy)
                self.eval_s += time.perf_counter() - start
                point = {"timesteps": self.num_timesteps, "policy": float(score.mean()), "law": float(law.mean()),
                         "train_s": round(time.perf_counter() - began - self.eval_s, 1)}
                curve.append(point)
                print(json.dumps(point), flush=True)
            return True

    callback = Curve()
    began = wall = time.perf_counter()
    model.learn(total_timesteps=args.timesteps, callback=callback)
    train_s = time.perf_counter() - began - callback.eval_s
    final = evaluate(held_out, policy)
    again = evaluate(held_out, policy)
    summary = {"law": float(law.mean()), "policy": float(final.mean()),
               "improvement": float(1.0 - final.mean() / law.mean()),
               "better_plants": int((final > law).sum()), "plants": int(len(law)),
               "timesteps": int(model.num_timesteps), "train_s": round(train_s, 1),
               "wall_s": round(time.perf_counter() - wall, 1), "torch_threads": torch.get_num_threads(),
               "repeatable": bool(np.array_equal(final, again)), "finite": bool(np.isfinite(final).all()),
               "returns_policy": final.round(3).tolist(), "returns_law": law.round(3).tolist()}
    if not args.smoke:
        curve.append({"timesteps": int(model.num_timesteps), "policy": summary["policy"], "law": summary["law"],
                      "train_s": summary["train_s"]})
        figure(curve, args.figure)
    print(json.dumps(summary), flush=True)
    return 0 if summary["finite"] and summary["repeatable"] else 1


def blind(obs: np.ndarray) -> np.ndarray:
    """The observation without the integral of the position error and the previous action."""
    obs = obs.copy()
    obs[..., 12:16] = 0.0
    return obs


def Blind(venv):
    from stable_baselines3.common.vec_env import VecEnvWrapper

    class _Blind(VecEnvWrapper):
        def reset(self):
            return blind(self.venv.reset())

        def step_wait(self):
            obs, reward, done, infos = self.venv.step_wait()
            for info in infos:
                if "terminal_observation" in info:
                    info["terminal_observation"] = blind(info["terminal_observation"])
            return blind(obs), reward, done, infos

    return _Blind(venv)


def figure(curve: list[dict], path: pathlib.Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    steps = [p["timesteps"] for p in curve]
    fig, ax = plt.subplots(figsize=(6, 3.5), dpi=120)
    ax.plot(steps, [p["policy"] for p in curve], "o-", label="PPO residual (held-out plants)")
    ax.axhline(curve[0]["law"], color="k", ls="--", label="the paper's law (zero residual)")
    ax.axhline(0.7 * curve[0]["law"], color="gray", ls=":", label="30 % better than the law")
    ax.set_xlabel("training steps (50 Hz actions)")
    ax.set_ylabel("mean return, 2 s episode")
    ax.set_title(f"PPO on Case B's uncertain plants ({curve[-1]['train_s'] / 60:.1f} min training)")
    ax.legend(loc="lower right", fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)


if __name__ == "__main__":
    sys.exit(main())
