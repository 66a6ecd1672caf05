"""
Reports from a results folder: learning curves, final returns and episodes-to-threshold read from each finished
run's TensorBoard events (tensorboard's ``EventAccumulator``), robustness from its ``robustness.csv``; markdown
and CSV tables beside the paper's numbers and PNG plots (mean and spread over seeds), in ``<out>/report/``.

What the numbers are:

- learning curve: ``rollout/ep_rew_mean`` (mean return of the last 100 training episodes, actions sampled) against
  ``time/total_timesteps``, and against the cumulative episode count (``time/episodes``, logged by NPG; for TRPO,
  which does not log it, counted from the run's Monitor files);
- Table 1 ``stoc`` / ``mean``: the final evaluation (``final/return_stoc``, ``final/return_mean``);
- Table 2: the episode count at the first iteration whose ``rollout/ep_rew_mean`` reaches the threshold; the
  100-episode window makes it later than a per-iteration mean would.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from sb3_npg.experiments import paper
from sb3_npg.experiments.evaluation import ROBUSTNESS_FILE, event_folder, training_parts
from sb3_npg.experiments.execution import MARKER_FILE, read_marker, run_state
from sb3_npg.experiments.grid import Experiment, RunSpec, get_experiment, hyperparameters, split_simple_id

RETURN_TAG = "rollout/ep_rew_mean"
EPISODES_TAG = "time/episodes"
FINAL_TAGS = ("final/return_stoc", "final/return_mean", "final/return_stoc_std", "final/return_mean_std")


@dataclass
class Run:
    """
    A finished run and its TensorBoard scalars.

    :param spec: the run
    :param folder: its folder
    :param scalars: tag -> table with columns ``step``, ``value``
    """

    spec: RunSpec
    folder: Path
    scalars: dict[str, pd.DataFrame]

    def final(self, tag: str) -> float:
        """
        :param tag: a scalar tag
        :return: its last value (NaN when not logged)
        """
        table = self.scalars.get(tag)
        return float(table["value"].iloc[-1]) if table is not None and len(table) else math.nan


def read_scalars(folder: str | Path) -> dict[str, pd.DataFrame]:
    """
    All scalars of a TensorBoard run folder (every event file in it).

    :param folder: the folder holding ``events.out.tfevents.*`` files
    :return: tag -> table with columns ``step``, ``value``, sorted by step (the last value of a repeated step)
    """
    from tensorboard.backend.event_processing.event_accumulator import SCALARS, EventAccumulator

    accumulator = EventAccumulator(str(folder), size_guidance={SCALARS: 0})
    accumulator.Reload()
    tables = {}
    for tag in accumulator.Tags()[SCALARS]:
        events = accumulator.Scalars(tag)
        table = pd.DataFrame({"step": [e.step for e in events], "value": [float(e.value) for e in events]})
        tables[tag] = table.drop_duplicates("step", keep="last").sort_values("step", ignore_index=True)
    return tables


def load_runs(out: str | Path, name: str) -> list[Run]:
    """
    The finished runs of an experiment (unfinished or damaged run folders are left out).

    :param out: the results folder
    :param name: the experiment
    :return: the runs, in grid order (env, variant, seed)
    """
    experiment = get_experiment(name)
    folder = Path(out) / experiment.runs_folder
    if not folder.is_dir():
        raise FileNotFoundError(f"No runs folder {folder}: run `python -m sb3_npg.experiments run {name}` first")
    runs = []
    for marker_file in sorted(folder.glob(f"*/{MARKER_FILE}")):
        try:
            spec = RunSpec.from_dict((read_marker(marker_file.parent) or {})["spec"])
        except (TypeError, ValueError, KeyError, AttributeError):
            warnings.warn(f"{marker_file} is damaged (not a run marker): its run is left out", stacklevel=2)
            continue
        if marker_file.parent.name != spec.run_id or run_state(spec, out) != "done":
            warnings.warn(f"{marker_file.parent} is not a finished, intact run: it is left out", stacklevel=2)
            continue
        runs.append(Run(spec, marker_file.parent, read_scalars(event_folder(marker_file.parent))))
    order = {(env, variant.name): i for i, (env, variant) in enumerate(_cells(experiment))}
    runs = [run for run in runs if (run.spec.env_id, run.spec.variant) in order]
    return sorted(runs, key=lambda run: (order[run.spec.env_id, run.spec.variant], run.spec.seed))


def _cells(experiment: Experiment) -> list[tuple[str, object]]:
    return [(env, variant) for env in experiment.envs for variant in experiment.variants]


def _monitor_episodes(run: Run, steps: np.ndarray) -> np.ndarray:
    """
    Episodes finished by each global step, from the Monitor files (envs step in lockstep). A run continued from
    a checkpoint has one zoo folder per part: a part's episodes count from the step it started from up to the
    step the next part started from (what a part did after that checkpoint was thrown away).
    """
    parts = training_parts(run.folder, run.spec)
    ends = []
    for index, (folder, start) in enumerate(parts):
        stop = parts[index + 1][1] if index + 1 < len(parts) else np.inf
        files = sorted(folder.glob("*.monitor.csv"))
        for path in files:
            part_ends = start + np.cumsum(pd.read_csv(path, skiprows=1)["l"].to_numpy()) * len(files)
            ends.append(part_ends[part_ends <= stop])
    ends_all = np.sort(np.concatenate(ends)) if ends else np.zeros(0)
    return np.searchsorted(ends_all, steps, side="right").astype(float)


def learning_curve(run: Run) -> pd.DataFrame:
    """
    :param run: a finished run
    :return: columns ``step``, ``episodes``, ``return`` (one row per training iteration)
    """
    returns = run.scalars.get(RETURN_TAG, pd.DataFrame({"step": [], "value": []}))
    curve = pd.DataFrame({"step": returns["step"].to_numpy(), "return": returns["value"].to_numpy()})
    if EPISODES_TAG in run.scalars:
        episodes = run.scalars[EPISODES_TAG].set_index("step")["value"]
        curve["episodes"] = episodes.reindex(curve["step"]).to_numpy()
    else:
        curve["episodes"] = _monitor_episodes(run, curve["step"].to_numpy())
    return curve[["step", "episodes", "return"]]


def curves(runs: Sequence[Run]) -> pd.DataFrame:
    """
    :param runs: finished runs
    :return: every run's :func:`learning_curve` with columns ``env``, ``variant``, ``seed`` added
    """
    tables = [
        learning_curve(run).assign(env=run.spec.env_id, variant=run.spec.variant, seed=run.spec.seed) for run in runs
    ]
    columns = ["env", "variant", "seed", "step", "episodes", "return"]
    return pd.concat(tables, ignore_index=True)[columns] if tables else pd.DataFrame(columns=columns)


def first_reach(curve: pd.DataFrame, threshold: float) -> tuple[float, float]:
    """
    :param curve: a :func:`learning_curve`
    :param threshold: the return to reach
    :return: ``(episodes, steps)`` at the first row whose return is at least ``threshold`` (NaN, NaN if none)
    """
    reached = curve[curve["return"] >= threshold]
    if reached.empty:
        return math.nan, math.nan
    return float(reached["episodes"].iloc[0]), float(reached["step"].iloc[0])


def _spread(values: Sequence[float]) -> tuple[float, float, int]:
    finite = [value for value in values if not math.isnan(value)]
    if not finite:
        return math.nan, math.nan, 0
    return float(np.mean(finite)), float(np.std(finite)), len(finite)


def final_returns(runs: Sequence[Run]) -> pd.DataFrame:
    """
    Final returns per env and variant over seeds: ``stoc`` and ``mean`` from the final evaluation, ``train`` the
    last training ``rollout/ep_rew_mean``.

    :param runs: finished runs
    :return: columns ``env``, ``variant``, ``metric``, ``mean``, ``std``, ``seeds``, ``values``
    """
    rows = []
    groups: dict[tuple[str, str], list[Run]] = {}
    for run in runs:
        groups.setdefault((run.spec.env_id, run.spec.variant), []).append(run)
    for (env, variant), group in groups.items():
        for metric, tag in (("stoc", "final/return_stoc"), ("mean", "final/return_mean"), ("train", RETURN_TAG)):
            values = [run.final(tag) for run in group]
            mean, std, count = _spread(values)
            rows.append(
                {"env": env, "variant": variant, "metric": metric, "mean": mean, "std": std, "seeds": count}
                | {"values": ";".join(f"{value:.6g}" for value in values), "steps": group[0].spec.n_timesteps}
            )
    return pd.DataFrame(rows, columns=["env", "variant", "metric", "mean", "std", "seeds", "values", "steps"])


def table1(runs: Sequence[Run]) -> pd.DataFrame:
    """
    :param runs: finished runs of ``table1``
    :return: :func:`final_returns` with the paper's value (``paper``) beside each stoc/mean row
    """
    table = final_returns(runs)
    table = table[table["metric"] != "train"].reset_index(drop=True)

    def reported(row: pd.Series) -> float:
        numbers = paper.TABLE1.get(row["env"], {})
        key = "trpo" if row["variant"] == "trpo" else f"{row['variant']}_{row['metric']}"
        return float(numbers.get(key, math.nan))

    table["paper"] = table.apply(reported, axis=1) if len(table) else []
    return table


def table2(runs: Sequence[Run]) -> pd.DataFrame:
    """
    :param runs: finished runs of ``table1``
    :return: per env and variant: ``threshold``, episodes and steps to reach it (mean over the seeds that did),
        ``reached`` (seeds that did), ``seeds``, ``values`` (per seed) and the paper's ``paper`` episodes
    """
    rows = []
    groups: dict[tuple[str, str], list[Run]] = {}
    for run in runs:
        groups.setdefault((run.spec.env_id, run.spec.variant), []).append(run)
    for (env, variant), group in groups.items():
        threshold = paper.THRESHOLDS.get(env, math.nan)
        reached = [first_reach(learning_curve(run), threshold) for run in group]
        episodes, episodes_std, count = _spread([value[0] for value in reached])
        steps, _, _ = _spread([value[1] for value in reached])
        reported = paper.TABLE2.get(env, {}).get(variant)
        rows.append(
            {
                "env": env,
                "variant": variant,
                "threshold": threshold,
                "episodes": episodes,
                "episodes_std": episodes_std,
                "steps": steps,
                "reached": count,
                "seeds": len(group),
                "values": ";".join(f"{value[0]:.6g}" for value in reached),
                "budget_steps": group[0].spec.n_timesteps,
                "paper": math.nan if reported is None else float(reported),
            }
        )
    return pd.DataFrame(rows)


def robustness(runs: Sequence[Run]) -> tuple[pd.DataFrame, pd.DataFrame]:
    """
    :param runs: finished runs of ``robustness``
    :return: ``(episodes, summary)``: every perturbed episode with ``task``, ``policy``, ``configuration``, ``seed``
        columns, and :func:`simplepol_envs.robustness.summarize` per task, policy and training configuration (the
        ``model`` column), over seeds and episodes
    """
    from simplepol_envs.robustness import summarize

    tables = []
    for run in runs:
        if run.spec.robustness_env is None:
            continue
        task, configuration = split_simple_id(run.spec.env_id)
        episodes = pd.read_csv(run.folder / ROBUSTNESS_FILE)
        episodes.insert(0, "model", configuration)
        tables.append(episodes.assign(task=task, policy=run.spec.variant, run_seed=run.spec.seed))
    if not tables:
        return pd.DataFrame(), pd.DataFrame()
    episodes = pd.concat(tables, ignore_index=True)
    summaries = [
        summarize(group.drop(columns=["task", "policy"])).assign(task=task, policy=policy)
        for (task, policy), group in episodes.groupby(["task", "policy"], sort=False)
    ]
    summary = pd.concat(summaries, ignore_index=True)
    summary = summary.rename(columns={"model": "configuration"})
    seeds = episodes.groupby(["task", "policy", "model"])["run_seed"].nunique().rename("seeds")
    summary = summary.join(seeds, on=["task", "policy", "configuration"])
    first = ["task", "policy", "configuration"]
    return episodes, summary[first + [column for column in summary.columns if column not in first]]


# -- plots ---------------------------------------------------------------------------------------------------------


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

    :param table: output of :func:`curves`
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
        if thresholds and env in thresholds:
            axis.axhline(thresholds[env], color="gray", linestyle="--", linewidth=1, label="paper threshold")
        axis.set_title(env)
        axis.set_xlabel("timesteps" if x == "step" else "episodes")
        axis.set_ylabel("training return (sampled actions)")
        axis.grid(alpha=0.3)
        axis.legend(fontsize=7)
    for axis in list(axes.flat)[len(envs) :]:
        axis.set_visible(False)
    figure.tight_layout()
    return figure


def plot_robustness(summary: pd.DataFrame) -> Figure:
    """
    Figure 5: distance travelled against the perturbation, one panel per task and policy, one line per training
    configuration (mean over seeds and episodes, +-1 std band).

    :param summary: the summary of :func:`robustness`
    :return: the figure
    """
    panels = list(summary.groupby(["task", "policy"], sort=False)) if len(summary) else []
    columns = max(1, min(3, len(panels)))
    rows = max(1, math.ceil(len(panels) / columns))
    figure = Figure(figsize=(4.5 * columns, 3.4 * rows))
    axes = figure.subplots(rows, columns, squeeze=False)
    for axis, ((task, policy), group) in zip(axes.flat, panels, strict=False):
        for configuration, lines in group.groupby("configuration", sort=False):
            lines = lines.sort_values("magnitude")
            mean, std = lines["distance_mean"].to_numpy(), lines["distance_std"].to_numpy()
            axis.plot(lines["magnitude"], mean, marker="o", label=str(configuration))
            axis.fill_between(lines["magnitude"], mean - std, mean + std, alpha=0.2)
        turn = group["perturbation"].iloc[0] == "turn"
        axis.set_xlabel("heading change (rad)" if turn else "push force (N) for 0.5 s")
        axis.set_ylabel("distance travelled (m)")
        axis.set_title(f"{task}, {policy}")
        axis.grid(alpha=0.3)
        axis.legend(fontsize=7)
    for axis in list(axes.flat)[len(panels) :]:
        axis.set_visible(False)
    figure.tight_layout()
    return figure


# -- markdown ------------------------------------------------------------------------------------------------------


def _number(value: float, digits: int = 0) -> str:
    return "" if value is None or (isinstance(value, float) and math.isnan(value)) else f"{value:.{digits}f}"


def markdown_table(table: pd.DataFrame) -> str:
    """
    :param table: any table (cells are formatted with ``str``)
    :return: a GitHub markdown table
    """
    header = "| " + " | ".join(str(column) for column in table.columns) + " |"
    rule = "|" + "|".join("---" for _ in table.columns) + "|"
    lines = ["| " + " | ".join(str(value) for value in row) + " |" for row in table.itertuples(index=False)]
    return "\n".join([header, rule, *lines])


def _with_spread(mean: float, std: float, count: int) -> str:
    if count == 0 or math.isnan(mean):
        return "n/a"
    return f"{mean:.0f} ± {std:.0f}" if count > 1 else f"{mean:.0f}"


def table1_markdown(table: pd.DataFrame, experiment: Experiment) -> str:
    """
    :param table: output of :func:`table1`
    :param experiment: the experiment (row and column order)
    :return: Table 1 as markdown, ours (mean ± std over seeds) beside the paper's
    """
    rows = []
    for env in experiment.envs:
        row = {"task": env}
        for variant in experiment.variants:
            for metric in ("stoc", "mean"):
                cell = table[(table["env"] == env) & (table["variant"] == variant.name) & (table["metric"] == metric)]
                ours = _with_spread(*cell[["mean", "std", "seeds"]].iloc[0]) if len(cell) else "not run"
                key = "trpo" if variant.name == "trpo" else f"{variant.name}_{metric}"
                row[f"{variant.name} {metric}"] = ours
                if variant.name != "trpo" or metric == "stoc":
                    row[f"{variant.name} {metric} (paper)"] = _number(paper.TABLE1.get(env, {}).get(key, math.nan))
        rows.append(row)
    return markdown_table(pd.DataFrame(rows))


def table2_markdown(table: pd.DataFrame, experiment: Experiment) -> str:
    """
    :param table: output of :func:`table2`
    :param experiment: the experiment (row and column order)
    :return: Table 2 as markdown, ours (mean over the seeds that reached the threshold, and how many did) beside
        the paper's
    """
    rows = []
    for env in experiment.envs:
        row = {"task": env, "threshold": _number(paper.THRESHOLDS.get(env, math.nan))}
        for variant in experiment.variants:
            cell = table[(table["env"] == env) & (table["variant"] == variant.name)]
            if cell.empty:
                ours = "not run"
            else:
                cell = cell.iloc[0]
                budget = f"not reached in {int(cell['budget_steps'])} steps"
                spread = _with_spread(cell["episodes"], cell["episodes_std"], int(cell["reached"]))
                ours = budget if cell["reached"] == 0 else f"{spread} ({int(cell['reached'])}/{int(cell['seeds'])})"
            reported = paper.TABLE2.get(env, {}).get(variant.name)
            row[variant.name] = ours
            row[f"{variant.name} (paper)"] = "n/a" if reported is None else _number(float(reported))
        rows.append(row)
    return markdown_table(pd.DataFrame(rows))


def finals_markdown(table: pd.DataFrame, experiment: Experiment) -> str:
    """
    :param table: output of :func:`final_returns`
    :param experiment: the experiment (row order, labels)
    :return: final returns per env and variant as markdown
    """
    rows = []
    for env in experiment.envs:
        for variant in experiment.variants:
            cells = table[(table["env"] == env) & (table["variant"] == variant.name)].set_index("metric")
            if cells.empty:
                continue
            row = {"env": env, "variant": variant.display, "seeds": int(cells["seeds"].max())}
            for metric in ("stoc", "mean", "train"):
                row[metric] = (
                    _with_spread(*cells.loc[metric, ["mean", "std", "seeds"]]) if metric in cells.index else ""
                )
            rows.append(row)
    return markdown_table(pd.DataFrame(rows, columns=["env", "variant", "seeds", "stoc", "mean", "train"]))


def robustness_markdown(summary: pd.DataFrame) -> str:
    """
    :param summary: the summary of :func:`robustness`
    :return: one table per perturbation kind: a row per task, policy and training configuration, a column per
        magnitude
    """
    cells = summary.assign(
        cell=[
            f"{mean:.2f} ± {std:.2f}"
            for mean, std in zip(summary["distance_mean"], summary["distance_std"], strict=True)
        ],
        column=[f"{magnitude:g}" for magnitude in summary["magnitude"].round(3)],
    )
    keys = ["task", "policy", "configuration", "perturbation", "seeds"]
    tables = []
    for _, group in cells.groupby("perturbation", sort=False):
        table = group.pivot_table(index=keys, columns="column", values="cell", aggfunc="first", sort=False)
        tables.append(markdown_table(table[sorted(table.columns, key=float)].fillna("").reset_index()))
    return "\n\n".join(tables)


def _provenance(runs: Sequence[Run], out: str | Path) -> str:
    if not runs:
        return "No finished runs."
    marker = read_marker(runs[0].folder) or {}
    budgets = sorted({run.spec.n_timesteps for run in runs})
    fractions = sorted(
        {
            f"{run.spec.n_timesteps / float(hyperparameters(run.spec.config, run.spec.env_id)['n_timesteps']):.3g}"
            for run in runs
        }
    )
    lines = [
        f"Finished runs: {len(runs)}; seeds: {sorted({run.spec.seed for run in runs})}; "
        f"steps per run: {', '.join(str(b) for b in budgets)} (budget: {', '.join(fractions)} of the configs' "
        "n_timesteps).",
        f"Example run: `{runs[0].spec.shell_command(out)}`",
        "Versions: " + ", ".join(f"{k} {v}" for k, v in marker.get("versions", {}).items()),
    ]
    return "\n\n".join(lines)


def write_report(name: str, out: str | Path) -> dict[str, Path]:
    """
    Write the report of an experiment in ``<out>/report/``: ``<name>.md``, ``<name>.csv`` (and
    ``<name>_curves.csv``), ``<name>*.png``.

    :param name: the experiment
    :param out: the results folder
    :return: what was written, kind -> path
    """
    experiment = get_experiment(name)
    runs = load_runs(out, name)
    if not runs:
        raise ValueError(f"No finished runs of {name} in {Path(out) / experiment.runs_folder}: nothing to report")
    folder = Path(out) / "report"
    folder.mkdir(parents=True, exist_ok=True)
    written: dict[str, Path] = {}
    learning = curves(runs)
    written["curves_csv"] = folder / f"{name}_curves.csv"
    learning.to_csv(written["curves_csv"], index=False)
    sections = [f"# {name}\n\n{experiment.description}.", _provenance(runs, out)]

    if name == "table1":
        table = table1(runs)
        sections.append("## Final return (ours: mean ± std over seeds; paper: Gym-v1, 3 seeds)")
        sections.append(table1_markdown(table, experiment))
        figure, x = plot_curves(learning, experiment), "step"
    elif name == "table2":
        table = table2(runs)
        sections.append("## Episodes until the training return first reaches the threshold")
        sections.append(table2_markdown(table, experiment))
        figure, x = plot_curves(learning, experiment, x="episodes", thresholds=paper.THRESHOLDS), "episodes"
    else:
        table = final_returns(runs)
        sections.append("## Final return (stoc/mean: final evaluation; train: last training return)")
        sections.append(finals_markdown(table, experiment))
        figure, x = plot_curves(learning, experiment), "step"
    written["csv"] = folder / f"{name}.csv"
    table.to_csv(written["csv"], index=False)
    written["curves_png"] = folder / f"{name}_curves.png"
    figure.savefig(written["curves_png"], dpi=120)
    sections.append(f"![learning curves against {x}]({written['curves_png'].name})")

    if experiment.robustness:
        episodes, summary = robustness(runs)
        written["robustness_csv"] = folder / f"{name}_distance.csv"
        summary.to_csv(written["robustness_csv"], index=False)
        episodes.to_csv(folder / f"{name}_distance_episodes.csv", index=False)
        figure = plot_robustness(summary)
        written["robustness_png"] = folder / f"{name}_distance.png"
        figure.savefig(written["robustness_png"], dpi=120)
        if len(summary):
            sections.append(
                "## Distance travelled (m) under perturbations, mean ± std over seeds and episodes\n\n"
                "Every policy is evaluated on its task's Peaked configuration (same starting states); columns: push "
                "force (N, for 0.5 s) or heading change (rad)."
            )
            sections.append(robustness_markdown(summary))
        sections.append(f"![distance travelled]({written['robustness_png'].name})")

    written["markdown"] = folder / f"{name}.md"
    written["markdown"].write_text("\n\n".join(sections) + "\n")
    return written
