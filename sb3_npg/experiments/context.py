"""
What the evaluations and the report work on: a trained run's :class:`Context` (its model and how to make its env,
for an evaluation) and a finished :class:`Run` (its folder and TensorBoard scalars, for a report's section).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from sb3_npg.experiments.spec import EVAL_SEED, RunSpec

if TYPE_CHECKING:
    import pandas as pd
    from stable_baselines3.common.base_class import BaseAlgorithm
    from stable_baselines3.common.vec_env import VecEnv

__all__ = ["EVAL_SEED", "Context", "Run", "frozen_env"]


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
    # SB3 and the envs: heavy, imported by an evaluation only (not by ``list`` or ``run``).
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv

    import simplepol_envs
    from simplepol_envs.vecnormalize import load_vecnormalize

    def make() -> Monitor:
        return Monitor(simplepol_envs.make(env_id, **(env_kwargs or {})))

    return DummyVecEnv([make]) if statistics is None else load_vecnormalize(str(statistics), make)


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
