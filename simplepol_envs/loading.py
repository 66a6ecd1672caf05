"""
Loading trained models for evaluation: any Stable-Baselines3 or sb3-contrib algorithm, or any other
class given as ``module:Class`` (e.g. ``sb3_npg:NPG``, imported only when asked for), from a model
``.zip`` or an rl-zoo run folder (``<log-folder>/<algo>/<env>_<n>/``), and the VecNormalize
statistics that an rl-zoo run saves next to its model.
"""

from __future__ import annotations

import argparse
import ast
import functools
import importlib
import importlib.metadata
import inspect
import json
import os
import re
import sys
import zipfile
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.on_policy_algorithm import OnPolicyAlgorithm
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

# Short names (lower case) of the algorithms that need no ``module:Class`` form: rl_zoo3's ``ALGOS`` (its
# folder names under ``logs/``).
ALGOS: dict[str, str] = {
    "a2c": "stable_baselines3:A2C",
    "ddpg": "stable_baselines3:DDPG",
    "dqn": "stable_baselines3:DQN",
    "ppo": "stable_baselines3:PPO",
    "sac": "stable_baselines3:SAC",
    "td3": "stable_baselines3:TD3",
    "ars": "sb3_contrib:ARS",
    "crossq": "sb3_contrib:CrossQ",
    "ppo_lstm": "sb3_contrib:RecurrentPPO",
    "qrdqn": "sb3_contrib:QRDQN",
    "tqc": "sb3_contrib:TQC",
    "trpo": "sb3_contrib:TRPO",
}

#: The entry point group in which a package can name its algorithms for ``--algo NAME`` and for rl-zoo run
#: folders ``logs/NAME/...`` (``NAME = package:Class``).
ENTRY_POINT_GROUP = "simplepol_envs.algorithms"

#: The entry point group in which a package names the function that finds the policies it ships (pretrained, as
#: package data): called as ``function(env_id, kind)`` (``kind`` one of :data:`PRETRAINED_KINDS`, or ``None`` for the
#: package's best one for that env), it returns the model file and its algorithm (``module:Class``), or raises a
#: ``ValueError`` that names what it ships. sb3-npg registers ``sb3_npg.pretrained:shipped_model``.
PRETRAINED_ENTRY_POINT_GROUP = "simplepol_envs.pretrained"
#: The kinds of shipped policy that ``--pretrained`` chooses between (sb3-npg's ``LinearPolicy`` and ``RFFPolicy``).
PRETRAINED_KINDS = ("linear", "rff")

# The packages whose algorithms are in ALGOS.
_KNOWN_PACKAGES = ("stable_baselines3", "sb3_contrib")
# An rl-zoo run folder: <env>_<n>, or <env>_<n>_<uuid> (train --uuid).
_RUN_FOLDER = re.compile(r"(?P<env>.+)_(?P<n>\d+)(?:_[0-9a-f]{8}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{12})?")


def _entry_point(name: str) -> str | None:
    """
    :param name: an algorithm name
    :return: the ``module:Class`` that an installed package registers for it in :data:`ENTRY_POINT_GROUP`, or ``None``
    """
    for entry_point in importlib.metadata.entry_points(group=ENTRY_POINT_GROUP, name=name.lower()):
        return entry_point.value
    return None


def pretrained_model(env_id: str, kind: str | None = None) -> tuple[str, str]:
    """
    The policy an installed package ships for an env (see :data:`PRETRAINED_ENTRY_POINT_GROUP`).

    :param env_id: the env id
    :param kind: one of :data:`PRETRAINED_KINDS`; ``None``: the best one shipped for that env
    :return: the model file and its algorithm (``module:Class``, for ``--algo``)
    :raise ValueError: when no installed package ships one, naming what they ship
    """
    if kind is not None and kind not in PRETRAINED_KINDS:
        raise ValueError(f"Unknown kind of policy {kind!r}: expected one of {', '.join(PRETRAINED_KINDS)}")
    providers = importlib.metadata.entry_points(group=PRETRAINED_ENTRY_POINT_GROUP)
    if not providers:
        raise ValueError(
            f"No installed package ships pretrained policies (none registers the entry point group "
            f"{PRETRAINED_ENTRY_POINT_GROUP!r}; sb3-npg does, once installed: pip install sb3-npg): pass --model"
        )
    errors = []
    for provider in providers:
        try:
            find = provider.load()
        except (ImportError, AttributeError) as error:
            errors.append(f"{provider.value} cannot be loaded ({error})")
            continue
        try:
            path, algo = find(env_id, kind)
        except ValueError as error:
            errors.append(str(error))
            continue
        return str(path), str(algo)
    raise ValueError("; ".join(errors))


