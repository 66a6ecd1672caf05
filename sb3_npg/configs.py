"""
The shipped rl-zoo configs (``npg_linear.yml``, ``npg_rff.yml``, ``trpo.yml``, ``ppo.yml``): package data, read with
:mod:`importlib.resources` so that an installed wheel has them as well as a source checkout.

The files live once, in ``sb3_npg/zoo_configs/`` (shipped by ``package_data`` in setup.cfg); the repository's
top-level ``zoo_configs`` is a symbolic link to that folder, so that ``-conf zoo_configs/npg_rff.yml`` works from
the repository root as the zoo's users expect.
"""

from __future__ import annotations

import atexit
from contextlib import ExitStack
from functools import cache
from importlib.resources import as_file, files
from pathlib import Path
from typing import TYPE_CHECKING, Any

import yaml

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
