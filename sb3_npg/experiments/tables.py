"""
The reports' tables, from finished runs (:mod:`~sb3_npg.experiments.results`), beside the paper's numbers:

- Table 1 ``stoc`` / ``mean``: the final evaluation (``final/return_stoc``, ``final/return_mean``);
- Table 2: the episode count at the first iteration whose ``rollout/ep_rew_mean`` reaches the threshold; the
  100-episode window makes it later than a per-iteration mean would;
- Figure 5: the distance travelled under perturbations, from each run's ``robustness.csv``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

import simplepol_envs
from sb3_npg.experiments import paper
from sb3_npg.experiments.layout import ROBUSTNESS_FILE
from sb3_npg.experiments.results import RETURN_TAG, Run, first_reach, learning_curve
from simplepol_envs.extras import missing_extra

try:
    import pandas as pd
except ImportError as error:
    raise missing_extra("pandas", "plots", "the experiments' reports") from error


def _spread(values: Sequence[float]) -> tuple[float, float, int]:
    finite = [value for value in values if not math.isnan(value)]
    if not finite:
        return math.nan, math.nan, 0
    return float(np.mean(finite)), float(np.std(finite)), len(finite)


def _by_cell(runs: Sequence[Run]) -> dict[tuple[str, str], list[Run]]:
    groups: dict[tuple[str, str], list[Run]] = {}
    for run in runs:
        groups.setdefault((run.spec.env_id, run.spec.variant), []).append(run)
    return groups


def final_returns(runs: Sequence[Run]) -> pd.DataFrame:
    """
    Final returns per env and variant over seeds: ``stoc`` and ``mean`` from the final evaluation, ``train`` the
    last training ``rollout/ep_rew_mean``.

    :param runs: finished runs
    :return: columns ``env``, ``variant``, ``metric``, ``mean``, ``std``, ``seeds``, ``values``
    """
    rows = []
    for (env, variant), group in _by_cell(runs).items():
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
    for (env, variant), group in _by_cell(runs).items():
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
        task, configuration = simplepol_envs.split_env_id(run.spec.env_id)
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
