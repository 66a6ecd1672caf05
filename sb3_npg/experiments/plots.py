"""
The main report's figure: learning curves (mean and spread over seeds). The evaluations' figures are theirs
(:mod:`~sb3_npg.experiments.evaluations`, :mod:`~sb3_npg.experiments.race`).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from sb3_npg.experiments.formats import finish_figure, label_panel
from sb3_npg.experiments.grid import Experiment
from simplepol_envs.extras import missing_extra

try:
    from matplotlib.figure import Figure
except ImportError as error:
    raise missing_extra("matplotlib", "plots", "the experiments' plots") from error

if TYPE_CHECKING:
    import pandas as pd


def _mean_curve(group: pd.DataFrame, x: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean and std over seeds, each seed's curve interpolated on the first seed's x values (up to the shortest)."""
    per_seed = [table.sort_values(x) for _, table in group.groupby("seed")]
    end = min(table[x].iloc[-1] for table in per_seed)
    grid = per_seed[0][x].to_numpy()
    grid = grid[grid <= end]
    values = np.array([np.interp(grid, table[x].to_numpy(), table["return"].to_numpy()) for table in per_seed])
    return grid, values.mean(axis=0), values.std(axis=0)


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
        label_panel(axis, env, xlabel, "training return (sampled actions)", threshold)
    return finish_figure(figure, axes, len(envs))
