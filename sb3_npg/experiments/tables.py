"""
The reports' tables, from finished runs (:mod:`~sb3_npg.experiments.results`), beside the paper's numbers:

- Table 1 ``stoc`` / ``mean``: the final evaluation (``final/return_stoc``, ``final/return_mean``);
- Table 2: the episode count at the first iteration whose ``rollout/ep_rew_mean`` reaches the threshold; the
  100-episode window makes it later than a per-iteration mean would;
- training diagnostics: how much of each run's policy steps was signal (``train/grad_agreement``), its exploration
  (``train/std``) and step size (``train/kl``), by quarter of its iterations.

The evaluations' tables (Figure 5's distances, the race) are theirs (:mod:`~sb3_npg.experiments.evaluations`,
:mod:`~sb3_npg.experiments.race`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from sb3_npg.experiments import paper
from sb3_npg.experiments.context import Run
from sb3_npg.experiments.pandas_extra import pd
from sb3_npg.experiments.results import RETURN_TAG, first_reach, learning_curve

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
