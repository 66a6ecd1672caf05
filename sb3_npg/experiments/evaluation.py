"""
Evaluation of a trained run, after its zoo training: the final return with sampled and with mean actions, and
for the robustness experiment the distance travelled under perturbations (:mod:`simplepol_envs.robustness`).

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

import numpy as np

from sb3_npg.experiments.grid import RunSpec, algorithm_class
from sb3_npg.experiments.layout import (
    EVALUATION_FILE,
    ROBUSTNESS_FILE,
    SPEC_FILE,
    TENSORBOARD_FOLDER,
    event_folder,
    model_path,
    vecnormalize_path,
    write_json,
)

#: Seed of the first evaluation episode is ``EVAL_SEED + run seed`` (training episodes use other seeds).
EVAL_SEED = 10_000


def load_spec(run_dir: Path) -> RunSpec:
    """
    :param run_dir: the run's folder
    :return: the spec written when the run started
    """
    with open(run_dir / SPEC_FILE) as file:
        return RunSpec.from_dict(json.load(file))


def evaluate_run(run_dir: str | Path) -> dict[str, Any]:
    """
    Evaluate the trained model of a run folder and write ``evaluation.json``, TensorBoard ``final/*`` scalars and,
    for robustness runs, ``robustness.csv``.

    :param run_dir: the run's folder (with ``spec.json`` and the zoo's outputs)
    :return: the evaluation
    """
    import torch as th
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.logger import configure
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    import simplepol_envs
    from simplepol_envs.loading import check_algo, load_vecnormalize
    from simplepol_envs.robustness import evaluate_robustness

    th.set_num_threads(1)
    run_dir = Path(run_dir)
    spec = load_spec(run_dir)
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

    evaluation: dict[str, Any] = {"num_timesteps": int(model.num_timesteps), "vecnormalize": statistics is not None}
    env = make_env(spec.env_id)
    for mode, deterministic in (("stoc", False), ("mean", True)):
        env.seed(EVAL_SEED + spec.seed)
        returns, lengths = evaluate_policy(
            model, env, n_eval_episodes=spec.eval_episodes, deterministic=deterministic, return_episode_rewards=True
        )
        evaluation[mode] = {
            "returns": [float(value) for value in returns],
            "lengths": [int(value) for value in lengths],
            "return_mean": float(np.mean(returns)),
            "return_std": float(np.std(returns)),
            "length_mean": float(np.mean(lengths)),
        }
    env.close()

    if spec.robustness_env is not None:
        episodes = evaluate_robustness(
            model,
            spec.robustness_env,
            n_episodes=spec.robustness_episodes,
            seed=EVAL_SEED,
            vec_normalize=make_env(spec.robustness_env) if statistics is not None else None,
        )
        episodes.to_csv(run_dir / ROBUSTNESS_FILE, index=False)
        evaluation["robustness_env"] = spec.robustness_env

    folder = event_folder(run_dir)
    if folder is None:
        raise FileNotFoundError(f"No TensorBoard events under {run_dir / TENSORBOARD_FOLDER}")
    logger = configure(str(folder), ["tensorboard"])
    for mode in ("stoc", "mean"):
        logger.record(f"final/return_{mode}", evaluation[mode]["return_mean"])
        logger.record(f"final/return_{mode}_std", evaluation[mode]["return_std"])
        logger.record(f"final/length_{mode}", evaluation[mode]["length_mean"])
    logger.dump(step=int(model.num_timesteps))
    logger.close()
    write_json(run_dir / EVALUATION_FILE, evaluation)
    return evaluation
