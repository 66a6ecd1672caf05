"""
The README's literal call, ``NPG(policy, env_id, seed=s).learn(steps)`` with nothing else, over seeds: train, save
``model.zip`` alone (no VecNormalize file), then measure it with ``python -m simplepol_envs.getup`` (20 lying and
20 standing starts, mean actions). Prints one line per seed, the worst seed first, and "seeds meeting / seeds run".

A stopped run continues from its newest checkpoint (every ``--save-freq`` steps) when the same command is run again;
a finished one (its ``model.zip`` exists) is only evaluated. Example::

    python benchmarks/literal_call.py --policy RFFPolicy --seeds 0 1 2 3 4 --steps 2000000 --out results/literal

``--npg-kwargs delta:0.05`` (rl-zoo's ``k:v`` syntax) tries another default: the call becomes
``NPG(policy, env_id, seed=s, delta=0.05)``, everything else unchanged.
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


def one_seed(
    policy: str, env_id: str, seed: int, steps: int, out: Path, save_freq: int, npg_kwargs: dict[str, Any]
) -> dict[str, float]:
    run = out / f"{policy}_seed{seed}"
    model = train(policy, env_id, seed, steps, run, save_freq, npg_kwargs)
    return {"policy": policy, "seed": seed, **getup(model, env_id)}


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--policy", nargs="+", default=["RFFPolicy"], choices=["RFFPolicy", "LinearPolicy"])
    parser.add_argument("--env", default="SimpleHopperDiverse-v0")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    parser.add_argument("--steps", type=int, default=2_000_000)
    parser.add_argument("--save-freq", type=int, default=500_000)
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1, help="trainings side by side")
    parser.add_argument("--min-up", type=float, default=0.9, help="goal: share of lying starts up within 2 s")
    parser.add_argument("--min-speed", type=float, default=1.2, help="goal: speed from standing (m/s)")
    parser.add_argument("--min-ratio", type=float, default=0.8, help="goal: speed once up / speed from standing")
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument(
        "--npg-kwargs", nargs="+", action=StoreDict, default={}, help="candidate defaults as k:v (rl-zoo syntax)"
    )
    args = parser.parse_args(argv)
    if args.steps < 1 or args.save_freq < 1 or args.workers < 1:
        parser.error("--steps, --save-freq and --workers must be positive")
    jobs = [(policy, seed) for policy in args.policy for seed in args.seeds]
    with ProcessPoolExecutor(args.workers) as pool:
        futures = [
            pool.submit(one_seed, policy, args.env, seed, args.steps, args.out, args.save_freq, args.npg_kwargs)
            for policy, seed in jobs
        ]
        table = pd.DataFrame([future.result() for future in futures])
    table["meets"] = (
        (table["up_share"] >= args.min_up)
        & (table["speed_standing"] >= args.min_speed)
        & (table["ratio"] >= args.min_ratio)
    )
    table = table.sort_values(["policy", "speed_standing"])  # the worst seed first
    pd.set_option("display.width", 200)
    table.to_csv(args.out / "literal_call.csv", index=False)
    print(table[["policy", "seed", "up_share", "time_to_up", "speed_after_up", "speed_standing", "ratio", "meets"]])
    for policy, rows in table.groupby("policy"):
        print(
            f"{policy}: {int(rows['meets'].sum())} / {len(rows)} seeds meet the goal; worst speed from standing "
            f"{rows['speed_standing'].min():.2f} m/s, median {rows['speed_standing'].median():.2f} m/s"
        )


if __name__ == "__main__":
    main()