def resolve_algo(name: str) -> type[BaseAlgorithm]:
    """
    The algorithm class for a short name (``"ppo"``, ``"TQC"``, a name of :data:`ENTRY_POINT_GROUP`) or a
    ``module:Class`` path.

    :param name: short name or ``module:Class``
    :return: the class
    """
    path = ALGOS.get(name.lower()) or _entry_point(name) or name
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


def read_zoo_file(path: str) -> dict[str, Any]:
    """
    Read an rl-zoo ``config.yml`` or ``args.yml``: an ``OrderedDict`` saved as a list of ``[key, value]`` pairs
    (without PyYAML, only the entries whose value fits on one line).

    :param path: the file
    :return: its entries (empty when the file is missing); values under other Python tags are ``None``
    :raise ValueError: when the file is not YAML
    """
    if not os.path.isfile(path):
        return {}
    with open(path) as file:
        text = file.read()
    try:
        import yaml
    except ImportError:
        pairs = re.findall(r"^[ \t]*(?:- )+(\S+)\n[ \t]+- (.*)$", text, flags=re.MULTILINE)
        pairs += re.findall(r"^(\w+): (.*)$", text, flags=re.MULTILINE)
        return {key: _yaml_scalar(value) for key, value in pairs}

    class Loader(yaml.SafeLoader):
        pass

    def ordered_dict(loader: yaml.SafeLoader, node: yaml.Node) -> dict[str, Any]:
        arguments = loader.construct_sequence(node, deep=True)
        return dict(arguments[0]) if arguments else {}

    Loader.add_constructor("tag:yaml.org,2002:python/object/apply:collections.OrderedDict", ordered_dict)
    Loader.add_multi_constructor("tag:yaml.org,2002:python/", lambda loader, suffix, node: None)
    try:
        content = yaml.load(text, Loader=Loader)  # a SafeLoader: no Python object is built
    except yaml.YAMLError as error:
        raise ValueError(f"Cannot read the rl-zoo file {path!r}: {error}") from error
    if isinstance(content, list) and all(isinstance(pair, list) and len(pair) == 2 for pair in content):
        content = dict(content)
    return dict(content) if isinstance(content, dict) else {}


def _yaml_scalar(text: str) -> Any:
    text = text.strip()
    if text.lower() in ("true", "false"):
        return text.lower() == "true"
    if text.lower() in ("null", "~", ""):
        return None
    if len(text) >= 2 and text[0] == text[-1] == "'":
        return text[1:-1].replace("''", "'")
    if len(text) >= 2 and text[0] == text[-1] == '"':
        return text[1:-1]
    try:
        return ast.literal_eval(text)
    except (ValueError, SyntaxError):
        return text


def normalizes_observations(setting: Any) -> bool:
    """
    Whether an rl-zoo ``normalize`` setting normalizes observations: ``true``, a dict or a dict's text, unless
    its ``norm_obs`` is false.

    :param setting: the value of ``normalize`` in ``config.yml``
    :return: ``True`` when the model was trained on normalized observations
    """
    if isinstance(setting, str):
        text = setting.strip()
        if text.lower() in ("", "false", "none", "null", "0"):
            return False
        if text.lower() == "true":
            return True
        try:
            setting = ast.literal_eval(text)
        except (ValueError, SyntaxError):  # e.g. dict(norm_obs=False, norm_reward=True)
            return re.search(r"norm_obs['\"]?\s*[=:]\s*False", text) is None
    if isinstance(setting, dict):
        return bool(setting.get("norm_obs", True))
    return bool(setting)


