"""
The algorithms that ``--algo`` names: a Stable-Baselines3 or sb3-contrib algorithm by its rl-zoo short name
(:data:`ALGOS`), a name that an installed package registers in :data:`ENTRY_POINT_GROUP`, or any class given as
``module:Class`` (e.g. ``sb3_npg:NPG``, imported only when asked for).
"""

from __future__ import annotations

import importlib
import importlib.metadata

from stable_baselines3.common.base_class import BaseAlgorithm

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
#: The packages whose algorithms are in :data:`ALGOS`.
KNOWN_PACKAGES = ("stable_baselines3", "sb3_contrib")


def registered_algo(name: str) -> str | None:
    """
    :param name: an algorithm name
    :return: the ``module:Class`` that an installed package registers for it in :data:`ENTRY_POINT_GROUP`, or ``None``
    """
    for entry_point in importlib.metadata.entry_points(group=ENTRY_POINT_GROUP, name=name.lower()):
        return entry_point.value
    return None


def resolve_algo(name: str) -> type[BaseAlgorithm]:
    """
    The algorithm class for a short name (``"ppo"``, ``"TQC"``, a name of :data:`ENTRY_POINT_GROUP`) or a
    ``module:Class`` path.

    :param name: short name or ``module:Class``
    :return: the class
    """
    path = ALGOS.get(name.lower()) or registered_algo(name) or name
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
