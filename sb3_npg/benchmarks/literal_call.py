"""
The README's literal call, ``NPG(policy, env_id, seed=s).learn(steps)`` with nothing else, over seeds: train, save
``model.zip`` alone (no VecNormalize file), then measure it with ``python -m simplepol_envs.getup`` (20 lying and
20 standing starts, mean actions) on a task with lying starts, or by its mean-action return over 20 episodes
(reset seeds 0-19, as the shipped policies are measured) on any other env, such as the stock ``Hopper-v5``. Prints
one line per seed, the worst seed first, and "seeds meeting / seeds run".

A stopped run continues from its newest checkpoint (every ``--save-freq`` steps) when the same command is run again;
a finished one (its ``model.zip`` exists) is only evaluated. Example::

    sb3-npg bench literal_call --policy RFFPolicy --seeds 0 1 2 3 4 --steps 2000000 --out results/literal

``-params delta:0.05`` (rl-zoo's ``k:v`` syntax) tries another default: the call becomes
``NPG(policy, env_id, seed=s, delta=0.05)``, everything else unchanged. What NPG's defaults cost on a stock task,
against the previous ones::

    sb3-npg bench literal_call --env Hopper-v5 --seeds 0 1 2 --steps 1000000 --out results/defaults/new
    sb3-npg bench literal_call --env Hopper-v5 --seeds 0 1 2 --steps 1000000 --out results/defaults/old \
        -params n_steps:4096 gamma:0.995 gae_lambda:0.97 delta:0.05 \
        "policy_kwargs:dict(normalize_observations=False)"
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import pandas as pd
from rl_zoo3.utils import StoreDict

from simplepol_envs.vocabulary import add_deprecated_alias, finite_float, positive_int, vocabulary


def train(
    policy: str, env_id: str, seed: int, steps: int, run: Path, save_freq: int, npg_kwargs: dict[str, Any]
) -> Path:
    """
    Train one seed (or continue it from its newest checkpoint) and save ``run/model.zip``.

    :param policy: ``"RFFPolicy"`` or ``"LinearPolicy"``
    :param env_id: the task
    :param seed: the seed
    :param steps: total env steps
    :param run: the run's folder
    :param save_freq: checkpoint every this many steps
    :param npg_kwargs: candidate defaults passed to ``NPG`` (empty for the literal call)
    :return: the saved model
    """
    import torch as th
    from stable_baselines3.common.callbacks import CheckpointCallback
    from stable_baselines3.common.env_util import make_vec_env

    import simplepol_envs  # noqa: F401  (registers the tasks)
    from sb3_npg import NPG

    th.set_num_threads(1)
    final = run / "model.zip"
    if final.is_file():
        return final
    checkpoints = sorted((run / "checkpoints").glob("npg_*_steps.zip"), key=lambda p: int(p.stem.split("_")[1]))
    callback = CheckpointCallback(save_freq, str(run / "checkpoints"), name_prefix="npg")
    if checkpoints:
        model = NPG.load(checkpoints[-1], env=make_vec_env(env_id, seed=seed), tensorboard_log=str(run / "tb"))
        model.learn(steps - model.num_timesteps, callback=callback, reset_num_timesteps=False)
    else:
        model = NPG(policy, env_id, seed=seed, tensorboard_log=str(run / "tb"), **npg_kwargs)  # the literal call
        model.learn(steps, callback=callback)
    model.save(final)
    return final


def getup(model: Path, env_id: str) -> dict[str, float]:
    """:return: the get-up summary of ``python -m simplepol_envs.getup`` for one model (run as users run it)"""
    command = [sys.executable, "-m", "simplepol_envs.getup", "--model", str(model), "--env", env_id]
    command += ["--algo", "sb3_npg:NPG", "--episodes", "20", "--within", "2", "--out", str(model.parent)]
    subprocess.run(command, check=True, stdout=subprocess.DEVNULL)
    return pd.read_csv(model.parent / "getup.csv").iloc[0].to_dict()


#: Episodes of the mean-action return on an env without lying starts (reset seeds 0, 1, ...).
RETURN_EPISODES = 20


def mean_return(model: Path, env_id: str) -> dict[str, float]:
    """:return: the mean-action return of ``RETURN_EPISODES`` episodes of ``env_id`` (its mean and std)"""
    import numpy as np

    from sb3_npg import NPG
    from sb3_npg.pretrained.measure import episode_figures

    returns = episode_figures(NPG.load(model, device="cpu"), env_id, range(RETURN_EPISODES)).returns
    return {"episodes": RETURN_EPISODES, "return_mean": float(np.mean(returns)), "return_std": float(np.std(returns))}


def one_seed(
    policy: str, env_id: str, seed: int, steps: int, out: Path, save_freq: int, npg_kwargs: dict[str, Any]
) -> dict[str, float]:
    from sb3_npg.pretrained.measure import has_getup

    run = out / f"{policy}_seed{seed}"
    model = train(policy, env_id, seed, steps, run, save_freq, npg_kwargs)
    figures = getup(model, env_id) if has_getup(env_id) else mean_return(model, env_id)
    return {"policy": policy, "seed": seed, **figures}


def build_parser() -> argparse.ArgumentParser:
    """:return: the parser of ``sb3-npg bench literal_call``"""
    common = vocabulary(
        policy={"nargs": "+", "default": ["rff"], "help": "policy kinds (LinearPolicy, RFFPolicy: the same)"},
        env={"default": "SimpleHopperDiverse-v0"},
        seeds={"default": [0, 1, 2, 3, 4]},
        steps={"default": 2_000_000},
        parallel_runs={"default": os.cpu_count() or 1},
        out={"required": True},
        hyperparams={"default": [], "help": "candidate defaults of NPG, as k:v (the zoo's -params syntax)"},
    )
    parser = argparse.ArgumentParser(
        prog="sb3-npg bench literal_call", description=__doc__.split("\n\n")[0], parents=[common]
    )
    parser.add_argument("--save-freq", type=positive_int, default=500_000)
    add_deprecated_alias(parser, "--workers", "--parallel-runs", type=positive_int)
    add_deprecated_alias(parser, "--npg-kwargs", "--hyperparams", nargs="+")
    parser.add_argument("--min-up", type=finite_float, default=0.9, help="goal: share of lying starts up within 2 s")
    parser.add_argument("--min-speed", type=finite_float, default=1.2, help="goal: speed from standing (m/s)")
    parser.add_argument("--min-ratio", type=finite_float, default=0.8, help="goal: speed once up / speed from standing")
    parser.add_argument(
        "--min-return",
        type=finite_float,
        default=None,
        help="goal on an env without lying starts: mean-action return (default: the paper's Table 2 threshold)",
    )
    return parser


def main(argv: Sequence[str] | None = None) -> None:
    """
    Run the benchmark.

    :param argv: its flags (``None``: ``sys.argv[1:]``)
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    args.out = Path(args.out)
    npg_kwargs = argparse.Namespace()
    try:
        StoreDict([], "kwargs")(parser, npg_kwargs, args.hyperparams)
    except (SyntaxError, NameError, ValueError, TypeError) as error:
        parser.error(f"argument -params/--hyperparams: {error}")
    classes = {"linear": "LinearPolicy", "rff": "RFFPolicy"}
    jobs = [(classes[policy], seed) for policy in args.policy for seed in args.seeds]
    with ProcessPoolExecutor(args.parallel_runs) as pool:
        futures = [
            pool.submit(one_seed, policy, args.env, seed, args.steps, args.out, args.save_freq, npg_kwargs.kwargs)
            for policy, seed in jobs
        ]
        table = pd.DataFrame([future.result() for future in futures])
    pd.set_option("display.width", 200)
    if "return_mean" in table:
        report_returns(table, args.env, args.min_return)
    else:
        report_getup(table, args.min_up, args.min_speed, args.min_ratio)
    table.to_csv(args.out / "literal_call.csv", index=False)


