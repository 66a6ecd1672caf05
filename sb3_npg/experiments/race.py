"""
The race to a return threshold, measured after training: the mean-action return of every checkpoint of a run (the
zoo's ``--save-freq`` checkpoints, each with its own VecNormalize statistics, frozen) and of its final model, on the
same seeded starts, as ``race.csv``; and the figures of reaching the threshold of the run's env
(:data:`sb3_npg.experiments.paper.THRESHOLDS`): steps and training episodes to the first checkpoint that reaches it,
the best return over the checkpoints (Tianshou's benchmark metric: the maximum over training of the average test
return), the final return and the worst later return.

Any algorithm the runner trains gets the same measurement, after training and so resumable: the curve has one point
per checkpoint, so ``run --save-freq 50000`` gives a point every 50k steps. A checkpoint named ``N`` steps is the
policy that collected the rollout ending at step ``N`` (SB3 writes it before the update on that rollout), the
final model at ``N`` is the one after it: both are rows.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from sb3_npg.experiments import paper
from sb3_npg.experiments.context import EVAL_SEED, Context, Run, frozen_env
from sb3_npg.experiments.formats import finish_figure, label_panel, markdown_table, number
from sb3_npg.experiments.layout import (
    RACE_FILE,
    model_damage,
    model_path,
    monitor_episodes,
    training_checkpoints,
    vecnormalize_path,
)
from sb3_npg.experiments.spec import algorithm_class

if TYPE_CHECKING:
    import pandas as pd
    from matplotlib.figure import Figure

#: ``race.csv``'s columns: ``model`` is the evaluated file, relative to the run folder.
RACE_COLUMNS = ("steps", "episodes", "return_mean", "return_std", "model")


class NoCheckpoints(UserWarning):
    """A run without checkpoints: its race has the final model's point only."""


def _points(context: Context) -> list[tuple[int, Path, Path | None]]:
    """The checkpoints that can be evaluated (each with its statistics), then the final model."""
    spec, run_dir = context.spec, context.run_dir
    points: list[tuple[int, Path, Path | None]] = []
    found = training_checkpoints(run_dir, spec)
    for steps, path, statistics in found:
        damage = model_damage(path)
        if damage is not None:  # cut short by an interrupted training: the curve goes on without it
            warnings.warn(f"{path} is {damage}: left out of the race", stacklevel=3)
        elif not context.normalized:
            points.append((steps, path, None))
        elif statistics.is_file():
            points.append((steps, path, statistics))
        else:  # evaluating it with other statistics would measure another policy
            warnings.warn(f"{path} has no {statistics.name} beside it: left out of the race", stacklevel=3)
    if not found:
        warnings.warn(
            f"{run_dir} has no checkpoints (rl_model_<N>_steps.zip; the runner's --save-freq writes them): its race "
            "has the final model's point only",
            NoCheckpoints,
            stacklevel=3,
        )
    points.append((int(context.model.num_timesteps), model_path(run_dir, spec), vecnormalize_path(run_dir, spec)))
    return points


def race_curve(context: Context) -> pd.DataFrame:
    """
    The mean-action return of each checkpoint of the run, in step order, and of its final model, over
    ``spec.eval_episodes`` episodes on the run's env seeded with ``EVAL_SEED + spec.seed`` (the same starts for
    every point), each with its own VecNormalize statistics frozen.

    :param context: the trained run
    :return: the rows of ``race.csv`` (:data:`RACE_COLUMNS`); ``episodes``: training episodes finished by then,
        counted from the run's Monitor files (NaN without them)
    """
    import pandas as pd
    from stable_baselines3.common.evaluation import evaluate_policy

    spec = context.spec
    algorithm = algorithm_class(spec.algo)
    points = _points(context)
    rows = []
    for index, (steps, path, statistics) in enumerate(points):
        final = index == len(points) - 1
        model = context.model if final else algorithm.load(str(path), device="cpu")
        env = context.make_env(spec.env_id) if final else frozen_env(spec.env_id, statistics, context.env_kwargs)
        env.seed(EVAL_SEED + spec.seed)
        returns, _ = evaluate_policy(
            model, env, n_eval_episodes=spec.eval_episodes, deterministic=True, return_episode_rewards=True
        )
        env.close()
        relative = path.relative_to(context.run_dir) if path.is_relative_to(context.run_dir) else path
        rows.append((steps, float(np.mean(returns)), float(np.std(returns)), str(relative)))
    counted = monitor_episodes(context.run_dir, spec, np.array([row[0] for row in rows]))
    episodes = np.full(len(rows), np.nan) if counted is None else counted
    return pd.DataFrame(
        [(steps, count, *rest) for (steps, *rest), count in zip(rows, episodes, strict=True)],
        columns=list(RACE_COLUMNS),
    )


def _integer(value: float) -> int | None:
    return None if value is None or math.isnan(value) else int(value)


