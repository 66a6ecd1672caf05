"""
Loading trained models for evaluation: any Stable-Baselines3 or sb3-contrib algorithm, or any other class given as
``module:Class`` (see :mod:`simplepol_envs.algorithms`), from a model ``.zip`` or an rl-zoo run folder
(``<log-folder>/<algo>/<env>_<n>/``), its algorithm detected when not given (see :mod:`simplepol_envs.detection`);
and the policy function that evaluations run; :func:`load_for_evaluation` loads a model with the VecNormalize
statistics it is evaluated with (see :mod:`simplepol_envs.vecnormalize`).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.vec_env import VecNormalize

import simplepol_envs
from simplepol_envs.algorithms import ALGOS, ENTRY_POINT_GROUP, resolve_algo
from simplepol_envs.detection import check_algo, detect_algo
from simplepol_envs.model_zip import check_intact
from simplepol_envs.vecnormalize import resolve_vecnormalize
from simplepol_envs.zoo_runs import zoo_run


def load_model(model_path: str, algo: str | None = None, device: str = "cpu", check: bool = True) -> BaseAlgorithm:
    """
    Load a saved model.

    :param model_path: path of the ``.zip`` (the suffix may be left out)
    :param algo: short name or ``module:Class``; ``None`` detects it (see :func:`detect_algo`)
    :param device: torch device
    :param check: refuse a zip saved by another algorithm than ``algo`` (see :func:`check_algo`)
    :return: the model
    """
    if not os.path.exists(model_path) and os.path.exists(model_path + ".zip"):
        model_path += ".zip"
    if not os.path.isfile(model_path):
        raise ValueError(f"Model file {model_path!r} does not exist")
    check_intact(model_path)
    if algo is None:
        algo = detect_algo(model_path)
        if algo is None:
            run = zoo_run(model_path)
            if run is not None and run.algo not in ALGOS:
                raise ValueError(
                    f"Cannot tell the algorithm of {model_path!r}: its rl-zoo folder names {run.algo!r}, which is "
                    f"neither one of {sorted(ALGOS)}, nor registered in the entry point group {ENTRY_POINT_GROUP!r}, "
                    "nor a class of the package of its policy: pass --algo module:Class (such as sb3_npg:NPG)"
                )
            raise ValueError(
                f"Cannot tell the algorithm of {model_path!r}: pass --algo with one of {sorted(ALGOS)} "
                "or a module:Class path such as sb3_npg:NPG"
            )
    cls = resolve_algo(algo)
    if check:
        check_algo(model_path, cls)
    return cls.load(model_path, device=device)


def model_file(model: str, env_id: str) -> str:
    """
    The model file meant by a ``--model`` argument: a folder (an rl-zoo run ``logs/<algo>/<env>_<n>/``) means
    its ``<env>.zip`` (the env of the run's name, else ``env_id``), else its ``best_model.zip``; anything else
    is taken as it is.

    :param model: a model ``.zip`` or a zoo run folder
    :param env_id: the env id (a ``module:`` prefix is ignored)
    :return: the path of the model file
    :raise ValueError: for a folder without any of these files
    """
    if not os.path.isdir(model):
        return model
    run = zoo_run(model)
    names = ([run.env_id] if run is not None else []) + [env_id.split(":")[-1]]
    candidates = list(dict.fromkeys([os.path.join(model, f"{name}.zip") for name in names]))
    candidates.append(os.path.join(model, "best_model.zip"))
    for candidate in candidates:
        if os.path.isfile(candidate):
            return candidate
    raise ValueError(f"No model in the folder {model!r}: looked for {', '.join(candidates)}")


def check_spaces(model: BaseAlgorithm, env: gym.Env, model_name: str = "model", env_name: str = "env") -> None:
    """
    Fail clearly when a model cannot act in an env.

    :param model: the model
    :param env: the env
    :param model_name: name of the model in the message
    :param env_name: name of the env in the message
    """
    model_obs, env_obs = model.observation_space, env.observation_space
    if getattr(model_obs, "shape", None) != getattr(env_obs, "shape", None):
        raise ValueError(f"Observation space mismatch: {model_name} expects {model_obs} but {env_name} gives {env_obs}")
    model_act, env_act = model.action_space, env.action_space
    if getattr(model_act, "shape", None) != getattr(env_act, "shape", None):
        raise ValueError(f"Action space mismatch: {model_name} acts in {model_act} but {env_name} takes {env_act}")


def policy_fn(model: BaseAlgorithm, vec_normalize: VecNormalize | None, deterministic: bool) -> Callable[[Any], Any]:
    """
    A function from a raw observation to an action.

    :param model: the model
    :param vec_normalize: observation statistics, or ``None``
    :param deterministic: use the mean action
    :return: ``obs -> action``
    """

    def act(obs: Any) -> Any:
        if vec_normalize is not None:
            obs = vec_normalize.normalize_obs(obs)
        action, _ = model.predict(obs, deterministic=deterministic)
        return action

    return act


@dataclass(frozen=True)
class EvaluatedModel:
    """
    A model loaded for evaluation, with the VecNormalize statistics it is evaluated with.

    :param path: its model file
    :param model: the model
    :param statistics: the file of its statistics, or ``None``
    :param vec_normalize: the statistics, or ``None``
    :param env: the env it acts in, checked to fit it, when one was asked for
    """

    path: str
    model: BaseAlgorithm
    statistics: str | None
    vec_normalize: VecNormalize | None
    env: gym.Env | None = None

    def __str__(self) -> str:
        return f"{self.path} ({type(self.model).__name__}), VecNormalize: {self.statistics}"

    def policy(self, deterministic: bool) -> Callable[[Any], Any]:
        """
        :param deterministic: use the mean action
        :return: ``obs -> action`` on raw observations (see :func:`policy_fn`)
        """
        return policy_fn(self.model, self.vec_normalize, deterministic)


def load_for_evaluation(
    model: str,
    env_id: str,
    algo: str | None = None,
    vecnormalize: str | None = None,
    search: bool = True,
    env_kwargs: Mapping[str, Any] | None = None,
    make_env: Callable[[], gym.Env] | None = None,
) -> EvaluatedModel:
    """
    Load a model as the simplepol commands evaluate it: the file ``--model`` means (:func:`model_file`), loaded with
    ``--algo`` (:func:`load_model`), the env it is to act in made and checked to fit it (:func:`check_spaces`), then
    its VecNormalize statistics (:func:`resolve_vecnormalize`).

    :param model: a model ``.zip`` or an rl-zoo run folder
    :param env_id: the env id it is evaluated on
    :param algo: short name or ``module:Class``; ``None`` detects it
    :param vecnormalize: a ``.pkl`` file named on the command line, or ``None``
    :param search: look for statistics beside the model when ``vecnormalize`` is ``None`` (``--no-vecnormalize``
        turns it off)
    :param env_kwargs: the ``gym.make`` arguments of the env, whose spaces the statistics must fit
    :param make_env: builds the env the model is to act in (``None``: none is made here)
    :return: the model, its statistics and the env
    """
    path = model_file(model, env_id)
    loaded = load_model(path, algo)
    env = None
    if make_env is not None:
        env = make_env()
        check_spaces(loaded, env, model_name=path, env_name=env_id)
    kwargs = dict(env_kwargs or {})
    statistics, vec_normalize = resolve_vecnormalize(
        path, env_id, lambda: simplepol_envs.make(env_id, **kwargs), vecnormalize, search=search
    )
    return EvaluatedModel(path, loaded, statistics, vec_normalize, env)
