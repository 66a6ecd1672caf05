"""
The reports' figures: learning curves (mean and spread over seeds), Figure 5's distance under perturbations and
the race's mean-action return at each checkpoint.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from sb3_npg.experiments.grid import Experiment
from simplepol_envs.extras import missing_extra

try:
    import pandas as pd
    from matplotlib.figure import Figure
except ImportError as error:
    raise missing_extra((error.name or "matplotlib").partition(".")[0], "plots", "the experiments' plots") from error

#: Figure 5's x axis labels by perturbation kind.
ROBUSTNESS_XLABELS = {"turn": "heading change (rad)", "push": "push force (N) for 0.5 s"}


def _mean_curve(group: pd.DataFrame, x: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean and std over seeds, each seed's curve interpolated on the first seed's x values (up to the shortest)."""
    per_seed = [table.sort_values(x) for _, table in group.groupby("seed")]
    end = min(table[x].iloc[-1] for table in per_seed)
    grid = per_seed[0][x].to_numpy()
    grid = grid[grid <= end]
    values = np.array([np.interp(grid, table[x].to_numpy(), table["return"].to_numpy()) for table in per_seed])
    return grid, values.mean(axis=0), values.std(axis=0)


def _label_panel(axis: Any, env: str, xlabel: str, ylabel: str, threshold: float | None) -> None:
    """Title, axis labels, grid and legend of one env's panel; the paper's threshold as a dashed line if given."""
    if threshold is not None:
        axis.axhline(threshold, color="gray", linestyle="--", linewidth=1, label="paper threshold")
    axis.set_title(env)
    axis.set_xlabel(xlabel)
    axis.set_ylabel(ylabel)
    axis.grid(alpha=0.3)
    axis.legend(fontsize=7)


def _finish(figure: Figure, axes: np.ndarray, used: int) -> Figure:
    """Hide the panels after the first ``used`` and tighten the layout."""
    for axis in list(axes.flat)[used:]:
        axis.set_visible(False)
    figure.tight_layout()
    return figure


def plot_curves(
    table: pd.DataFrame,
    experiment: Experiment,
    x: str = "step",
    thresholds: dict[str, float] | None = None,
) -> Figure:
    """
    Learning curves, one panel per env, one line per variant (mean over seeds, +-1 std band).

    :param table: output of :func:`sb3_npg.experiments.results.curves`
    :param experiment: the experiment (panel order, labels)
    :param x: ``"step"`` or ``"episodes"``
    :param thresholds: env -> return drawn as a dashed line
    :return: the figure
    """
    envs = [env for env in experiment.envs if env in set(table["env"])] or list(experiment.envs[:1])
    columns = min(3, len(envs))
    rows = math.ceil(len(envs) / columns)
    figure = Figure(figsize=(4.5 * columns, 3.4 * rows))
    axes = figure.subplots(rows, columns, squeeze=False)
    labels = {variant.name: variant.display for variant in experiment.variants}
    for axis, env in zip(axes.flat, envs, strict=False):
        for variant in experiment.variants:
            group = table[(table["env"] == env) & (table["variant"] == variant.name)].dropna(subset=[x])
            if group.empty:
                continue
            grid, mean, std = _mean_curve(group, x)
            seeds = group["seed"].nunique()
            label = f"{labels[variant.name]} ({seeds} seed{'s' * (seeds > 1)})"
            axis.plot(grid, mean, marker="o" if len(grid) <= 20 else None, markersize=3, label=label)
            axis.fill_between(grid, mean - std, mean + std, alpha=0.2)
        threshold = thresholds.get(env) if thresholds else None
        xlabel = "timesteps" if x == "step" else "episodes"
        _label_panel(axis, env, xlabel, "training return (sampled actions)", threshold)
    return _finish(figure, axes, len(envs))


def plot_robustness(summary: pd.DataFrame) -> Figure:
    """
    Figure 5: distance travelled against the perturbation, one panel per task and policy, one line per training
    configuration (mean over seeds and episodes, +-1 std band); drawn by
    :func:`simplepol_envs.robustness.plot_robustness`.

    :param summary: the summary of :func:`sb3_npg.experiments.tables.robustness`
    :return: the figure
    """
    from simplepol_envs.robustness import plot_robustness as plot_distance

    return plot_distance(
        summary,
        xlabel=ROBUSTNESS_XLABELS,
        panels=("task", "policy"),
        lines="configuration",
        panel_size=(4.5, 3.4),
        legend_fontsize=7,
    )


def plot_race(rows: pd.DataFrame, summary: pd.DataFrame) -> Figure:
    """
    The race: the mean-action return at each checkpoint against the steps, one panel per env, one line per seed
    (a color per variant), the threshold as a dashed line.

    :param rows: the rows of :func:`sb3_npg.experiments.tables.race` (``race.csv`` of every run)
    :param summary: its summary (the thresholds)
    :return: the figure
    """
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
            axis.plot(curve["steps"], curve["return_mean"], color=color, marker="o", markersize=3, label=label)
        threshold = summary.loc[summary["env"] == env, "threshold"]
        _label_panel(
            axis,
            env,
            "timesteps",
            "mean-action return at a checkpoint",
            float(threshold.iloc[0]) if len(threshold) else None,
        )
    return _finish(figure, axes, len(envs))
