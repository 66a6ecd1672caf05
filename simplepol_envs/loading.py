"""
Loading trained models for evaluation: any Stable-Baselines3 or sb3-contrib algorithm, or any other
class given as ``module:Class`` (e.g. ``sb3_npg:NPG``, imported only when asked for), and the
VecNormalize statistics that an rl-zoo run saves next to its model.
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import zipfile
from collections.abc import Callable
from typing import Any

import gymnasium as gym
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

# Short names (lower case) of the algorithms that need no ``module:Class`` form.
ALGOS: dict[str, str] = {
    "a2c": "stable_baselines3:A2C",
    "ddpg": "stable_baselines3:DDPG",
    "dqn": "stable_baselines3:DQN",
    "ppo": "stable_baselines3:PPO",
    "sac": "stable_baselines3:SAC",
    "td3": "stable_baselines3:TD3",
    "ars": "sb3_contrib:ARS",
    "crossq": "sb3_contrib:CrossQ",
    "qrdqn": "sb3_contrib:QRDQN",
    "tqc": "sb3_contrib:TQC",
    "trpo": "sb3_contrib:TRPO",
}


def resolve_algo(name: str) -> type[BaseAlgorithm]:
    """
    The algorithm class for a short name (``"ppo"``, ``"TQC"``, ...) or a ``module:Class`` path.

    :param name: short name or ``module:Class``
    :return: the class
    """
    path = ALGOS.get(name.lower(), name)
    if ":" not in path:
        raise ValueError(f"Unknown algorithm {name!r}: use one of {sorted(ALGOS)} or the form module:Class")
    module_name, class_name = path.split(":", 1)
    try:
        module = importlib.import_module(module_name)
    except ImportError as error:
        raise ValueError(f"Cannot import module {module_name!r} for algorithm {name!r}: {error}") from error
    cls = getattr(module, class_name, None)
    if not (isinstance(cls, type) and issubclass(cls, BaseAlgorithm)):
        raise ValueError(f"{path!r} is not a Stable-Baselines3 algorithm class")
    return cls


def detect_algo(model_path: str) -> str | None:
    """
    Guess the algorithm of a saved model from its policy class, its saved hyperparameters and, for
    an rl-zoo run (``logs/<algo>/<env>_<n>/<env>.zip``), its folder.

    Actor-critic policies of ``stable_baselines3.common.policies`` are shared by PPO, A2C and TRPO;
    the saved hyperparameters tell them apart (any of them predicts the same actions).

    :param model_path: path of the ``.zip``
    :return: a key of :data:`ALGOS`, or ``None`` when unknown
    """
    with zipfile.ZipFile(model_path) as archive:
        data = json.loads(archive.read("data"))
    module = str(data.get("policy_class", {}).get("__module__", ""))
    parts = module.split(".")
    if parts[0] in ("stable_baselines3", "sb3_contrib") and len(parts) > 1:
        if parts[1] in ALGOS:
            return parts[1]
        if module == "stable_baselines3.common.policies":
            if "clip_range" in data:
                return "ppo"
            return "trpo" if "cg_max_steps" in data else "a2c"
    folder = os.path.basename(os.path.dirname(os.path.dirname(os.path.abspath(model_path)))).lower()
    return folder if folder in ALGOS else None


def load_model(model_path: str, algo: str | None = None, device: str = "cpu") -> BaseAlgorithm:
    """
    Load a saved model.

    :param model_path: path of the ``.zip`` (the suffix may be left out)
    :param algo: short name or ``module:Class``; ``None`` detects it (see :func:`detect_algo`)
    :param device: torch device
    :return: the model
    """
    if not os.path.exists(model_path) and os.path.exists(model_path + ".zip"):
        model_path += ".zip"
    if not os.path.isfile(model_path):
        raise ValueError(f"Model file {model_path!r} does not exist")
    try:
        with zipfile.ZipFile(model_path) as archive:
            intact = archive.testzip() is None and "data" in archive.namelist()
    except (OSError, zipfile.BadZipFile, EOFError):
        intact = False
    if not intact:
        raise ValueError(f"Model file {model_path!r} is not an intact SB3 model zip (truncated or damaged?)")
    if algo is None:
        algo = detect_algo(model_path)
        if algo is None:
            raise ValueError(
                f"Cannot tell the algorithm of {model_path!r}: pass --algo with one of {sorted(ALGOS)} "
                "or a module:Class path such as sb3_npg:NPG"
            )
    return resolve_algo(algo).load(model_path, device=device)


def model_file(model: str, env_id: str) -> str:
    """
    The model file meant by a ``--model`` argument: a zoo run folder (``logs/<algo>/<env>_<n>/``)
    means the ``<env>.zip`` in it; anything else is taken as it is.

    :param model: a model ``.zip`` or a zoo run folder
    :param env_id: the env id (a ``module:`` prefix is ignored)
    :return: the path of the model file
    """
    if os.path.isdir(model):
        return os.path.join(model, f"{env_id.split(':')[-1]}.zip")
    return model


def find_vecnormalize(model_path: str, env_id: str) -> str | None:
    """
    VecNormalize statistics saved with a model: ``vecnormalize.pkl`` next to it, or in the ``<env>/``
    subfolder where rl-zoo saves it (``logs/<algo>/<env>_<n>/<env>/vecnormalize.pkl``).

    :param model_path: path of the model's ``.zip``
    :param env_id: the env id (a ``module:`` prefix is ignored)
    :return: the path, or ``None``
    """
    folder = os.path.dirname(os.path.abspath(model_path))
    names = {env_id, env_id.split(":")[-1], os.path.splitext(os.path.basename(model_path))[0]}
    candidates = [os.path.join(folder, "vecnormalize.pkl")]
    candidates += [os.path.join(folder, name, "vecnormalize.pkl") for name in sorted(names)]
    return next((path for path in candidates if os.path.isfile(path)), None)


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
        vec_normalize = VecNormalize.load(path, DummyVecEnv([make_env]))
    except (AssertionError, ValueError) as error:
        raise ValueError(f"VecNormalize statistics {path!r} do not fit the environment: {error}") from error
    vec_normalize.training = False
    vec_normalize.norm_reward = False
    return vec_normalize


def resolve_vecnormalize(
    model_path: str,
    env_id: str,
    make_env: Callable[[], gym.Env],
    path: str | None = None,
    search: bool = True,
) -> tuple[str | None, VecNormalize | None]:
    """
    The VecNormalize statistics to evaluate a model with: the file ``path`` when given, else the one
    found beside the model (see :func:`find_vecnormalize`) unless ``search`` is off.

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
        return None, None
    return path, load_vecnormalize(path, make_env)


def add_model_arguments(parser: argparse.ArgumentParser, vecnormalize: bool = True) -> None:
    """
    Add the options that say how to load a model: ``--algo``, ``--vecnormalize`` and ``--no-vecnormalize``.

    :param parser: a command line's parser
    :param vecnormalize: add ``--vecnormalize`` (a command that takes several models may leave it out)
    """
    parser.add_argument("--algo", help="ppo, sac, ... or module:Class such as sb3_npg:NPG (default: detected)")
    if vecnormalize:
        parser.add_argument("--vecnormalize", help="VecNormalize .pkl (default: found beside the model)")
    parser.add_argument("--no-vecnormalize", action="store_true", help="do not look for VecNormalize files")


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
