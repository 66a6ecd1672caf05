"""
The reports' tables, from finished runs (:mod:`~sb3_npg.experiments.results`), beside the paper's numbers:

- Table 1 ``stoc`` / ``mean``: the final evaluation (``final/return_stoc``, ``final/return_mean``);
- Table 2: the episode count at the first iteration whose ``rollout/ep_rew_mean`` reaches the threshold; the
  100-episode window makes it later than a per-iteration mean would;
- Figure 5: the distance travelled under perturbations, from each run's ``robustness.csv``;
- the race: steps and episodes until the mean action's return at a checkpoint first reaches the threshold, from
  each run's ``race.csv``;
- training diagnostics: how much of each run's policy steps was signal (``train/grad_agreement``), its exploration
  (``train/std``) and step size (``train/kl``), by quarter of its iterations.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

import simplepol_envs
from sb3_npg.experiments import paper
from sb3_npg.experiments.layout import RACE_FILE, ROBUSTNESS_FILE
from sb3_npg.experiments.race import race_figures
from sb3_npg.experiments.results import RETURN_TAG, Run, first_reach, learning_curve
from simplepol_envs.extras import missing_extra

try:
    import pandas as pd
except ImportError as error:
    raise missing_extra("pandas", "plots", "the experiments' reports") from error

AGREEMENT_TAG = "train/grad_agreement"
STD_TAG = "train/std"
KL_TAG = "train/kl"
#: The training diagnostics average over this many equal parts of a run's iterations.
QUARTERS = 4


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


#: The columns of :func:`race`'s summary.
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


def race(runs: Sequence[Run]) -> tuple[pd.DataFrame, pd.DataFrame]:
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


def _quarter_means(run: Run, tag: str) -> list[float]:
    table = run.scalars.get(tag)
    values = table["value"].to_numpy() if table is not None else np.zeros(0)
    return [float(part.mean()) if len(part) else math.nan for part in np.array_split(values, QUARTERS)]


def training_diagnostics(runs: Sequence[Run]) -> pd.DataFrame:
    """
    How much of each run's policy steps was signal: the mean of ``train/grad_agreement`` (NPG's cosine between the
    policy gradients of the batch's two halves; near 0 the step follows sampling noise) over each quarter of the
    run's iterations, with the policy's ``train/std`` and the ``train/kl`` of its
    steps, by quarter as well. A run that logs none of them (TRPO) has NaN there.

    :param runs: finished runs
    :return: a row per run: ``env``, ``variant``, ``seed``, ``iterations``, ``agreement_q1`` ... ``agreement_q4``,
        ``std_q1`` ... ``std_q4``, ``kl_q1`` ... ``kl_q4``, ``return_last`` (the last training return)
    """
    rows = []
    for run in runs:
        logged = run.scalars.get(AGREEMENT_TAG)
        row = {
            "env": run.spec.env_id,
            "variant": run.spec.variant,
            "seed": run.spec.seed,
            "iterations": 0 if logged is None else len(logged),
        }
        for name, tag in (("agreement", AGREEMENT_TAG), ("std", STD_TAG), ("kl", KL_TAG)):
            means = _quarter_means(run, tag)
            row |= {f"{name}_q{quarter}": mean for quarter, mean in enumerate(means, start=1)}
        rows.append(row | {"return_last": run.final(RETURN_TAG)})
    return pd.DataFrame(rows)