@dataclass(frozen=True)
class ZooRun:
    """
    An rl-zoo run folder, ``<log-folder>/<algo>/<env>_<n>/``: the model ``<env>.zip`` (``best_model.zip`` with
    evaluations, ``rl_model_<steps>_steps.zip`` checkpoints) and the ``<env>/`` folder with ``config.yml``,
    ``args.yml`` and, for a run with ``normalize``, ``vecnormalize.pkl``.

    :param folder: the run folder (absolute)
    :param algo: the zoo's algorithm name (``args.yml``'s ``algo``, else the name of the folder above the run)
    :param env_id: the id the run was trained on (from the folder's name, without a ``module:`` prefix)
    """

    folder: str
    algo: str
    env_id: str

    @property
    def stats_folder(self) -> str:
        """:return: the ``<env>/`` folder with the run's settings and statistics"""
        return os.path.join(self.folder, self.env_id)

    @property
    def vecnormalize_path(self) -> str:
        """:return: where rl-zoo saves the run's VecNormalize statistics"""
        return os.path.join(self.stats_folder, "vecnormalize.pkl")

    def normalize_setting(self) -> tuple[str | None, Any]:
        """
        :return: the file that says whether the run normalized (``config.yml``, else the ``-params`` in
            ``args.yml``) and its ``normalize`` value; ``(None, None)`` when neither says
        """
        config = os.path.join(self.stats_folder, "config.yml")
        settings = read_zoo_file(config)
        if "normalize" in settings:
            return config, settings["normalize"]
        arguments = os.path.join(self.stats_folder, "args.yml")
        hyperparams = read_zoo_file(arguments).get("hyperparams")
        if isinstance(hyperparams, dict) and "normalize" in hyperparams:
            return arguments, hyperparams["normalize"]
        return None, None

    def env_kwargs(self) -> dict[str, Any]:
        """
        :return: the ``gym.make`` arguments the run's env was made with, read as rl-zoo's ``enjoy`` reads them:
            ``args.yml``'s ``env_kwargs`` (``--env-kwargs``) when given, else ``config.yml``'s (the
            hyperparameters' ``env_kwargs``), else none
        :raise ValueError: when a file holds ``env_kwargs`` that are not a mapping
        """
        for name in ("args.yml", "config.yml"):
            path = os.path.join(self.stats_folder, name)
            value = read_zoo_file(path).get("env_kwargs")
            if value is None:
                continue
            if not isinstance(value, dict):
                raise ValueError(f"{path}: env_kwargs is {value!r}, expected a mapping of gym.make arguments")
            return dict(value)
        return {}


def zoo_run(path: str) -> ZooRun | None:
    """
    The rl-zoo run that a model belongs to.

    :param path: a run folder, or a model file in one
    :return: the run, or ``None`` when ``path`` is not in rl-zoo's layout (a folder ``<env>_<n>`` with an
        ``<env>/`` folder or an ``<env>.zip`` in it)
    """
    folder = os.path.abspath(path if os.path.isdir(path) else os.path.dirname(os.path.abspath(path)))
    match = _RUN_FOLDER.fullmatch(os.path.basename(folder))
    if match is None:
        return None
    env_id = match["env"]
    if not (os.path.isdir(os.path.join(folder, env_id)) or os.path.isfile(os.path.join(folder, f"{env_id}.zip"))):
        return None
    try:
        algo = read_zoo_file(os.path.join(folder, env_id, "args.yml")).get("algo")
    except ValueError:
        algo = None
    algo = str(algo or os.path.basename(os.path.dirname(folder)))
    return ZooRun(folder=folder, algo=algo.lower(), env_id=env_id)


def _saved_data(model_path: str) -> dict[str, Any]:
    with zipfile.ZipFile(model_path) as archive:
        return json.loads(archive.read("data"))


