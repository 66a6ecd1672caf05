"""The reports' markdown: the tables of :mod:`~sb3_npg.experiments.tables` as GitHub tables, and the provenance."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

from sb3_npg.experiments import paper
from sb3_npg.experiments.context import Run
from sb3_npg.experiments.formats import markdown_table, number
from sb3_npg.experiments.grid import Experiment
from sb3_npg.experiments.layout import read_marker
from sb3_npg.experiments.pandas_extra import pd
from sb3_npg.experiments.spec import hyperparameters
from sb3_npg.experiments.tables import QUARTERS


def _with_spread(mean: float, std: float, count: int) -> str:
    if count == 0 or math.isnan(mean):
        return "n/a"
    return f"{mean:.0f} ± {std:.0f}" if count > 1 else f"{mean:.0f}"


def table1_markdown(table: pd.DataFrame, experiment: Experiment) -> str:
    """
    :param table: output of :func:`sb3_npg.experiments.tables.table1`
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
                    row[f"{variant.name} {metric} (paper)"] = number(paper.TABLE1.get(env, {}).get(key, math.nan))
        rows.append(row)
    return markdown_table(pd.DataFrame(rows))


def table2_markdown(table: pd.DataFrame, experiment: Experiment) -> str:
    """
    :param table: output of :func:`sb3_npg.experiments.tables.table2`
    :param experiment: the experiment (row and column order)
    :return: Table 2 as markdown, ours (mean over the seeds that reached the threshold, and how many did) beside
        the paper's
    """
    rows = []
    for env in experiment.envs:
        row = {"task": env, "threshold": number(paper.THRESHOLDS.get(env, math.nan))}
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
            row[f"{variant.name} (paper)"] = "n/a" if reported is None else number(float(reported))
        rows.append(row)
    return markdown_table(pd.DataFrame(rows))


def finals_markdown(table: pd.DataFrame, experiment: Experiment) -> str:
    """
    :param table: output of :func:`sb3_npg.experiments.tables.final_returns`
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


def diagnostics_markdown(table: pd.DataFrame) -> str:
    """
    :param table: output of :func:`sb3_npg.experiments.tables.training_diagnostics`
    :return: a row per run: the gradient agreement and the policy's std by quarter of training, the last return
    """
    quarters = [f"q{quarter}" for quarter in range(1, QUARTERS + 1)]
    rows = [
        {"env": row["env"], "variant": row["variant"], "seed": int(row["seed"]), "iterations": int(row["iterations"])}
        | {f"agreement {q}": number(row[f"agreement_{q}"], 2) for q in quarters}
        | {f"std {q}": number(row[f"std_{q}"], 2) for q in quarters}
        | {"last return": number(row["return_last"])}
        for _, row in table.iterrows()
    ]
    return markdown_table(pd.DataFrame(rows))


def provenance(runs: Sequence[Run], out: str | Path) -> str:
    """
    :param runs: the reported runs
    :param out: the results folder
    :return: how many runs, their seeds and budgets, an example command and the package versions, as markdown
    """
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
    clocks = sorted({run.spec.clock_s for run in runs if run.spec.clock_s is not None})
    per_run = f"steps per run: {', '.join(str(b) for b in budgets)} (budget: {', '.join(fractions)} of the configs' "
    per_run += "n_timesteps)"
    if clocks:
        per_run = f"training clock per run: {', '.join(f'{clock:g} s' for clock in clocks)} (steps capped at "
        per_run += f"{', '.join(str(b) for b in budgets)})"
    lines = [
        f"Finished runs: {len(runs)}; seeds: {sorted({run.spec.seed for run in runs})}; {per_run}.",
        f"Example run: `{runs[0].spec.shell_command(out)}`",
        "Versions: " + ", ".join(f"{k} {v}" for k, v in marker.get("versions", {}).items()),
    ]
    return "\n\n".join(lines)