def first_reaching(curve: pd.DataFrame, threshold: float) -> int | None:
    """
    :param curve: evaluations in step order, with a ``return_mean`` column
    :param threshold: the return to reach
    :return: the position of the first row whose ``return_mean`` is at least ``threshold``, ``None`` when none is
    """
    reached = np.flatnonzero(curve["return_mean"].to_numpy(dtype=float) >= threshold)
    return int(reached[0]) if len(reached) else None


def race_figures(curve: pd.DataFrame, threshold: float) -> dict[str, Any]:
    """
    :param curve: rows of ``race.csv``, in step order
    :param threshold: the return to reach
    :return: ``steps_to_threshold`` and ``episodes_to_threshold`` (the first row whose ``return_mean`` is at least
        ``threshold``; ``None`` when none is, or for the episodes without Monitor files), ``best_return`` (the
        maximum ``return_mean``), ``final_return`` (the last row's), ``worst_after`` (the lowest ``return_mean``
        of the rows after the first that reached it, divided by ``threshold``; ``None`` when none) and
        ``checkpoints`` (the rows)
    """
    returns = curve["return_mean"].to_numpy(dtype=float)
    first = first_reaching(curve, threshold)
    later = returns[first + 1 :] if first is not None else np.zeros(0)
    return {
        "steps_to_threshold": None if first is None else int(curve["steps"].iloc[first]),
        "episodes_to_threshold": None if first is None else _integer(float(curve["episodes"].iloc[first])),
        "best_return": float(returns.max()),
        "final_return": float(returns[-1]),
        "worst_after": float(later.min() / threshold) if len(later) else None,
        "checkpoints": len(returns),
    }


def evaluate_race(context: Context) -> dict[str, Any]:
    """
    :func:`race_curve` into ``race.csv`` in the run folder, and its :func:`race_figures` for the threshold of the
    run's env.

    :param context: the trained run
    :return: ``{"race": {"threshold": ..., **figures}}``
    """
    threshold = float(paper.THRESHOLDS[context.spec.env_id])
    curve = race_curve(context)
    curve.to_csv(context.run_dir / RACE_FILE, index=False)
    return {"race": {"threshold": threshold, **race_figures(curve, threshold)}}


def race_applies(env_id: str) -> bool:
    """:return: whether runs on ``env_id`` get the race: the six stock tasks, those with a paper's threshold"""
    return env_id in paper.THRESHOLDS


def race_marker(entries: dict[str, Any]) -> dict[str, Any]:
    """:return: the entries of the run's marker ``run.json``: the steps to the threshold and the best return"""
    return {key: entries["race"][key] for key in ("steps_to_threshold", "best_return")}


#: The columns of :func:`race_table`'s summary.
RACE_SUMMARY = (
    "env",
    "variant",
    "threshold",
    "seeds",
    "reached",
    "worst_seed",
    "worst_steps",
    "worst_final",
    "steps",
    "episodes",
    "best_worst",
    "best_median",
    "worst_after",
)


def _median(values: Sequence[float | None]) -> float:
    finite = [value for value in values if value is not None and not math.isnan(value)]
    return float(np.median(finite)) if finite else math.nan


def race_table(runs: Sequence[Run]) -> tuple[pd.DataFrame, pd.DataFrame]:
    """
    :param runs: finished runs
    :return: ``(rows, summary)``: every row of the runs' ``race.csv`` (``env``, ``variant``, ``seed`` and
        ``threshold`` columns added), and per env and variant (:data:`RACE_SUMMARY`): ``seeds``, ``reached`` (the
        seeds that reached the threshold), the worst seed (``worst_seed``: the slowest to it, one that never reached
        it slower still, the lower final return first; its ``worst_steps``, NaN when it did not reach it, and
        ``worst_final``, its final return), the medians over the seeds that reached it of the ``steps`` and
        ``episodes`` to it, ``best_worst`` and ``best_median`` over the seeds' best returns and ``worst_after``,
        the lowest return after reaching it over the seeds, a fraction of the threshold (NaN: none)
    """
    import pandas as pd

    tables = []
    for run in runs:
        if "race" not in run.spec.evaluations:
            continue
        threshold = float(paper.THRESHOLDS[run.spec.env_id])
        rows = pd.read_csv(run.folder / RACE_FILE)
        tables.append(
            rows.assign(env=run.spec.env_id, variant=run.spec.variant, seed=run.spec.seed, threshold=threshold)
        )
    if not tables:
        return pd.DataFrame(), pd.DataFrame(columns=list(RACE_SUMMARY))
    rows = pd.concat(tables, ignore_index=True)
    rows = rows[
        ["env", "variant", "seed", *(column for column in rows.columns if column not in ("env", "variant", "seed"))]
    ]
    summary = []
    for (env, variant), group in rows.groupby(["env", "variant"], sort=False):
        threshold = float(group["threshold"].iloc[0])
        seeds = {seed: race_figures(curve, threshold) for seed, curve in group.groupby("seed", sort=True)}
        worst_seed, worst = max(
            seeds.items(),
            key=lambda item: (
                math.inf if item[1]["steps_to_threshold"] is None else item[1]["steps_to_threshold"],
                -item[1]["final_return"],
            ),
        )
        reached = [figures for figures in seeds.values() if figures["steps_to_threshold"] is not None]
        drops = [figures["worst_after"] for figures in seeds.values() if figures["worst_after"] is not None]
        best = [figures["best_return"] for figures in seeds.values()]
        summary.append(
            {
                "env": env,
                "variant": variant,
                "threshold": threshold,
                "seeds": len(seeds),
                "reached": len(reached),
                "worst_seed": int(worst_seed),
                "worst_steps": math.nan if worst["steps_to_threshold"] is None else worst["steps_to_threshold"],
                "worst_final": worst["final_return"],
                "steps": _median([figures["steps_to_threshold"] for figures in reached]),
                "episodes": _median([figures["episodes_to_threshold"] for figures in reached]),
                "best_worst": min(best),
                "best_median": float(np.median(best)),
                "worst_after": min(drops) if drops else math.nan,
            }
        )
    return rows, pd.DataFrame(summary, columns=list(RACE_SUMMARY))