def _policy_package(data: dict[str, Any]) -> str:
    return str(data.get("policy_class", {}).get("__module__", "")).split(".")[0]


def _package_algorithms(package: str) -> dict[str, type[BaseAlgorithm]]:
    """
    :param package: the top-level package of a saved policy class
    :return: the algorithm classes it defines and exports, by ``package:Class`` (none for SB3 and sb3-contrib,
        whose algorithms are in :data:`ALGOS`, or when it cannot be imported)
    """
    if not package or package in _KNOWN_PACKAGES:
        return {}
    try:
        module = importlib.import_module(package)
    except ImportError:
        return {}
    found = {}
    for name in dir(module):
        value = getattr(module, name)
        if isinstance(value, type) and issubclass(value, BaseAlgorithm) and value.__module__.startswith(package):
            found[f"{package}:{name}"] = value
    return found


@functools.cache
def _hyperparameters(cls: type[BaseAlgorithm]) -> tuple[frozenset[str], frozenset[str]] | None:
    """
    What a model of ``cls`` saves: its own hyperparameters (the constructor arguments it adds to SB3's base
    classes and keeps under their names) and all the attributes that ``save`` writes at construction.

    :param cls: an algorithm class
    :return: ``(own, saved)``, or ``None`` when the class cannot be built without an env
    """
    policy = next(iter(getattr(cls, "policy_aliases", {}).values()), BasePolicy)  # the class may check it
    try:
        model = cls(policy=policy, env=None, device="cpu", _init_setup_model=False)
    except Exception:  # a class that needs more than this: no check
        return None
    saved = set(vars(model)) - set(model._excluded_save_params())
    base: set[str] = set()
    for klass in cls.__mro__:
        if klass in (BaseAlgorithm, OnPolicyAlgorithm, OffPolicyAlgorithm):
            base |= set(inspect.signature(klass.__init__).parameters)
    own = (set(inspect.signature(cls.__init__).parameters) - base) & saved
    return frozenset(own), frozenset(saved)


def _known_algorithms(data: dict[str, Any]) -> dict[str, type[BaseAlgorithm]]:
    """
    :param data: a saved model's data
    :return: the algorithms of :data:`ALGOS` and those of the saved policy's package, by ``--algo`` name
    """
    known = {}
    for name in ALGOS:
        try:
            known[name] = resolve_algo(name)
        except ValueError:  # an sb3-contrib without it
            continue
    return {**known, **_package_algorithms(_policy_package(data))}


def _fits(cls: type[BaseAlgorithm], saved: set[str], vocabulary: set[str]) -> bool:
    fitted = _hyperparameters(cls)
    return fitted is not None and fitted[0] <= saved and (saved & vocabulary) <= fitted[1]


def check_algo(model_path: str, cls: type[BaseAlgorithm]) -> None:
    """
    Fail clearly when a model zip was saved by another algorithm than ``cls`` (a zip does not name its class;
    its saved hyperparameters tell). It was when it holds a hyperparameter of a known algorithm (:data:`ALGOS`
    or one of the saved policy's package) that ``cls`` does not have, or when it lacks some of ``cls``'s own
    hyperparameters and another algorithm fits it. A zip of an older version of ``cls``, which lacks only its
    newer hyperparameters, passes.

    :param model_path: path of the ``.zip``
    :param cls: the class it is to be loaded with
    :raise ValueError: naming the hyperparameters that do not fit and the algorithms that fit
    """
    fitted = _hyperparameters(cls)
    if fitted is None:
        return
    own, attributes = fitted
    data = _saved_data(model_path)
    saved = set(data)
    known = _known_algorithms(data)
    vocabulary = set(own)
    for other in known.values():
        vocabulary |= (_hyperparameters(other) or (frozenset(), frozenset()))[0]
    foreign = sorted((saved & vocabulary) - attributes)
    missing = sorted(own - saved)
    fits = [name for name, other in known.items() if other is not cls and _fits(other, saved, vocabulary)]
    if not foreign and not (missing and fits):
        return
    detected = detect_algo(model_path)
    fits = [detected] if detected in fits else fits  # PPO, not also RecurrentPPO, for the zip of an MlpPolicy
    name = cls.__name__
    reasons = []
    if foreign:
        reasons.append(f"it has {', '.join(foreign)}, which {name} does not have")
    if missing:
        reasons.append(f"it lacks {name}'s {', '.join(missing)}")
    hint = f"it fits {' or '.join(fits)}: pass --algo {fits[0]}" if fits else "pass the --algo it was trained with"
    raise ValueError(
        f"{model_path!r} was not saved by {name} ({'; '.join(reasons)}); {hint}, or leave --algo out to detect it"
    )


