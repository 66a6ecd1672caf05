"""
The VecNormalize statistics a model is evaluated with: where they are saved beside a model or in its rl-zoo run
folder (:func:`find_vecnormalize`), loading them for evaluation, and what to say when a model has none
(:func:`resolve_vecnormalize`).
"""

from __future__ import annotations

import os
import pickle
import re
import sys
import zipfile
from collections.abc import Callable

import gymnasium as gym
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

from simplepol_envs.model_zip import saved_data
from simplepol_envs.zoo_runs import normalizes_observations, zoo_run


def vecnormalize_candidates(model_path: str, env_id: str) -> list[str]:
    """
    Where VecNormalize statistics saved with a model may be, in order: ``rl_model_vecnormalize_<steps>_steps.pkl``
    beside a checkpoint ``rl_model_<steps>_steps.zip``, ``vecnormalize.pkl`` beside the model, and
    ``vecnormalize.pkl`` in the ``<env>/`` subfolder where rl-zoo saves it
    (``logs/<algo>/<env>_<n>/<env>/vecnormalize.pkl``, ``<env>`` the run's env, ``env_id`` or the model's name).

    :param model_path: path of the model's ``.zip``
    :param env_id: the env id (a ``module:`` prefix is ignored)
    :return: the paths
    """
    folder = os.path.dirname(os.path.abspath(model_path))
    stem = os.path.splitext(os.path.basename(model_path))[0]
    candidates = []
    checkpoint = re.fullmatch(r"rl_model_(\d+)_steps", stem)
    if checkpoint is not None:
        candidates.append(os.path.join(folder, f"rl_model_vecnormalize_{checkpoint[1]}_steps.pkl"))
    candidates.append(os.path.join(folder, "vecnormalize.pkl"))
    run = zoo_run(model_path)
    names = ([run.env_id] if run is not None else []) + sorted({env_id, env_id.split(":")[-1], stem})
    candidates += [os.path.join(folder, name, "vecnormalize.pkl") for name in names]
    return list(dict.fromkeys(candidates))


def find_vecnormalize(model_path: str, env_id: str) -> str | None:
    """
    VecNormalize statistics saved with a model (see :func:`vecnormalize_candidates`).

    :param model_path: path of the model's ``.zip``
    :param env_id: the env id (a ``module:`` prefix is ignored)
    :return: the path, or ``None``
    """
    return next((path for path in vecnormalize_candidates(model_path, env_id) if os.path.isfile(path)), None)


def load_vecnormalize(path: str, make_env: Callable[[], gym.Env]) -> VecNormalize:
    """
    Load VecNormalize statistics for evaluation (no updates, rewards not normalized).

    :param path: the ``.pkl`` file
    :param make_env: builds the env the statistics belong to (only its spaces are used)
    :return: the VecNormalize wrapper; call its ``normalize_obs`` on raw observations
    """
    if not os.path.isfile(path):
        raise ValueError(f"VecNormalize file {path!r} does not exist")
    try:
        with open(path, "rb") as file:
            statistics = pickle.load(file)
    except Exception as error:  # any garbage: pickle raises many kinds
        raise ValueError(
            f"VecNormalize file {path!r} cannot be read ({type(error).__name__}: {error}): expected the .pkl that "
            "VecNormalize.save writes (the zoo's <run>/<env>/vecnormalize.pkl)"
        ) from error
    if not isinstance(statistics, VecNormalize):
        raise ValueError(f"VecNormalize file {path!r} holds a {type(statistics).__name__}, not VecNormalize statistics")
    try:
        vec_normalize = VecNormalize.load(path, DummyVecEnv([make_env]))
    except (AssertionError, ValueError) as error:
        raise ValueError(f"VecNormalize statistics {path!r} do not fit the environment: {error}") from error
    vec_normalize.training = False
    vec_normalize.norm_reward = False
    return vec_normalize


def normalizes_inside(model_path: str) -> bool:
    """
    :param model_path: path of a saved SB3 model (``.zip``)
    :return: whether its policy normalizes observations itself (``normalize_observations: true`` in the saved
        ``policy_kwargs``, as sb3-npg's policies record it), so that no VecNormalize statistics are expected
    """
    try:
        data = saved_data(model_path)
    except (OSError, KeyError, ValueError, zipfile.BadZipFile):
        return False
    policy_kwargs = data.get("policy_kwargs")
    return isinstance(policy_kwargs, dict) and policy_kwargs.get("normalize_observations") is True


def check_raw_observations(model_path: str, env_id: str, search: bool = True) -> None:
    """
    Say so when a model is to be evaluated on raw observations: an error for a model of an rl-zoo run that
    normalized them (its ``config.yml`` says ``normalize``) whose statistics are missing; a warning on stderr
    for a model without statistics beside it (legitimate for a policy that normalizes inside itself or was
    trained on raw observations); nothing for a zoo run that did not normalize.

    :param model_path: path of the model's ``.zip``
    :param env_id: the env id
    :param search: whether the statistics were looked for (``False``: ``--no-vecnormalize``, only a warning)
    :raise ValueError: naming the missing statistics file
    """
    run = zoo_run(model_path)
    source, setting = run.normalize_setting() if run is not None else (None, None)
    if source is not None and normalizes_observations(setting):
        trained = f"{model_path!r} was trained on normalized observations ({source} says normalize: {setting!r})"
        if search:
            raise ValueError(
                f"{trained}, but its VecNormalize statistics {run.vecnormalize_path!r} are missing: copy them there "
                "or pass --vecnormalize FILE (--no-vecnormalize evaluates it on raw observations)"
            )
        print(f"warning: {trained}; --no-vecnormalize evaluates it on raw observations", file=sys.stderr)
    elif source is None and search and not normalizes_inside(model_path):
        looked = ", ".join(vecnormalize_candidates(model_path, env_id))
        print(
            f"warning: no VecNormalize statistics for {model_path!r} (looked for {looked}): it is evaluated on raw "
            "observations; pass --vecnormalize FILE if it was trained with VecNormalize, --no-vecnormalize to "
            "silence this warning",
            file=sys.stderr,
        )


def resolve_vecnormalize(
    model_path: str,
    env_id: str,
    make_env: Callable[[], gym.Env],
    path: str | None = None,
    search: bool = True,
) -> tuple[str | None, VecNormalize | None]:
    """
    The VecNormalize statistics to evaluate a model with: the file ``path`` when given, else the one
    found beside the model (see :func:`find_vecnormalize`) unless ``search`` is off. Without any,
    :func:`check_raw_observations` fails for a zoo run that normalized and warns for a bare model.

    :param model_path: path of the model's ``.zip``
    :param env_id: the env id
    :param make_env: builds the env the statistics belong to (see :func:`load_vecnormalize`)
    :param path: a ``.pkl`` file named on the command line, or ``None``
    :param search: look beside the model when ``path`` is ``None`` (``--no-vecnormalize`` turns it off)
    :return: the file (``None`` when there is none) and its statistics (``None`` likewise)
    """
    if path is None and search:
        path = find_vecnormalize(model_path, env_id)
    if path is None:
        check_raw_observations(model_path, env_id, search)
        return None, None
    return path, load_vecnormalize(path, make_env)