def race_markdown(summary: pd.DataFrame) -> str:
    """
    :param summary: the summary of :func:`race_table`
    :return: a row per env and variant: the threshold, seeds reaching it / seeds run, the worst seed's steps to it
        (``not reached (final X)``), the medians over the seeds that reached it, the best return (worst seed /
        median) and the worst later return as % of the threshold
    """
    import pandas as pd

    rows = []
    for row in summary.itertuples(index=False):
        if math.isnan(row.worst_steps):
            worst = f"seed {row.worst_seed}: not reached (final {row.worst_final:.0f})"
        else:
            worst = f"seed {row.worst_seed}: {row.worst_steps:.0f}"
        rows.append(
            {
                "env": row.env,
                "variant": row.variant,
                "threshold": number(row.threshold),
                "reached": f"{row.reached}/{row.seeds}",
                "worst seed: steps": worst,
                "steps (median)": number(row.steps) or "n/a",
                "episodes (median)": number(row.episodes) or "n/a",
                "best return (worst / median)": f"{row.best_worst:.0f} / {row.best_median:.0f}",
                "worst later": "n/a" if math.isnan(row.worst_after) else f"{row.worst_after:.0%}",
            }
        )
    columns = ["env", "variant", "threshold", "reached", "worst seed: steps", "steps (median)", "episodes (median)"]
    return markdown_table(pd.DataFrame(rows, columns=[*columns, "best return (worst / median)", "worst later"]))


def plot_race(rows: pd.DataFrame, summary: pd.DataFrame) -> Figure:
    """
    The race: the mean-action return at each checkpoint against the steps, one panel per env, one line per seed
    (a color per variant), the threshold as a dashed line.

    :param rows: the rows of :func:`race_table` (``race.csv`` of every run)
    :param summary: its summary (the thresholds)
    :return: the figure
    """
    thresholds = dict(zip(summary["env"], summary["threshold"], strict=True)) if len(summary) else {}
    return plot_curves(rows, "steps", "timesteps", "mean-action return at a checkpoint", thresholds)


def plot_curves(
    rows: pd.DataFrame, x: str, x_label: str, y_label: str, thresholds: dict[str, float], markersize: float = 3
) -> Figure:
    """
    Learning curves of a race: ``return_mean`` against column ``x``, one panel per env, one line per seed (a color
    per variant, one legend entry each), the env's threshold as a dashed line.

    :param rows: one row per point, with ``env``, ``variant``, ``seed``, ``x`` and ``return_mean``
    :param x: the column of the horizontal axis
    :param x_label: its label
    :param y_label: the vertical axis' label
    :param thresholds: env -> the threshold drawn (an env missing: none)
    :param markersize: the points' marker size
    :return: the figure
    """
    from matplotlib.figure import Figure

    envs = list(dict.fromkeys(rows["env"])) if len(rows) else []
    columns = max(1, min(3, len(envs)))
    panels = max(1, math.ceil(len(envs) / columns))
    figure = Figure(figsize=(4.5 * columns, 3.4 * panels))
    axes = figure.subplots(panels, columns, squeeze=False)
    variants = list(dict.fromkeys(rows["variant"])) if len(rows) else []
    for axis, env in zip(axes.flat, envs, strict=False):
        labelled = set()
        for (variant, _), curve in rows[rows["env"] == env].groupby(["variant", "seed"], sort=False):
            label = None if variant in labelled else variant  # one legend entry per variant, not per seed
            labelled.add(variant)
            color = f"C{variants.index(variant)}"
            axis.plot(curve[x], curve["return_mean"], color=color, marker="o", markersize=markersize, label=label)
        threshold = thresholds.get(env)
        label_panel(axis, env, x_label, y_label, None if threshold is None else float(threshold))
    return finish_figure(figure, axes, len(envs))
