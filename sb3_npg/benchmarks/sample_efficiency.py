"""
The sample-efficiency race: env steps, episodes and wall-clock until the mean-action policy first reaches a return
threshold, for NPG (linear, RFF) and sb3-contrib TRPO, each with its shipped ``zoo_configs/`` entry, side by side.

Protocol (the same for every algorithm): after every ``--chunk`` training steps the deterministic (mean-action)
policy is evaluated for 5 episodes on an env with the training run's observation normalization; the first evaluation
whose mean return reaches the threshold marks the run's figures. The run then goes on for ``--after`` more steps to
measure stability (the worst later evaluation, as a fraction of the threshold). Wall-clock is the training's own
(``train_s``, its process's CPU time: one thread, so a quiet core's wall-clock; other programs' time is left out,
though sharing the cores still slows its steps): the evaluations are the race's measurement, not part of either
algorithm, and they cost the same per step for both (SB3 ``predict``, one PyTorch call per step), so counting them
would hide the per-step cost of training that differs. The seconds of the evaluations are kept too (``eval_s``). The
clock and its evaluations are the runner's (:mod:`sb3_npg.experiments.clock`): ``python -m sb3_npg.experiments run
peers`` races NPG against ARS, TRPO, PPO and SAC on a budget of training seconds, resumable and in its report. The
same steps and episodes figures, measured after training from the checkpoints, resumable and in the report, come
from the runner's race evaluation (``python -m sb3_npg.experiments run table1 --steps 1000000 --save-freq 50000
--only 'rff__HalfCheetah-v5__*'``); this script is for the training wall-clock, side by side. Hyperparameters are
read and preprocessed by rl_zoo3's own ``ExperimentManager`` from the config file, so a race entry trains exactly
what ``sb3-npg-zoo train --algo A --env E -conf zoo_configs/F.yml`` trains. Runs go ``--parallel-runs`` at a time in
separate processes, one torch thread each.

    sb3-npg bench sample_efficiency --env Hopper-v5 --threshold 3120 --seeds 0 1 2 \\
        --entries npg_linear npg_rff trpo --steps 1000000 --out results/race/Hopper-v5

Prints, per entry, the median over seeds of steps, episodes and seconds to the threshold and their ratio to the
``--baseline`` entry (default ``trpo``); writes ``race.csv`` (one row per run), ``race.md`` (the table),
``curves.csv`` and ``curves.png`` (the evaluation curves) under ``--out``. An entry is ``CONFIG`` or
``CONFIG:key=value,key=value`` (zoo hyperparameter overrides, values read as Python literals), where ``CONFIG`` names
``zoo_configs/CONFIG.yml`` and the algorithm is the part before the first underscore (``npg_rff`` -> ``npg``).
"""

import os

# One BLAS/OpenMP thread per run, set before NumPy loads (the spawned workers inherit it): the runs go side by side
# on the cores, and a second thread per run only oversubscribes them.
for _variable in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_variable, "1")

import argparse  # noqa: E402
import ast  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import multiprocessing  # noqa: E402
import statistics  # noqa: E402
from collections.abc import Sequence  # noqa: E402
from concurrent.futures import ProcessPoolExecutor  # noqa: E402
from pathlib import Path  # noqa: E402
from tempfile import TemporaryDirectory  # noqa: E402
from typing import Any  # noqa: E402

import torch as th  # noqa: E402
from stable_baselines3.common.vec_env import VecEnv  # noqa: E402

from sb3_npg.configs import config_file  # noqa: E402
from sb3_npg.experiments.clock import ClockCallback  # noqa: E402
from simplepol_envs.vocabulary import (  # noqa: E402
    add_deprecated_alias,
    finite_float,
    non_negative_int,
    positive_int,
    vocabulary,
)


class ThresholdCallback(ClockCallback):
    """
    The runner's training clock (:class:`~sb3_npg.experiments.clock.ClockCallback`: the mean action evaluated every
    ``chunk`` steps, the clock paused meanwhile, the training episodes counted) that notes when the threshold is
    first reached and stops ``after`` steps later.

    :param eval_env: evaluation env (its normalization statistics are synced from the training env)
    :param threshold: return to reach
    :param chunk: env steps between evaluations
    :param after: env steps to go on training after the threshold is reached
    :param label: printed before each evaluation's line
    :param n_eval_episodes: evaluation episodes
    """

    def __init__(
        self, eval_env: VecEnv, threshold: float, chunk: int, after: int, label: str, n_eval_episodes: int = 5
    ) -> None:
        super().__init__(eval_env=eval_env, eval_steps=chunk, n_eval_episodes=n_eval_episodes, label=label)
        self.threshold, self.after = threshold, after
        self.reached: dict[str, float] | None = None

    def _on_evaluation(self, row: dict[str, float]) -> bool:
        if self.reached is None and row["return_mean"] >= self.threshold:
            self.reached = row
        return self.reached is None or self.num_timesteps < self.reached["steps"] + self.after


