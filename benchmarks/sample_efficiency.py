"""
Episodes (and env steps, wall-clock) until the mean-action policy first reaches a return threshold.

Measured the way ../shared/ANCHORS.md measures TRPO and ARS: after every ``--chunk`` training steps, the
deterministic (mean-action) policy is evaluated for 5 episodes; the first evaluation whose mean return reaches
the threshold stops the run. Observation normalisation (VecNormalize, obs only) as in rl-zoo's configs.

    python benchmarks/sample_efficiency.py --env Hopper-v5 --threshold 3120 --algo npg --policy LinearPolicy \\
        --max-steps 2000000 --hp n_steps=4096 delta=0.05
    python benchmarks/sample_efficiency.py --env Hopper-v5 --threshold 3120 --algo trpo --policy MlpPolicy

Hyperparameters after ``--hp`` are ``key=value`` pairs, values read as Python literals (``ast.literal_eval``).
"""

import argparse
import ast
import time

import numpy as np
import torch as th
from sb3_contrib import ARS, TRPO
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.vec_env import VecNormalize, sync_envs_normalization

from sb3_npg import NPG

ALGOS = {"npg": NPG, "trpo": TRPO, "ars": ARS}


class ThresholdCallback(BaseCallback):
    """
    Count finished training episodes; every ``chunk`` steps evaluate the mean action and stop at the threshold.

    :param eval_env: evaluation env (its normalisation statistics are synced from the training env)
    :param threshold: return to reach
    :param chunk: env steps between evaluations
    :param n_eval_episodes: evaluation episodes
    """

    def __init__(self, eval_env: VecNormalize, threshold: float, chunk: int, n_eval_episodes: int = 5) -> None:
        super().__init__()
        self.eval_env, self.threshold, self.chunk, self.n_eval_episodes = eval_env, threshold, chunk, n_eval_episodes
        self.episodes = 0
        self.next_eval = chunk
        self.reached: dict[str, float] | None = None
        self.history: list[tuple[int, int, float]] = []
        self.start = time.perf_counter()

    def _on_step(self) -> bool:
        self.episodes += int(np.sum(self.locals["dones"]))
        if self.num_timesteps < self.next_eval:
            return True
        self.next_eval += self.chunk
        sync_envs_normalization(self.training_env, self.eval_env)
        mean_return, _ = evaluate_policy(self.model, self.eval_env, self.n_eval_episodes, deterministic=True)
        self.history.append((self.num_timesteps, self.episodes, float(mean_return)))
        print(f"  steps={self.num_timesteps:8d} episodes={self.episodes:6d} mean-action return={mean_return:8.1f}")
        if mean_return >= self.threshold:
            self.reached = {
                "steps": self.num_timesteps,
                "episodes": self.episodes,
                "wall_s": time.perf_counter() - self.start,
                "return": float(mean_return),
            }
            return False
        return True


def run(args: argparse.Namespace, seed: int) -> dict[str, float] | None:
    """:return: the figures at the threshold, or None if it was not reached within ``--max-steps``."""
    env = VecNormalize(make_vec_env(args.env, n_envs=args.n_envs, seed=seed), norm_reward=False)
    eval_env = VecNormalize(make_vec_env(args.env, n_envs=1, seed=seed + 1000), norm_reward=False, training=False)
    hyperparameters = {key: ast.literal_eval(value) for key, value in (item.split("=", 1) for item in args.hp)}
    model = ALGOS[args.algo](args.policy, env, seed=seed, **hyperparameters)
    callback = ThresholdCallback(eval_env, args.threshold, args.chunk)
    model.learn(args.max_steps, callback=callback)
    return callback.reached


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", default="Hopper-v5")
    parser.add_argument("--threshold", type=float, default=3120.0)
    parser.add_argument("--algo", choices=sorted(ALGOS), default="npg")
    parser.add_argument("--policy", default="LinearPolicy")
    parser.add_argument("--n-envs", type=int, default=1)
    parser.add_argument("--max-steps", type=int, default=2_000_000)
    parser.add_argument("--chunk", type=int, default=20_000, help="env steps between evaluations")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0])
    parser.add_argument("--hp", nargs="*", default=[], help="hyperparameters as key=value")
    args = parser.parse_args()
    th.set_num_threads(1)
    for seed in args.seeds:
        print(f"{args.algo} {args.policy} {args.env} seed={seed} hp={args.hp}", flush=True)
        reached = run(args, seed)
        if reached is None:
            print(f"RESULT {args.env} {args.algo} {args.policy} seed={seed}: not reached in {args.max_steps} steps")
        else:
            print(
                f"RESULT {args.env} {args.algo} {args.policy} seed={seed}: threshold {args.threshold} reached after "
                f"{reached['episodes']} episodes, {reached['steps']} steps, {reached['wall_s']:.0f} s "
                f"(return {reached['return']:.0f})",
                flush=True,
            )


if __name__ == "__main__":
    main()
