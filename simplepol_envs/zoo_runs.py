"""
rl-zoo run folders, ``<log-folder>/<algo>/<env>_<n>/``: the run a model belongs to (:func:`zoo_run`) and what
its ``config.yml`` and ``args.yml`` say (:func:`read_zoo_file`), read without rl_zoo3.
"""

from __future__ import annotations

import ast
import os
import re
from dataclasses import dataclass
from typing import Any

# An rl-zoo run folder: <env>_<n>, or <env>_<n>_<uuid> (train --uuid).
_RUN_FOLDER = re.compile(r"(?P<env>.+)_(?P<n>\d+)(?:_[0-9a-f]{8}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{12})?")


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
