"""
The evaluations of a trained run, a registry in the shape of rl_zoo3's ``ALGOS``: :data:`EVALUATIONS` maps a name
to an :class:`Evaluation`, and an experiment names the ones its runs get (``Experiment.evaluations``). The runner
(:func:`sb3_npg.experiments.evaluator.evaluate_run`), the resume logic (the files a finished run must hold,
:mod:`~sb3_npg.experiments.resume`) and the report loop over a run's entries.

- ``"returns"``: the final return with sampled and with mean actions, on fresh seeded episodes with the run's
  frozen VecNormalize statistics, in ``evaluation.json`` and as ``final/*`` TensorBoard scalars (the report's main
  tables read them: ``Experiment.report``);
- ``"robustness"``: on the tasks of :mod:`simplepol_envs` with a Peaked configuration, the distance travelled under
  pushes or turns (:func:`simplepol_envs.robustness.evaluate_robustness`) on that configuration, ``robustness.csv``,
  Figure 5;
- ``"getup"``: on the Diverse Hopper and Walker runs, the share of lying starts the policy gets up from, how fast,
  and its speed then against from standing starts (:func:`simplepol_envs.getup.evaluate_getup`), ``getup.csv``;
- ``"race"``: on the six stock tasks (those with a threshold in :data:`sb3_npg.experiments.paper.THRESHOLDS`), the
  mean-action return of every checkpoint of the training and of the final model, each with its own frozen
  VecNormalize statistics, and the steps and episodes to the threshold (:mod:`sb3_npg.experiments.race`),
  ``race.csv``;
- ``"clock"``: a clocked run's evaluations during its training (``clock.csv``, :mod:`sb3_npg.experiments.clock`):
  the training seconds, steps and episodes to the threshold, the best return within the budget, the steps per second
  (:mod:`sb3_npg.experiments.peers`); it reads the training's file and writes none.

Adding one: write what it runs on the model (an :class:`Evaluation`'s ``run``, writing its files into the run
folder) and, for the report, how its rows become a table (a :class:`Section`) here (a long one in a module of its
own, as :mod:`~sb3_npg.experiments.race`), add it to :data:`EVALUATIONS` and name it in the experiments that want
it (:mod:`~sb3_npg.experiments.grid`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

import simplepol_envs
from sb3_npg.experiments.context import EVAL_SEED, Context, Run
from sb3_npg.experiments.formats import markdown_table, number
from sb3_npg.experiments.layout import RACE_FILE, ROBUSTNESS_FILE, TENSORBOARD_FOLDER, event_folder
from sb3_npg.experiments.peers import clock_markdown, clock_marker, clock_table, evaluate_clock, plot_clock
from sb3_npg.experiments.race import evaluate_race, plot_race, race_applies, race_markdown, race_marker, race_table

if TYPE_CHECKING:
    import pandas as pd
    from matplotlib.figure import Figure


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
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.logger import configure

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


#: Figure 5's x axis labels by perturbation kind.
ROBUSTNESS_XLABELS = {"turn": "heading change (rad)", "push": "push force (N) for 0.5 s"}


def robustness_env(env_id: str) -> str:
    """
    :param env_id: a ``Simple<Task><Configuration>-v0`` id
    :return: the env every configuration of the task is evaluated on: its Peaked configuration (stock starting
        states, no termination), so that all policies start from the same states
    """
    task, _ = simplepol_envs.split_env_id(env_id)
    return simplepol_envs.env_id(task, "Peaked")


def robustness_applies(env_id: str) -> bool:
    """:return: whether runs on ``env_id`` get the robustness evaluation: a task of ours with a Peaked configuration"""
    try:
        task, _ = simplepol_envs.split_env_id(env_id)
    except ValueError:  # a stock task: no Peaked configuration to perturb it on
        return False
    return "Peaked" in simplepol_envs.TASKS[task][1]


def run_robustness(context: Context) -> dict[str, Any]:
    """
    The distance travelled under each perturbation magnitude, ``spec.robustness_episodes`` episodes each, on the
    task's Peaked configuration (:func:`robustness_env`), into ``robustness.csv``: runs
    :func:`simplepol_envs.robustness.evaluate_robustness`.

    :param context: the trained run
    :return: ``{"robustness_env": the env id}``
    """
    from simplepol_envs.robustness import evaluate_robustness  # pandas and MuJoCo: for an evaluation only

    spec = context.spec
    env_id = spec.robustness_env or robustness_env(spec.env_id)
    episodes = evaluate_robustness(
        context.model,
        env_id,
        n_episodes=spec.robustness_episodes,
        seed=EVAL_SEED,
        vec_normalize=context.make_env(env_id) if context.normalized else None,
        env_kwargs=context.env_kwargs,
    )
    episodes.to_csv(context.run_dir / ROBUSTNESS_FILE, index=False)
    return {"robustness_env": env_id}


def robustness_table(runs: Sequence[Run]) -> tuple[pd.DataFrame, pd.DataFrame]:
    """
    :param runs: finished runs of ``robustness``
    :return: ``(episodes, summary)``: every perturbed episode with ``task``, ``policy``, ``configuration``, ``seed``
        columns, and :func:`simplepol_envs.robustness.summarize` per task, policy and training configuration (the
        ``model`` column), over seeds and episodes
    """
    import pandas as pd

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


def robustness_markdown(summary: pd.DataFrame) -> str:
    """
    :param summary: the summary of :func:`robustness_table`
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


