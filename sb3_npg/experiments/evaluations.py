"""
The evaluations of a trained run, a registry in the shape of rl_zoo3's ``ALGOS``: :data:`EVALUATIONS` maps a name
to an :class:`Evaluation`, and an experiment names the ones its runs get (``Experiment.evaluations``). The runner
(:func:`sb3_npg.experiments.evaluation.evaluate_run`), the resume logic (the files a finished run must hold) and
the report loop over a run's entries.

- ``"returns"``: the final return with sampled and with mean actions, on fresh seeded episodes with the run's
  frozen VecNormalize statistics, in ``evaluation.json`` and as ``final/*`` TensorBoard scalars (the report's main
  tables read them: ``Experiment.report``);
- ``"robustness"``: the distance travelled under pushes or turns (:mod:`simplepol_envs.robustness`) on the task's
  Peaked configuration, ``robustness.csv``, Figure 5;
- ``"getup"``: on the Diverse Hopper and Walker runs, the share of lying starts the policy gets up from, how fast,
  and its speed then against from standing starts (:mod:`simplepol_envs.getup`), ``getup.csv``;
- ``"race"``: on the six stock tasks (those with a threshold in :data:`sb3_npg.experiments.paper.THRESHOLDS`), the
  mean-action return of every checkpoint of the training and of the final model, each with its own frozen
  VecNormalize statistics, and the steps and episodes to the threshold (:mod:`sb3_npg.experiments.race`),
  ``race.csv``.

Adding one: write what it runs on the model (an :class:`Evaluation`'s ``run``, writing its files into the run
folder) and, for the report, how its rows become a table (a :class:`Section`), then add it to :data:`EVALUATIONS`
and name it in the experiments that want it.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from sb3_npg.experiments import paper
from sb3_npg.experiments.layout import RACE_FILE, ROBUSTNESS_FILE

if TYPE_CHECKING:
    import pandas as pd
    from matplotlib.figure import Figure
    from stable_baselines3.common.base_class import BaseAlgorithm
    from stable_baselines3.common.vec_env import VecEnv

    from sb3_npg.experiments.grid import RunSpec
    from sb3_npg.experiments.results import Run

#: Seed of the first evaluation episode is ``EVAL_SEED + run seed`` (training episodes use other seeds).
EVAL_SEED = 10_000


@dataclass(frozen=True)
class Context:
    """
    What an evaluation runs on: a trained run's model and how to make its env.

    :param spec: the run
    :param run_dir: the run's folder (an evaluation writes its files there)
    :param model: the trained model
    :param make_env: env id -> one copy of that env, a ``VecEnv``, wrapped in the run's VecNormalize statistics
        (frozen) when it has some
    :param normalized: whether the run has VecNormalize statistics
    :param env_kwargs: the ``gym.make`` arguments the run was trained with (rl-zoo's ``env_kwargs``), which
        ``make_env`` passes on
    """

    spec: RunSpec
    run_dir: Path
    model: BaseAlgorithm
    make_env: Callable[[str], VecEnv]
    normalized: bool
    env_kwargs: dict[str, Any] = field(default_factory=dict)


def frozen_env(env_id: str, statistics: str | Path | None, env_kwargs: dict[str, Any] | None = None) -> VecEnv:
    """
    :param env_id: the env id
    :param statistics: VecNormalize statistics (a ``.pkl``), or ``None``
    :param env_kwargs: ``gym.make`` arguments (rl-zoo's ``env_kwargs``)
    :return: one copy of the env (in a ``Monitor``) as a ``VecEnv``, wrapped in the statistics, frozen (no updates,
        rewards not normalized), when given
    """
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv

    import simplepol_envs
    from simplepol_envs.vecnormalize import load_vecnormalize

    def make() -> Monitor:
        return Monitor(simplepol_envs.make(env_id, **(env_kwargs or {})))

    return DummyVecEnv([make]) if statistics is None else load_vecnormalize(str(statistics), make)


@dataclass(frozen=True)
class Section:
    """
    An evaluation's part of the report: its rows (from each run's files) as a table, in markdown and a plot.

    :param suffix: the report's files are ``<experiment>_<suffix>.csv`` (the table), ``<experiment>_<suffix>_
        episodes.csv`` (the rows) and ``<experiment>_<suffix>.png``
    :param heading: the markdown above the table
    :param table: finished runs -> ``(rows, table)``
    :param markdown: the table -> markdown
    :param plot: ``(rows, table)`` -> a figure (``None``: no plot)
    :param caption: the plot's alternative text in the markdown (default: ``suffix``)
    """

    suffix: str
    heading: str
    table: Callable[[Sequence[Run]], tuple[pd.DataFrame, pd.DataFrame]]
    markdown: Callable[[pd.DataFrame], str]
    plot: Callable[[pd.DataFrame, pd.DataFrame], Figure] | None = None
    caption: str = ""


def _everywhere(env_id: str) -> bool:
    return True


@dataclass(frozen=True)
class Evaluation:
    """
    One evaluation of trained runs.

    :param name: its key in :data:`EVALUATIONS`
    :param run: the evaluation of one run: writes its :attr:`files` into the run folder and returns its entries of
        ``evaluation.json``
    :param files: the files it writes into the run folder (a finished run without them is evaluated again)
    :param applies: env id -> whether the experiment's runs on that env get it
    :param marker: its ``evaluation.json`` entries -> entries of the run's marker ``run.json`` (``None``: none)
    :param section: its part of the report (``None``: none)
    """

    name: str
    run: Callable[[Context], dict[str, Any]]
    files: tuple[str, ...] = ()
    applies: Callable[[str], bool] = _everywhere
    marker: Callable[[dict[str, Any]], dict[str, Any]] | None = None
    section: Section | None = None


def evaluate_returns(context: Context) -> dict[str, Any]:
    """
    The final return with sampled (``"stoc"``) and mean (``"mean"``) actions over ``spec.eval_episodes`` episodes
    each, also written as TensorBoard ``final/*`` scalars at the model's last step.

    :param context: the trained run
    :return: ``{"stoc": ..., "mean": ...}``, each with the episodes' ``returns``, ``lengths`` and their means
    """
    import numpy as np
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.logger import configure

    from sb3_npg.experiments.layout import TENSORBOARD_FOLDER, event_folder

    spec, model = context.spec, context.model
    folder = event_folder(context.run_dir)
    if folder is None:
        raise FileNotFoundError(f"No TensorBoard events under {context.run_dir / TENSORBOARD_FOLDER}")
    entries: dict[str, Any] = {}
    env = context.make_env(spec.env_id)
    for mode, deterministic in (("stoc", False), ("mean", True)):
        env.seed(EVAL_SEED + spec.seed)
        returns, lengths = evaluate_policy(
            model, env, n_eval_episodes=spec.eval_episodes, deterministic=deterministic, return_episode_rewards=True
        )
        entries[mode] = {
            "returns": [float(value) for value in returns],
            "lengths": [int(value) for value in lengths],
            "return_mean": float(np.mean(returns)),
            "return_std": float(np.std(returns)),
            "length_mean": float(np.mean(lengths)),
        }
    env.close()
    logger = configure(str(folder), ["tensorboard"])
    for mode in ("stoc", "mean"):
        logger.record(f"final/return_{mode}", entries[mode]["return_mean"])
        logger.record(f"final/return_{mode}_std", entries[mode]["return_std"])
        logger.record(f"final/length_{mode}", entries[mode]["length_mean"])
    logger.dump(step=int(model.num_timesteps))
    logger.close()
    return entries


def _returns_marker(entries: dict[str, Any]) -> dict[str, Any]:
    return {f"return_{mode}": entries[mode]["return_mean"] for mode in ("stoc", "mean")}


def evaluate_robustness(context: Context) -> dict[str, Any]:
    """
    The distance travelled under each perturbation magnitude, ``spec.robustness_episodes`` episodes each, on the
    task's Peaked configuration (:func:`sb3_npg.experiments.grid.robustness_env`), into ``robustness.csv``.

    :param context: the trained run
    :return: ``{"robustness_env": the env id}``
    """
    from sb3_npg.experiments.grid import robustness_env
    from simplepol_envs.robustness import evaluate_robustness as run_perturbed

    spec = context.spec
    env_id = spec.robustness_env or robustness_env(spec.env_id)
    episodes = run_perturbed(
        context.model,
        env_id,
        n_episodes=spec.robustness_episodes,
        seed=EVAL_SEED,
        vec_normalize=context.make_env(env_id) if context.normalized else None,
        env_kwargs=context.env_kwargs,
    )
    episodes.to_csv(context.run_dir / ROBUSTNESS_FILE, index=False)
    return {"robustness_env": env_id}


def _robustness_table(runs: Sequence[Run]) -> tuple[pd.DataFrame, pd.DataFrame]:
    from sb3_npg.experiments.tables import robustness

    return robustness(runs)


def _robustness_markdown(summary: pd.DataFrame) -> str:
    from sb3_npg.experiments.markdown import robustness_markdown

    return robustness_markdown(summary)


def _robustness_plot(episodes: pd.DataFrame, summary: pd.DataFrame) -> Figure:
    from sb3_npg.experiments.plots import plot_robustness

    return plot_robustness(summary)


#: The file :func:`evaluate_getup` writes into the run folder: one row per episode.
GETUP_FILE = "getup.csv"
#: The tasks the get-up evaluation applies to (their Diverse configuration): the planar ones that fall.
GETUP_TASKS = ("Hopper", "Walker")
#: Lying starts, and as many standing ones, of the get-up evaluation.
GETUP_STARTS = 20


def _getup_applies(env_id: str) -> bool:
    import simplepol_envs

    return env_id in {simplepol_envs.env_id(task, "Diverse") for task in GETUP_TASKS}


def evaluate_getup(context: Context) -> dict[str, Any]:
    """
    :data:`GETUP_STARTS` lying and as many standing starts on the run's env (episode ``i`` of each reset with seed
    ``EVAL_SEED + i``), every episode into ``getup.csv`` (see :func:`simplepol_envs.getup.evaluate_getup`).

    :param context: the trained run
    :return: :func:`simplepol_envs.getup.summarize` of its episodes, as ``{"getup": ...}``
    """
    from simplepol_envs.getup import evaluate_getup as run_starts
    from simplepol_envs.getup import summarize

    env_id = context.spec.env_id
    episodes = run_starts(
        context.model,
        env_id,
        n_episodes=GETUP_STARTS,
        seed=EVAL_SEED,
        vec_normalize=context.make_env(env_id) if context.normalized else None,
        env_kwargs=context.env_kwargs,
    )
    episodes.to_csv(context.run_dir / GETUP_FILE, index=False)
    return {"getup": summarize(episodes)}


def getup_table(runs: Sequence[Run]) -> tuple[pd.DataFrame, pd.DataFrame]:
    """
    :param runs: finished runs
    :return: ``(episodes, summary)``: every episode of the runs with a ``getup.csv`` (``env``, ``variant`` and
        ``seed`` columns added), and :func:`simplepol_envs.getup.summarize` per env and variant over its seeds'
        episodes, with ``seeds``
    """
    import pandas as pd

    from simplepol_envs.getup import summarize

    tables = [
        pd.read_csv(run.folder / GETUP_FILE).assign(env=run.spec.env_id, variant=run.spec.variant, seed=run.spec.seed)
        for run in runs
        if "getup" in run.spec.evaluations
    ]
    columns = ["env", "variant", "seeds", "episodes", "up_share", "time_to_up", "speed_after_up", "speed_standing"]
    if not tables:
        return pd.DataFrame(), pd.DataFrame(columns=[*columns, "ratio"])
    episodes = pd.concat(tables, ignore_index=True)
    rows = [
        {"env": env, "variant": variant, "seeds": group["seed"].nunique()} | summarize(group)
        for (env, variant), group in episodes.groupby(["env", "variant"], sort=False)
    ]
    return episodes, pd.DataFrame(rows, columns=[*columns, "ratio"])


def getup_markdown(summary: pd.DataFrame) -> str:
    """
    :param summary: the summary of :func:`getup_table`
    :return: a row per env and variant: lying starts per seed, the share up in time, the time to get up, the speeds
    """
    from sb3_npg.experiments.markdown import markdown_table

    def number(value: float, digits: int) -> str:
        return "" if value != value else f"{value:.{digits}f}"  # NaN: blank

    columns = ("up_share", "time_to_up", "speed_after_up", "speed_standing", "ratio")
    return markdown_table(
        summary.assign(**{column: [number(value, 2) for value in summary[column]] for column in columns})
    )


def _race_applies(env_id: str) -> bool:
    return env_id in paper.THRESHOLDS


def evaluate_race(context: Context) -> dict[str, Any]:
    """
    The race to the threshold of the run's env: see :func:`sb3_npg.experiments.race.evaluate_race`.

    :param context: the trained run
    :return: ``{"race": {"threshold", "steps_to_threshold", "episodes_to_threshold", "best_return",
        "final_return", "worst_after", "checkpoints"}}``
    """
    from sb3_npg.experiments.race import evaluate_race as run_race

    return run_race(context)


def _race_marker(entries: dict[str, Any]) -> dict[str, Any]:
    return {key: entries["race"][key] for key in ("steps_to_threshold", "best_return")}


def _race_table(runs: Sequence[Run]) -> tuple[pd.DataFrame, pd.DataFrame]:
    from sb3_npg.experiments.tables import race

    return race(runs)


def _race_markdown(summary: pd.DataFrame) -> str:
    from sb3_npg.experiments.markdown import race_markdown

    return race_markdown(summary)


def _race_plot(rows: pd.DataFrame, summary: pd.DataFrame) -> Figure:
    from sb3_npg.experiments.plots import plot_race

    return plot_race(rows, summary)


EVALUATIONS: dict[str, Evaluation] = {
    evaluation.name: evaluation
    for evaluation in (
        Evaluation("returns", evaluate_returns, marker=_returns_marker),
        Evaluation(
            "robustness",
            evaluate_robustness,
            files=(ROBUSTNESS_FILE,),
            section=Section(
                "distance",
                "## Distance travelled (m) under perturbations, mean ± std over seeds and episodes\n\n"
                "Every policy is evaluated on its task's Peaked configuration (same starting states); columns: push "
                "force (N, for 0.5 s) or heading change (rad).",
                _robustness_table,
                _robustness_markdown,
                _robustness_plot,
                caption="distance travelled",
            ),
        ),
        Evaluation(
            "getup",
            evaluate_getup,
            files=(GETUP_FILE,),
            applies=_getup_applies,
            section=Section(
                "getup",
                "## Getting up from lying starts (Diverse Hopper and Walker)\n\n"
                f"{GETUP_STARTS} lying and {GETUP_STARTS} standing starts per seed, mean actions; `up_share`: lying "
                "starts with the torso above the stock healthy height within 2 s; `time_to_up` (s) and "
                "`speed_after_up` (m/s): over those; `ratio`: `speed_after_up / speed_standing`.",
                getup_table,
                getup_markdown,
            ),
        ),
        Evaluation(
            "race",
            evaluate_race,
            files=(RACE_FILE,),
            applies=_race_applies,
            marker=_race_marker,
            section=Section(
                "race",
                "## Race to the threshold: the mean-action return at each checkpoint\n\n"
                "Every checkpoint of a run (one per `--save-freq` steps) and its final model, evaluated after "
                "training with its own frozen VecNormalize statistics, mean actions, the run's `--eval-episodes` "
                "episodes from the same starts. `reached`: seeds that reached the paper's threshold / seeds run; "
                "`worst seed`: the slowest seed's steps to it (a seed that never reached it: its final return); "
                "`steps`, `episodes` (training episodes by then): medians over the seeds that reached it; `best "
                "return`: the highest checkpoint's (Tianshou's benchmark metric), worst seed / median; `worst "
                "later`: the lowest return after first reaching it, over the seeds, as % of the threshold.",
                _race_table,
                _race_markdown,
                _race_plot,
                caption="mean-action return at each checkpoint",
            ),
        ),
    )
}


def get_evaluation(name: str) -> Evaluation:
    """
    :param name: a key of :data:`EVALUATIONS`
    :return: the evaluation
    :raise ValueError: for a name that is not one
    """
    if name not in EVALUATIONS:
        raise ValueError(f"Unknown evaluation {name!r}: expected one of {', '.join(EVALUATIONS)}")
    return EVALUATIONS[name]


def legacy_evaluations(robustness_env: str | None) -> tuple[str, ...]:
    """
    :param robustness_env: the ``robustness_env`` of a spec written before specs named their evaluations
    :return: the evaluations that spec's run got
    """
    return ("returns", "robustness") if robustness_env else ("returns",)