def parse_entry(entry: str) -> tuple[str, str, dict[str, Any]]:
    """
    :param entry: ``CONFIG`` or ``CONFIG:key=value,...``
    :return: the algorithm, the config file name and the hyperparameter overrides
    """
    config, _, overrides = entry.partition(":")
    try:
        config_file(f"{config}.yml")
    except ValueError as error:
        raise SystemExit(f"entry {entry!r}: {error}") from None
    hyperparameters = {}
    for item in filter(None, overrides.split(",")):
        key, sep, value = item.partition("=")
        if not sep:
            raise SystemExit(f"entry {entry!r}: override {item!r} is not key=value")
        hyperparameters[key] = ast.literal_eval(value)
    return config.split("_")[0], config, hyperparameters


def run_one(entry: str, env_id: str, seed: int, options: dict[str, Any]) -> dict[str, Any]:
    """
    Train one race entry from its zoo config until the threshold (plus ``after`` steps) or ``max_steps``.

    :return: the run's row: figures at the threshold (None when not reached) and the evaluation history
    """
    th.set_num_threads(1)
    from sb3_npg.zoo_patches import ExperimentManager  # registers npg and the Simple*-v0 tasks in this process

    algo, config, overrides = parse_entry(entry)
    with TemporaryDirectory() as log_folder:
        manager = ExperimentManager(
            argparse.Namespace(),
            algo,
            env_id,
            log_folder,
            n_timesteps=options["max_steps"],
            eval_freq=-1,
            hyperparams=overrides,
            seed=seed,
            verbose=0,
            device="cpu",
            config=str(config_file(f"{config}.yml")),
        )
        model, _ = manager.setup_experiment()
        eval_env = manager.create_envs(1, eval_env=True)
        callback = ThresholdCallback(
            eval_env, options["threshold"], options["chunk"], options["after"], label=f"{entry} seed={seed}"
        )
        model.learn(options["max_steps"], callback=callback)
    history = callback.history
    reached = callback.reached
    later = [point["return_mean"] for point in history if reached is not None and point["steps"] > reached["steps"]]
    return {
        "entry": entry,
        "env": env_id,
        "seed": seed,
        "reached": reached,
        "worst_after": min(later) / options["threshold"] if later else None,
        "final_return": history[-1]["return_mean"] if history else None,
        "history": history,
    }


def median_or_none(values: list[float | None]) -> float | None:
    """:return: the median over seeds, a run that never reached the threshold counting as infinitely slow."""
    middle = statistics.median([math.inf if value is None else value for value in values])
    return None if math.isinf(middle) else middle


def summarize(rows: list[dict[str, Any]], baseline: str) -> list[dict[str, Any]]:
    """:return: per entry, the median figures to the threshold and their ratio to the baseline entry's."""
    summary = []
    for entry in dict.fromkeys(row["entry"] for row in rows):
        runs = [row for row in rows if row["entry"] == entry]
        medians = {
            key: median_or_none([row["reached"][key] if row["reached"] else None for row in runs])
            for key in ("steps", "episodes", "train_s")
        }
        drops = [row["worst_after"] for row in runs if row["worst_after"] is not None]
        # The worst seed: the slowest to the threshold, a seed that never reached it the worst of all.
        worst = max(runs, key=lambda row: math.inf if row["reached"] is None else row["reached"]["steps"])
        summary.append(
            {
                "entry": entry,
                "reached": f"{sum(row['reached'] is not None for row in runs)}/{len(runs)}",
                "worst_seed": worst["seed"],
                "worst_steps": None if worst["reached"] is None else worst["reached"]["steps"],
                **medians,
                "worst_after": min(drops) if drops else None,
            }
        )
    base = next((item for item in summary if item["entry"] == baseline), None)
    for item in summary:
        for key in ("steps", "train_s"):
            ratio = None
            if base is not None and item[key] is not None and base[key]:
                ratio = item[key] / base[key]
            item[f"{key}_ratio"] = ratio
    return summary


