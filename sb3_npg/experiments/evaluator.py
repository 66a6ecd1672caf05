"""
The evaluator of a trained run (``evaluate RUN``), after its zoo training: each evaluation its spec names
(:mod:`~sb3_npg.experiments.evaluations`: the final return with sampled and with mean actions; for the
robustness experiment the distance travelled under perturbations, :mod:`simplepol_envs.robustness`; for Table 1's
tasks the race, the mean-action return of every checkpoint, :mod:`~sb3_npg.experiments.race`), or only some of them
(``evaluate RUN --evaluations race``: the others' entries and files are kept).

Why after training and not the zoo's ``EvalCallback``: the paper's learning curves and Table 2 use the returns of
the training rollouts (TensorBoard's ``rollout/ep_rew_mean``), so periodic evaluations would only cost samples and
time; Table 1's "stoc" and "mean" columns are the final policy's, measured here on fresh seeded episodes with the
run's saved VecNormalize statistics (frozen). The results go to ``evaluation.json`` and, as ``final/*`` scalars at
the last training step, into the run's TensorBoard folder, where the report reads them. The race's learning curve
of the mean action is measured after training too, from the checkpoints the training writes anyway (to resume).
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from sb3_npg.experiments.context import EVAL_SEED, Context, frozen_env
from sb3_npg.experiments.evaluations import get_evaluation
from sb3_npg.experiments.layout import (
    EVALUATION_FILE,
    SPEC_FILE,
    model_path,
    read_json_object,
    vecnormalize_path,
    write_json,
)
from sb3_npg.experiments.resume import finished_spec, trained
from sb3_npg.experiments.spec import RunSpec, algorithm_class

if TYPE_CHECKING:
    from stable_baselines3.common.vec_env import VecEnv

__all__ = ["EVAL_SEED", "add_evaluations", "evaluate_run", "load_spec", "read_evaluation"]


def load_spec(run_dir: Path) -> RunSpec:
    """
    :param run_dir: the run's folder
    :return: the spec written when the run started
    """
    with open(run_dir / SPEC_FILE) as file:
        return RunSpec.from_dict(json.load(file))


def read_evaluation(run_dir: Path) -> dict[str, Any] | None:
    """
    :param run_dir: the run's folder
    :return: its ``evaluation.json``, or ``None`` when missing or unreadable
    """
    return read_json_object(run_dir / EVALUATION_FILE)


def add_evaluations(spec: RunSpec, names: Sequence[str]) -> RunSpec:
    """
    :param spec: a run
    :param names: evaluations
    :return: ``spec`` naming them too, after its own
    :raise ValueError: for an unknown evaluation, or one that does not apply to the run's env
    """
    added = []
    for name in names:
        if not get_evaluation(name).applies(spec.env_id):
            raise ValueError(f"The evaluation {name!r} does not apply to {spec.env_id}")
        if name not in spec.evaluations and name not in added:
            added.append(name)
    return dataclasses.replace(spec, evaluations=(*spec.evaluations, *added)) if added else spec


def evaluate_run(run_dir: str | Path, names: Sequence[str] | None = None) -> dict[str, Any]:
    """
    Evaluate the trained model of a run folder with each evaluation of its spec (their files, such as
    ``robustness.csv``, and TensorBoard ``final/*`` scalars) and write ``evaluation.json``, which lists them as
    ``evaluated``.

    :param run_dir: the run's folder (with ``spec.json`` and the zoo's outputs)
    :param names: evaluate only these (``None``: all of the spec's, ``evaluation.json`` written anew); one the spec
        does not name is added to ``spec.json`` once every evaluation succeeded (a failed one leaves ``spec.json``
        as it was); the entries of the others already in ``evaluation.json``, and their files, are kept
    :return: the evaluation: ``num_timesteps``, ``vecnormalize``, ``evaluated`` and the entries of each evaluation
    :raise ValueError: for an unknown evaluation or one that does not apply to the run's env
    """
    import torch as th

    from simplepol_envs.detection import check_algo
    from simplepol_envs.zoo_runs import zoo_run

    th.set_num_threads(1)
    run_dir = Path(run_dir)
    spec = load_spec(run_dir)
    previous: dict[str, Any] = {}
    if names is not None:
        before = spec
        spec = add_evaluations(spec, names)
        previous = read_evaluation(run_dir) or {}
        # An evaluation.json written before it listed its evaluations holds those of the run it finished (the
        # marker's spec; the runner may have rewritten spec.json since).
        finished = finished_spec(run_dir)
        made_with = before.evaluations if finished is None else finished.evaluations
        done = set(previous.get("evaluated", made_with if previous else ()))
        names = [name for name in spec.evaluations if name in names]
    else:
        done, names = set(), list(spec.evaluations)
    evaluations = [get_evaluation(name) for name in names]
    path = model_path(run_dir, spec)
    if not path.is_file():
        raise FileNotFoundError(f"No saved model at {path}")
    algorithm = algorithm_class(spec.algo)
    check_algo(str(path), algorithm)
    model = algorithm.load(str(path), device="cpu")
    if not trained(spec, run_dir):
        budget = f"{spec.n_timesteps} steps" + (f" or {spec.clock_s:g} s of clock" if spec.clock_s else "")
        raise RuntimeError(
            f"{path} was trained for {model.num_timesteps} steps, short of the {budget} asked for (an interrupted "
            "training saves its model too)"
        )
    statistics = vecnormalize_path(run_dir, spec)
    zoo = zoo_run(str(path))
    env_kwargs = {} if zoo is None else zoo.env_kwargs()

    def make_env(env_id: str) -> VecEnv:
        return frozen_env(env_id, statistics, env_kwargs)

    context = Context(spec, run_dir, model, make_env, normalized=statistics is not None, env_kwargs=env_kwargs)
    evaluation: dict[str, Any] = previous | {
        "num_timesteps": int(model.num_timesteps),
        "vecnormalize": statistics is not None,
    }
    for entry in evaluations:
        evaluation.update(entry.run(context))
    evaluation["evaluated"] = [name for name in spec.evaluations if name in done or name in names]
    if spec != load_spec(run_dir):  # evaluations added: named in spec.json only now that they succeeded
        write_json(run_dir / SPEC_FILE, spec.to_dict())
    write_json(run_dir / EVALUATION_FILE, evaluation)
    return evaluation
