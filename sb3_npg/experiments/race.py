"""
The race to a return threshold, measured after training: the mean-action return of every checkpoint of a run (the
zoo's ``--save-freq`` checkpoints, each with its own VecNormalize statistics, frozen) and of its final model, on the
same seeded starts, as ``race.csv``; and the figures of reaching the threshold of the run's env
(:data:`sb3_npg.experiments.paper.THRESHOLDS`): steps and training episodes to the first checkpoint that reaches it,
the best return over the checkpoints (Tianshou's benchmark metric: the maximum over training of the average test
return), the final return and the worst later return.

Any algorithm the runner trains gets the same measurement, after training and so resumable: the curve has one point
per checkpoint, so ``run --save-freq 50000`` gives a point every 50k steps. A checkpoint named ``N`` steps is the
policy that collected the rollout ending at step ``N`` (SB3 writes it before the update on that rollout), the
final model at ``N`` is the one after it: both are rows.
"""

from __future__ import annotations

import math
import warnings
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from sb3_npg.experiments import paper
from sb3_npg.experiments.evaluations import EVAL_SEED, Context, frozen_env
from sb3_npg.experiments.layout import RACE_FILE, model_path, training_checkpoints, vecnormalize_path

if TYPE_CHECKING:
    import pandas as pd

#: ``race.csv``'s columns: ``model`` is the evaluated file, relative to the run folder.
RACE_COLUMNS = ("steps", "episodes", "return_mean", "return_std", "model")


class NoCheckpoints(UserWarning):
    """A run without checkpoints: its race has the final model's point only."""


def _points(context: Context) -> list[tuple[int, Path, Path | None]]:
    """The checkpoints that can be evaluated (each with its statistics), then the final model."""
    from sb3_npg.experiments.execution import model_damage

    spec, run_dir = context.spec, context.run_dir
    points: list[tuple[int, Path, Path | None]] = []
    found = training_checkpoints(run_dir, spec)
    for steps, path, statistics in found:
        damage = model_damage(path)
        if damage is not None:  # cut short by an interrupted training: the curve goes on without it
            warnings.warn(f"{path} is {damage}: left out of the race", stacklevel=3)
        elif not context.normalized:
            points.append((steps, path, None))
        elif statistics.is_file():
            points.append((steps, path, statistics))
        else:  # evaluating it with other statistics would measure another policy
            warnings.warn(f"{path} has no {statistics.name} beside it: left out of the race", stacklevel=3)
    if not found:
        warnings.warn(
            f"{run_dir} has no checkpoints (rl_model_<N>_steps.zip; the runner's --save-freq writes them): its race "
            "has the final model's point only",
            NoCheckpoints,
            stacklevel=3,
        )
    points.append((int(context.model.num_timesteps), model_path(run_dir, spec), vecnormalize_path(run_dir, spec)))
    return points


def race_curve(context: Context) -> pd.DataFrame:
    """
    The mean-action return of each checkpoint of the run, in step order, and of its final model, over
    ``spec.eval_episodes`` episodes on the run's env seeded with ``EVAL_SEED + spec.seed`` (the same starts for
    every point), each with its own VecNormalize statistics frozen.

    :param context: the trained run
    :return: the rows of ``race.csv`` (:data:`RACE_COLUMNS`); ``episodes``: training episodes finished by then,
        counted from the run's Monitor files (NaN without them)
    """
    import pandas as pd
    from stable_baselines3.common.evaluation import evaluate_policy

    from sb3_npg.experiments.grid import algorithm_class
    from sb3_npg.experiments.results import monitor_episodes

    spec = context.spec
    algorithm = algorithm_class(spec.algo)
    points = _points(context)
    rows = []
    for index, (steps, path, statistics) in enumerate(points):
        final = index == len(points) - 1
        model = context.model if final else algorithm.load(str(path), device="cpu")
        env = context.make_env(spec.env_id) if final else frozen_env(spec.env_id, statistics, context.env_kwargs)
        env.seed(EVAL_SEED + spec.seed)
        returns, _ = evaluate_policy(
            model, env, n_eval_episodes=spec.eval_episodes, deterministic=True, return_episode_rewards=True
        )
        env.close()
        relative = path.relative_to(context.run_dir) if path.is_relative_to(context.run_dir) else path
        rows.append((steps, float(np.mean(returns)), float(np.std(returns)), str(relative)))
    counted = monitor_episodes(context.run_dir, spec, np.array([row[0] for row in rows]))
    episodes = np.full(len(rows), np.nan) if counted is None else counted
    return pd.DataFrame(
        [(steps, count, *rest) for (steps, *rest), count in zip(rows, episodes, strict=True)],
        columns=list(RACE_COLUMNS),
    )


def _integer(value: float) -> int | None:
    return None if value is None or math.isnan(value) else int(value)


def race_figures(curve: pd.DataFrame, threshold: float) -> dict[str, Any]:
    """
    :param curve: rows of ``race.csv``, in step order
    :param threshold: the return to reach
    :return: ``steps_to_threshold`` and ``episodes_to_threshold`` (the first row whose ``return_mean`` is at least
        ``threshold``; ``None`` when none is, or for the episodes without Monitor files), ``best_return`` (the
        maximum ``return_mean``), ``final_return`` (the last row's), ``worst_after`` (the lowest ``return_mean``
        of the rows after the first that reached it, divided by ``threshold``; ``None`` when none) and
        ``checkpoints`` (the rows)
    """
    returns = curve["return_mean"].to_numpy(dtype=float)
    reached = np.flatnonzero(returns >= threshold)
    first = int(reached[0]) if len(reached) else None
    later = returns[first + 1 :] if first is not None else np.zeros(0)
    return {
        "steps_to_threshold": None if first is None else int(curve["steps"].iloc[first]),
        "episodes_to_threshold": None if first is None else _integer(float(curve["episodes"].iloc[first])),
        "best_return": float(returns.max()),
        "final_return": float(returns[-1]),
        "worst_after": float(later.min() / threshold) if len(later) else None,
        "checkpoints": len(returns),
    }


def evaluate_race(context: Context) -> dict[str, Any]:
    """
    :func:`race_curve` into ``race.csv`` in the run folder, and its :func:`race_figures` for the threshold of the
    run's env.

    :param context: the trained run
    :return: ``{"race": {"threshold": ..., **figures}}``
    """
    threshold = float(paper.THRESHOLDS[context.spec.env_id])
    curve = race_curve(context)
    curve.to_csv(context.run_dir / RACE_FILE, index=False)
    return {"race": {"threshold": threshold, **race_figures(curve, threshold)}}