def plot_robustness(summary: pd.DataFrame) -> Figure:
    """
    Figure 5: distance travelled against the perturbation, one panel per task and policy, one line per training
    configuration (mean over seeds and episodes, +-1 std band); drawn by
    :func:`simplepol_envs.robustness.plot_robustness`.

    :param summary: the summary of :func:`robustness_table`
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


def _plot_robustness_section(episodes: pd.DataFrame, summary: pd.DataFrame) -> Figure:
    """:func:`plot_robustness` as a :class:`Section`'s plot, of ``(rows, table)``."""
    return plot_robustness(summary)


#: The file :func:`run_getup` writes into the run folder: one row per episode.
GETUP_FILE = "getup.csv"
#: The tasks the get-up evaluation applies to (their Diverse configuration): the planar ones that fall.
GETUP_TASKS = ("Hopper", "Walker")
#: Lying starts, and as many standing ones, of the get-up evaluation.
GETUP_STARTS = 20


def getup_applies(env_id: str) -> bool:
    """:return: whether runs on ``env_id`` get the get-up evaluation: the Diverse ones of :data:`GETUP_TASKS`"""
    return env_id in {simplepol_envs.env_id(task, "Diverse") for task in GETUP_TASKS}


def run_getup(context: Context) -> dict[str, Any]:
    """
    :data:`GETUP_STARTS` lying and as many standing starts on the run's env (episode ``i`` of each reset with seed
    ``EVAL_SEED + i``), every episode into ``getup.csv`` (see :func:`simplepol_envs.getup.evaluate_getup`).

    :param context: the trained run
    :return: :func:`simplepol_envs.getup.summarize` of its episodes, as ``{"getup": ...}``
    """
    from simplepol_envs.getup import evaluate_getup, summarize  # pandas and MuJoCo: for an evaluation only

    env_id = context.spec.env_id
    episodes = evaluate_getup(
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
    columns = ("up_share", "time_to_up", "speed_after_up", "speed_standing", "ratio")
    return markdown_table(
        summary.assign(**{column: [number(value, 2) for value in summary[column]] for column in columns})
    )


EVALUATIONS: dict[str, Evaluation] = {
    evaluation.name: evaluation
    for evaluation in (
        Evaluation("returns", evaluate_returns, marker=_returns_marker),
        Evaluation(
            "robustness",
            run_robustness,
            files=(ROBUSTNESS_FILE,),
            applies=robustness_applies,
            section=Section(
                "distance",
                "## Distance travelled (m) under perturbations, mean ± std over seeds and episodes\n\n"
                "Every policy is evaluated on its task's Peaked configuration (same starting states); columns: push "
                "force (N, for 0.5 s) or heading change (rad).",
                robustness_table,
                robustness_markdown,
                _plot_robustness_section,
                caption="distance travelled",
            ),
        ),
        Evaluation(
            "getup",
            run_getup,
            files=(GETUP_FILE,),
            applies=getup_applies,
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
            applies=race_applies,
            marker=race_marker,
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
                race_table,
                race_markdown,
                plot_race,
                caption="mean-action return at each checkpoint",
            ),
        ),
        Evaluation(
            "clock",
            evaluate_clock,
            applies=race_applies,
            marker=clock_marker,
            section=Section(
                "clock",
                "## Every run on the clock\n\n"
                "The mean-action return during training, `--eval-episodes` episodes per evaluation with the run's "
                "observation statistics frozen, outside the training clock; `time to threshold`: the training clock "
                "at the first evaluation that reached the paper's threshold; `steps`, `episodes` (training episodes) "
                "by then; `best return`: the best evaluation within the budget; `trained`: the clock and steps at the "
                "last evaluation.",
                clock_table,
                clock_markdown,
                plot_clock,
                caption="mean-action return against the training clock",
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
