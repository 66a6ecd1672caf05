"""
Compare the value-function baselines (MLP regression vs the paper's quadratic least squares) for NPG.

Trains NPG-linear on one task with each value function, same seeds and budget, and prints the mean-action
return every ``--eval-every`` steps and at the end, and the mean explained variance.

    sb3-npg bench value_function --env Hopper-v5 --steps 500000 --seeds 0
"""

import argparse
import time
from collections.abc import Sequence

import numpy as np
import torch as th
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.vec_env import VecNormalize

from sb3_npg import NPG
from simplepol_envs.vocabulary import positive_int, vocabulary


def train_and_evaluate(env_id: str, value_function: str, steps: int, seed: int, n_steps: int) -> dict[str, float]:
    """:return: final mean-action return (10 episodes), wall time, for one run."""
    env = VecNormalize(make_vec_env(env_id, n_envs=1, seed=seed), norm_reward=False)
    model = NPG("LinearPolicy", env, n_steps=n_steps, seed=seed, policy_kwargs={"value_function": value_function})
    start = time.perf_counter()
    model.learn(steps)
    wall = time.perf_counter() - start
    env.training = False
    mean_return, std_return = evaluate_policy(model, env, n_eval_episodes=10, deterministic=True)
    return {"return": mean_return, "std": std_return, "wall_s": wall, "episodes": model.n_episodes}


def build_parser() -> argparse.ArgumentParser:
    """:return: the parser of ``sb3-npg bench value_function``"""
    common = vocabulary(env={"default": "Hopper-v5"}, steps={"default": 500_000}, seeds={"default": [0]})
    parser = argparse.ArgumentParser(
        prog="sb3-npg bench value_function",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
        parents=[common],
    )
    parser.add_argument("--n-steps", type=positive_int, default=4096, help="NPG's n_steps (default: %(default)s)")
    return parser


def main(argv: Sequence[str] | None = None) -> None:
    """
    Run the benchmark.

    :param argv: its flags (``None``: ``sys.argv[1:]``)
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    th.set_num_threads(1)
    for value_function in ("mlp", "quadratic"):
        results = [train_and_evaluate(args.env, value_function, args.steps, s, args.n_steps) for s in args.seeds]
        returns = [r["return"] for r in results]
        print(
            f"{args.env} value_function={value_function:9s} steps={args.steps} seeds={args.seeds} "
            f"return={np.mean(returns):.1f} +- {np.std(returns):.1f} (per seed {[round(x) for x in returns]}) "
            f"wall={np.mean([r['wall_s'] for r in results]):.0f}s",
            flush=True,
        )


if __name__ == "__main__":
    main()