def report_getup(table: pd.DataFrame, min_up: float, min_speed: float, min_ratio: float) -> None:
    """Mark and print the seeds that meet the get-up goal, the worst seed first."""
    table["meets"] = (
        (table["up_share"] >= min_up) & (table["speed_standing"] >= min_speed) & (table["ratio"] >= min_ratio)
    )
    table.sort_values(["policy", "speed_standing"], inplace=True)  # the worst seed first
    print(table[["policy", "seed", "up_share", "time_to_up", "speed_after_up", "speed_standing", "ratio", "meets"]])
    for policy, rows in table.groupby("policy"):
        print(
            f"{policy}: {int(rows['meets'].sum())} / {len(rows)} seeds meet the goal; worst speed from standing "
            f"{rows['speed_standing'].min():.2f} m/s, median {rows['speed_standing'].median():.2f} m/s"
        )


def report_returns(table: pd.DataFrame, env_id: str, min_return: float | None) -> None:
    """Mark and print the seeds whose mean-action return meets ``min_return``, the worst seed first."""
    from sb3_npg.experiments.paper import THRESHOLDS

    goal = min_return if min_return is not None else THRESHOLDS.get(env_id)
    table["meets"] = table["return_mean"] >= goal if goal is not None else float("nan")
    table.sort_values(["policy", "return_mean"], inplace=True)  # the worst seed first
    print(table[["policy", "seed", "return_mean", "return_std", "meets"]])
    for policy, rows in table.groupby("policy"):
        reached = f"{int(rows['meets'].sum())} / {len(rows)} seeds reach {goal:g}; " if goal is not None else ""
        print(
            f"{policy}: {reached}worst mean-action return {rows['return_mean'].min():.1f}, "
            f"median {rows['return_mean'].median():.1f}"
        )


if __name__ == "__main__":
    main()