def format_table(summary: list[dict[str, Any]], env_id: str, threshold: float, baseline: str) -> str:
    """:return: the summary as a markdown table."""

    def show(value: float | None, pattern: str, missing: str = "not reached") -> str:
        return missing if value is None else pattern.format(value)

    lines = [
        f"{env_id}, threshold {threshold:g}: seeds reaching / seeds run, the worst seed, then medians over seeds; "
        f"ratios to `{baseline}`",
        "",
        "| entry | reached | worst seed: steps | steps | episodes | training wall-clock (s) | steps ratio "
        "| wall-clock ratio | worst later eval |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for item in summary:
        lines.append(
            f"| `{item['entry']}` | {item['reached']} | "
            f"seed {item['worst_seed']}: {show(item['worst_steps'], '{:.0f}')} | {show(item['steps'], '{:.0f}')} | "
            f"{show(item['episodes'], '{:.0f}')} | {show(item['train_s'], '{:.0f}')} | "
            f"{show(item['steps_ratio'], '{:.2f}')} | {show(item['train_s_ratio'], '{:.2f}')} | "
            f"{show(item['worst_after'], '{:.0%} of threshold', 'n/a')} |"
        )
    return "\n".join(lines) + "\n"


def write_outputs(rows: list[dict[str, Any]], out: Path, table: str, threshold: float) -> None:
    """Write race.csv, race.md, runs.json, curves.csv and curves.png under ``out``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import pandas as pd

    out.mkdir(parents=True, exist_ok=True)
    (out / "race.md").write_text(table)
    (out / "runs.json").write_text(json.dumps(rows, indent=1))
    flat = [
        {
            "entry": row["entry"],
            "seed": row["seed"],
            **{f"{k}_to_threshold": v for k, v in (row["reached"] or {}).items()},
        }
        | {"worst_after": row["worst_after"], "final_return": row["final_return"]}
        for row in rows
    ]
    pd.DataFrame(flat).to_csv(out / "race.csv", index=False)
    curves = pd.DataFrame(
        [{"entry": row["entry"], "seed": row["seed"], **point} for row in rows for point in row["history"]]
    )
    curves.to_csv(out / "curves.csv", index=False)
    figure, axes = plt.subplots(1, 2, figsize=(11, 4))
    for (entry, seed), points in curves.groupby(["entry", "seed"]):
        color = f"C{list(dict.fromkeys(curves['entry'])).index(entry)}"
        for axis, x in zip(axes, ("steps", "train_s"), strict=True):
            axis.plot(
                points[x],
                points["return_mean"],
                color=color,
                alpha=0.8,
                label=entry if seed == curves["seed"].min() else None,
            )
    for axis, x in zip(axes, ("env steps", "training wall-clock (s)"), strict=True):
        axis.axhline(threshold, color="grey", linestyle="--", linewidth=1)
        axis.set_xlabel(x)
        axis.set_ylabel("mean-action return (5 episodes)")
    axes[0].legend()
    figure.tight_layout()
    figure.savefig(out / "curves.png", dpi=100)
    plt.close(figure)


def build_parser() -> argparse.ArgumentParser:
    """:return: the parser of ``sb3-npg bench sample_efficiency``"""
    common = vocabulary(
        env={"default": "Hopper-v5"},
        seeds={"default": [0, 1, 2]},
        steps={"default": 1_000_000, "help": "env steps to train at most"},
        parallel_runs={"default": 2, "help": "runs at a time, one process and one thread each"},
        out={"default": None, "help": "folder for race.md/csv and curves.png"},
    )
    parser = argparse.ArgumentParser(
        prog="sb3-npg bench sample_efficiency",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
        parents=[common],
    )
    parser.add_argument("--threshold", type=finite_float, default=3120.0)
    parser.add_argument("--entries", nargs="+", default=["npg_linear", "npg_rff", "trpo"])
    parser.add_argument("--baseline", default="trpo", help="the entry that ratios are taken against")
    parser.add_argument("--chunk", type=positive_int, default=25_000, help="env steps between evaluations")
    parser.add_argument("--after", type=non_negative_int, default=100_000, help="env steps trained after the threshold")
    add_deprecated_alias(parser, "--max-steps", "--steps", type=positive_int)
    add_deprecated_alias(parser, "--workers", "--parallel-runs", type=positive_int)
    return parser


def main(argv: Sequence[str] | None = None) -> None:
    """
    Run the benchmark.

    :param argv: its flags (``None``: ``sys.argv[1:]``)
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    for entry in args.entries:
        try:
            parse_entry(entry)
        except (ValueError, SyntaxError) as error:
            parser.error(f"argument --entries: {entry!r}: {error}")
    options = {"threshold": args.threshold, "max_steps": args.steps, "chunk": args.chunk, "after": args.after}
    # Interleave entries so that the runs side by side on the cores are of different algorithms.
    jobs = [(entry, seed) for seed in args.seeds for entry in args.entries]
    with ProcessPoolExecutor(args.parallel_runs, mp_context=multiprocessing.get_context("spawn")) as pool:
        futures = [pool.submit(run_one, entry, args.env, seed, options) for entry, seed in jobs]
        rows = []
        for future in futures:
            row = future.result()
            rows.append(row)
            reached = row["reached"]
            status = (
                f"reached after {reached['steps']} steps, {reached['episodes']} episodes, "
                f"{reached['train_s']:.0f} s of training"
                if reached
                else f"not reached in {args.steps} steps (final {row['final_return']:.0f})"
            )
            print(f"RESULT {args.env} {row['entry']} seed={row['seed']}: {status}", flush=True)
    table = format_table(summarize(rows, args.baseline), args.env, args.threshold, args.baseline)
    print(table)
    if args.out is not None:
        write_outputs(rows, Path(args.out), table, args.threshold)


if __name__ == "__main__":
    main()
