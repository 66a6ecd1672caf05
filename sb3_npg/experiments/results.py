"""
The results of finished runs: their TensorBoard scalars (tensorboard's ``EventAccumulator``) and learning curves.

- learning curve: ``rollout/ep_rew_mean`` (mean return of the last 100 training episodes, actions sampled) against
  ``time/total_timesteps``, and against the cumulative episode count (``time/episodes``, logged by NPG; for TRPO,
  which does not log it, counted from the run's Monitor files);
- final returns: the final evaluation's ``final/return_stoc`` and ``final/return_mean`` scalars.
"""

from __future__ import annotations

import math
import os
import warnings
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from sb3_npg.experiments.context import Run
from sb3_npg.experiments.grid import Experiment, Variant, get_experiment
from sb3_npg.experiments.layout import MARKER_FILE, event_folder, monitor_episodes
from sb3_npg.experiments.pandas_extra import pd
from sb3_npg.experiments.resume import finished_spec, pending_evaluations, run_damage, run_state

#: The environment variable that names the notebooks' results folder (see :func:`results_folder`).
RESULTS_ENV = "SB3_NPG_RESULTS"
RETURN_TAG = "rollout/ep_rew_mean"
EPISODES_TAG = "time/episodes"
FINAL_TAGS = ("final/return_stoc", "final/return_mean", "final/return_stoc_std", "final/return_mean_std")


def results_folder(default: str | Path = "../results") -> Path:
    """
    The results folder a notebook reads: ``$SB3_NPG_RESULTS``, or ``default`` (relative to the notebook's folder).

    A relative ``$SB3_NPG_RESULTS`` is relative to the folder Jupyter was started in, as in
    ``SB3_NPG_RESULTS=results jupyter lab notebooks/`` from the repository root: that folder is ``$PWD``, which the
    shell sets and Jupyter's kernels inherit, while a kernel's working directory is the notebook's folder. Without
    ``$PWD`` (Jupyter not started from a shell) it is the working directory.

    :param default: the folder when ``$SB3_NPG_RESULTS`` is not set
    :return: the folder, absolute
    """
    value = os.environ.get(RESULTS_ENV)
    if not value:
        return Path(default).resolve()
    launched = os.environ.get("PWD")
    base = Path(launched) if launched and Path(launched).is_absolute() and Path(launched).is_dir() else Path.cwd()
    return (base / Path(value).expanduser()).resolve()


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


def cells(experiment: Experiment) -> list[tuple[str, Variant]]:
    """
    :param experiment: an experiment
    :return: its ``(env, variant)`` pairs, in grid order
    """
    return [(env, variant) for env in experiment.envs for variant in experiment.variants]


class LeftOut(UserWarning):
    """A run folder of the experiment that the report leaves out (damaged, unfinished or not of this grid)."""


def find_runs(out: str | Path, name: str) -> tuple[list[Run], list[str]]:
    """
    The finished runs of an experiment, and what was left out: folders with a marker (``run.json``) that are
    damaged (see :func:`~sb3_npg.experiments.resume.run_damage`: a model cut short, no events, ...), that lack
    files of their evaluations, or that are not runs of this folder.

    :param out: the results folder
    :param name: the experiment
    :return: the runs, in grid order (env, variant, seed), and one line per folder left out
    """
    experiment = get_experiment(name)
    folder = Path(out) / experiment.runs_folder
    if not folder.is_dir():
        raise FileNotFoundError(f"No runs folder {folder}: run `python -m sb3_npg.experiments run {name}` first")
    runs, left_out = [], []
    redo = f"`python -m sb3_npg.experiments run {name} ... --redo-damaged` trains it again"
    for marker_file in sorted(folder.glob(f"*/{MARKER_FILE}")):
        run_dir = marker_file.parent
        damage = run_damage(run_dir)
        if damage is not None:
            left_out.append(f"{run_dir} is damaged: {damage}; it is left out ({redo})")
            continue
        spec = finished_spec(run_dir)
        assert spec is not None  # readable: not damaged
        state = run_state(spec, out) if run_dir.name == spec.run_id else "foreign"
        if state == "unevaluated":  # its own spec, so only evaluation files are missing
            left_out.append(
                f"{run_dir} lacks files of its evaluations ({', '.join(pending_evaluations(spec, run_dir))}): it is "
                f"left out (`python -m sb3_npg.experiments run {name} ...` evaluates it again, its model kept)"
            )
            continue
        if state != "done":
            left_out.append(f"{run_dir} holds the run {spec.run_id}, not a finished run of its folder: it is left out")
            continue
        runs.append(Run(spec, run_dir, read_scalars(event_folder(run_dir))))
    order = {(env, variant.name): i for i, (env, variant) in enumerate(cells(experiment))}
    runs = [run for run in runs if (run.spec.env_id, run.spec.variant) in order]
    return sorted(runs, key=lambda run: (order[run.spec.env_id, run.spec.variant], run.spec.seed)), left_out


def load_runs(out: str | Path, name: str) -> list[Run]:
    """
    The finished runs of an experiment; a :class:`LeftOut` warning for each damaged or foreign run folder.

    :param out: the results folder
    :param name: the experiment
    :return: the runs, in grid order (env, variant, seed)
    """
    runs, left_out = find_runs(out, name)
    for message in left_out:
        warnings.warn(message, LeftOut, stacklevel=2)
    return runs


def _monitor_episodes(run: Run, steps: np.ndarray) -> np.ndarray:
    """:func:`~sb3_npg.experiments.layout.monitor_episodes` of a finished run, 0 where it has no Monitor file."""
    episodes = monitor_episodes(run.folder, run.spec, steps)
    return np.zeros(len(steps)) if episodes is None else episodes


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
