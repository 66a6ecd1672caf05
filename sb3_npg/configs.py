"""
The shipped rl-zoo configs (``npg_linear.yml``, ``npg_rff.yml``, ``trpo.yml``, ``ppo.yml``; ``ars.yml`` and ``sac.yml``
for the race on the clock's three tasks): package data, read with
:mod:`importlib.resources` so that an installed wheel has them as well as a source checkout.

The files live once, in ``sb3_npg/zoo_configs/`` (shipped by ``package_data`` in setup.cfg); the repository's
top-level ``zoo_configs`` is a symbolic link to that folder, so that ``-conf zoo_configs/npg_rff.yml`` works from
the repository root as the zoo's users expect.
"""

from __future__ import annotations

import atexit
from collections.abc import Mapping
from contextlib import ExitStack
from functools import cache
from importlib.resources import as_file, files
from pathlib import Path
from typing import TYPE_CHECKING, Any

import yaml

import simplepol_envs

if TYPE_CHECKING:
    from importlib.resources.abc import Traversable

#: The folder of the shipped configs, inside the installed package.
CONFIGS: Traversable = files("sb3_npg") / "zoo_configs"
#: What ``train --algo npg`` reads when no ``-conf`` is given.
DEFAULT_CONFIG = "npg_linear.yml"

# Files that as_file had to extract (a package that is not a plain folder) stay until the process ends.
_extracted = ExitStack()
atexit.register(_extracted.close)


def config_names() -> list[str]:
    """:return: the file names of the shipped configs"""
    return sorted(entry.name for entry in CONFIGS.iterdir() if entry.name.endswith(".yml"))


def _resource(name: str) -> Traversable:
    resource = CONFIGS / name
    if not resource.is_file():
        raise ValueError(f"sb3_npg ships no config {name!r}: expected one of {', '.join(config_names())}")
    return resource


def config_file(name: str) -> Path:
    """
    :param name: a shipped config's file name, e.g. ``"npg_rff.yml"``
    :return: its path on disk (to hand to the zoo's ``-conf``)
    :raise ValueError: when there is no such config
    """
    return _extracted.enter_context(as_file(_resource(name)))


@cache
def read_config(name: str) -> dict[str, dict[str, Any]]:
    """
    :param name: a shipped config's file name
    :return: the YAML file, env id -> hyperparameters
    :raise ValueError: when there is no such config
    """
    return yaml.safe_load(_resource(name).read_text())


class ConfigError(ValueError):
    """A config file or hyperparameter the zoo cannot train with; its message names the value and what to do."""


def check_config_file(path: str | Path, env_id: str | None = None) -> dict[str, Any]:
    """
    Read an rl-zoo YAML config as the zoo will (``yaml.safe_load``), failing clearly where the zoo would fail with a
    traceback: a missing file, YAML that does not parse, an empty file or one that is not ``env id -> hyperparameters``.

    :param path: the ``-conf`` file (``.yml`` or ``.yaml``)
    :param env_id: the env to train; its entry, when present, must be a mapping too
    :return: the config, env id -> hyperparameters
    :raise ConfigError: naming the file and what is wrong with it
    """
    try:
        with open(path) as file:  # read from the file, so that YAML's errors name it
            config = yaml.safe_load(file)
    except OSError as error:
        raise ConfigError(f"-conf {path}: cannot read it ({error.strerror or error})") from None
    except yaml.YAMLError as error:
        raise ConfigError(f"-conf {path} is not valid YAML: {error}") from None
    example = "e.g. `Hopper-v5: {n_steps: 4096, ...}`"
    if config is None:
        raise ConfigError(f"-conf {path} is empty: expected env ids mapped to hyperparameters ({example})")
    if not isinstance(config, Mapping):
        raise ConfigError(
            f"-conf {path} is a YAML {type(config).__name__}, not env ids mapped to hyperparameters ({example})"
        )
    if env_id is not None and env_id in config and not isinstance(config[env_id], Mapping):
        raise ConfigError(f"-conf {path}: the entry {env_id} is {config[env_id]!r}, not a mapping of hyperparameters")
    return dict(config)


def entry_source(config: Mapping[str, Any], env_id: str) -> str | None:
    """
    Which entry of a config a task trains with: its own, else, for a configuration of a :mod:`simplepol_envs` task
    that has none (a variant added to ``TASKS``), the entry of the task's first configuration that has one
    (``Diverse``: every configuration of a shipped task has the same hyperparameters as its Diverse one).

    :param config: the config, env id -> hyperparameters
    :param env_id: the env to train
    :return: the env id whose entry to use, or None when there is none
    """
    if env_id in config:
        return env_id
    try:
        task, _ = simplepol_envs.split_env_id(env_id)
    except ValueError:
        return None
    siblings = (simplepol_envs.env_id(task, configuration) for configuration in simplepol_envs.TASKS[task][1])
    return next((sibling for sibling in siblings if sibling in config), None)


def worker_layout(n_workers: int, n_envs: int, n_steps: int) -> tuple[int, int]:
    """
    How a zoo run of NPG with ``n_workers`` sampling workers lays out its env copies: each worker steps whole copies,
    so ``n_envs`` below ``n_workers`` becomes ``n_workers``, with ``n_steps`` divided so that the batch
    ``n_steps * n_envs`` stays the config's.

    :param n_workers: the sampling workers
    :param n_envs: the config's env copies
    :param n_steps: the config's steps per env copy and iteration
    :return: ``(n_envs, n_steps)`` to train with
    :raise ConfigError: when the batch does not split into ``n_workers`` whole copies
    """
    if n_workers <= n_envs:
        return n_envs, n_steps
    batch = n_steps * n_envs
    if batch % n_workers:
        raise ConfigError(
            f"n_workers={n_workers} with n_envs={n_envs} and n_steps={n_steps}: each sampling worker steps whole env "
            f"copies, so the batch of {batch} samples would be {n_workers} copies of {batch / n_workers:g} steps, "
            f"not an integer; choose n_workers dividing {batch}, or set n_envs >= n_workers (and n_steps) yourself"
        )
    return n_workers, batch // n_workers
