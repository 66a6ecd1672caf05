"""
Evaluation of a trained run, after its zoo training: each evaluation its spec names
(:mod:`~sb3_npg.experiments.evaluations`: the final return with sampled and with mean actions, and for the
robustness experiment the distance travelled under perturbations, :mod:`simplepol_envs.robustness`).

Why after training and not the zoo's ``EvalCallback``: the paper's learning curves and Table 2 use the returns of
the training rollouts (TensorBoard's ``rollout/ep_rew_mean``), so periodic evaluations would only cost samples and
time; Table 1's "stoc" and "mean" columns are the final policy's, measured here on fresh seeded episodes with the
run's saved VecNormalize statistics (frozen). The results go to ``evaluation.json`` and, as ``final/*`` scalars at
the last training step, into the run's TensorBoard folder, where the report reads them.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from sb3_npg.experiments.evaluations import EVAL_SEED, Context, get_evaluation
from sb3_npg.experiments.grid import RunSpec, algorithm_class
from sb3_npg.experiments.layout import EVALUATION_FILE, SPEC_FILE, model_path, vecnormalize_path, write_json

__all__ = ["EVAL_SEED", "evaluate_run", "load_spec"]


def load_spec(run_dir: Path) -> RunSpec:
    """
    :param run_dir: the run's folder
    :return: the spec written when the run started
    """
    with open(run_dir / SPEC_FILE) as file:
        return RunSpec.from_dict(json.load(file))


def evaluate_run(run_dir: str | Path) -> dict[str, Any]:
    """
    Evaluate the trained model of a run folder with each evaluation of its spec (their files, such as
    ``robustness.csv``, and TensorBoard ``final/*`` scalars) and write ``evaluation.json``.

    :param run_dir: the run's folder (with ``spec.json`` and the zoo's outputs)
    :return: the evaluation: ``num_timesteps``, ``vecnormalize`` and the entries of each evaluation
    """
    import torch as th
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    import simplepol_envs
    from simplepol_envs.loading import check_algo, load_vecnormalize

    th.set_num_threads(1)
    run_dir = Path(run_dir)
    spec = load_spec(run_dir)
    evaluations = [get_evaluation(name) for name in spec.evaluations]
    path = model_path(run_dir, spec)
    if not path.is_file():
        raise FileNotFoundError(f"No saved model at {path}")
    algorithm = algorithm_class(spec.algo)
    check_algo(str(path), algorithm)
    model = algorithm.load(str(path), device="cpu")
    if model.num_timesteps < spec.n_timesteps:
        raise RuntimeError(
            f"{path} was trained for {model.num_timesteps} steps, fewer than the {spec.n_timesteps} asked for "
            "(an interrupted training saves its model too)"
        )
    statistics = vecnormalize_path(run_dir, spec)

    def make_env(env_id: str) -> DummyVecEnv | VecNormalize:
        def make() -> Monitor:
            return Monitor(simplepol_envs.make(env_id))

        return DummyVecEnv([make]) if statistics is None else load_vecnormalize(str(statistics), make)

    context = Context(spec, run_dir, model, make_env, normalized=statistics is not None)
    evaluation: dict[str, Any] = {"num_timesteps": int(model.num_timesteps), "vecnormalize": statistics is not None}
    for entry in evaluations:
        evaluation.update(entry.run(context))
    write_json(run_dir / EVALUATION_FILE, evaluation)
    return evaluation