def detect_algo(model_path: str) -> str | None:
    """
    Guess the algorithm of a saved model from its policy class, its saved hyperparameters and, for
    an rl-zoo run (``logs/<algo>/<env>_<n>/<env>.zip``), its folder.

    Actor-critic policies of ``stable_baselines3.common.policies`` are shared by PPO, A2C and TRPO;
    the saved hyperparameters tell them apart (any of them predicts the same actions). A zoo name that
    is not in :data:`ALGOS` (``npg``) is looked up in :data:`ENTRY_POINT_GROUP`, then among the algorithms of
    the package that defines the saved policy (``sb3_npg:NPG`` for a policy of ``sb3_npg.policies``); a
    model outside a zoo folder whose policy's package has one algorithm that fits it gets that one.

    :param model_path: path of the ``.zip``
    :return: a key of :data:`ALGOS`, a name of :data:`ENTRY_POINT_GROUP`, a ``module:Class`` path, or ``None``
        when unknown
    """
    data = _saved_data(model_path)
    module = str(data.get("policy_class", {}).get("__module__", ""))
    parts = module.split(".")
    if parts[0] in _KNOWN_PACKAGES and len(parts) > 1:
        if parts[1] in ALGOS:
            return parts[1]
        if module == "sb3_contrib.common.recurrent.policies":
            return "ppo_lstm"
        if module == "stable_baselines3.common.policies":
            if "clip_range" in data:
                return "ppo"
            return "trpo" if "cg_max_steps" in data else "a2c"
    run = zoo_run(model_path)
    above = os.path.basename(os.path.dirname(os.path.dirname(os.path.abspath(model_path))))
    name = run.algo if run is not None else above.lower()
    if name in ALGOS:
        return name
    package = _package_algorithms(parts[0])
    if run is not None:
        if _entry_point(name) is not None:
            return name
        named = [path for path in package if path.split(":")[1].lower() == name]
        if len(named) == 1:
            return named[0]
    saved = set(data)
    vocabulary = set().union(*((_hyperparameters(cls) or (frozenset(),))[0] for cls in package.values()))
    fitting = [path for path, cls in package.items() if _fits(cls, saved, vocabulary)]
    return fitting[0] if len(fitting) == 1 else None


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
        with zipfile.ZipFile(model_path) as archive:
            data = json.loads(archive.read("data"))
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


def add_model_arguments(
    parser: argparse.ArgumentParser | argparse._ArgumentGroup, vecnormalize: bool = True, many: bool = False
) -> None:
    """
    Add the options that say how to load a model: ``--algo``, ``--vecnormalize`` and ``--no-vecnormalize``.

    :param parser: a command line's parser, or one of its argument groups
    :param vecnormalize: add ``--vecnormalize``
    :param many: for a command of several models: ``--algo`` and ``--vecnormalize`` take one value or one per model
    """
    nargs, each = ("+", " (one, or one per model)") if many else (None, "")
    parser.add_argument(
        "--algo", nargs=nargs, help=f"ppo, sac, ... or module:Class such as sb3_npg:NPG{each} (default: detected)"
    )
    if vecnormalize:
        parser.add_argument(
            "--vecnormalize", nargs=nargs, help=f"VecNormalize .pkl{each} (default: found beside the model)"
        )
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
