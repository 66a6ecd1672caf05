"""
The modified MuJoCo tasks of Rajeswaran et al. (2017), Section 4, with perturbation wrappers and a
robustness evaluation. Importing the package registers the gymnasium ids below, so both
``gym.make("SimpleHopperDiverse-v0")`` (after ``import simplepol_envs``) and
``gym.make("simplepol_envs:SimpleHopperDiverse-v0")`` work.

For each task the configurations differ only in the starting state and termination (same physics,
Table 3 reward terms and observation): ``Diverse`` (wide starting states, no termination), ``Peaked`` (the stock
narrow starting states, no termination) and ``Terminate`` (narrow starting states, the stock
healthy-termination rule and the stock survival bonus ``healthy_reward``; not for the Swimmer, which
has none).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym

from simplepol_envs.ant import SimpleAntEnv
from simplepol_envs.hopper import SimpleHopperEnv
from simplepol_envs.perturbations import PushPerturbation, TurnPerturbation
from simplepol_envs.swimmer import SimpleSwimmerEnv
from simplepol_envs.walker import SimpleWalker2dEnv

MAX_EPISODE_STEPS = 1000

# task name -> (class path, {configuration name -> constructor kwargs})
_NARROW_HEADING = {"init_heading_range": (0.0, 0.0)}
# The paper's "with termination conditions" training: the stock rule and the stock bonus per healthy
# step (1.0 in Hopper-v5, Walker2d-v5 and Ant-v5), without which ending an episode stops the costs.
_TERMINATE = {"terminate_when_unhealthy": True, "healthy_reward": 1.0}
TASKS: dict[str, tuple[str, dict[str, dict[str, Any]]]] = {
    "Swimmer": (
        "simplepol_envs.swimmer:SimpleSwimmerEnv",
        {"Diverse": {}, "Peaked": _NARROW_HEADING},
    ),
    "Hopper": (
        "simplepol_envs.hopper:SimpleHopperEnv",
        {
            "Diverse": {},
            "Peaked": {"prone_fraction": 0.0},
            "Terminate": {"prone_fraction": 0.0, **_TERMINATE},
        },
    ),
    "Walker": (
        "simplepol_envs.walker:SimpleWalker2dEnv",
        {
            "Diverse": {},
            "Peaked": {"prone_fraction": 0.0},
            "Terminate": {"prone_fraction": 0.0, **_TERMINATE},
        },
    ),
    "Ant": (
        "simplepol_envs.ant:SimpleAntEnv",
        {
            "Diverse": {},
            "Peaked": _NARROW_HEADING,
            "Terminate": {**_NARROW_HEADING, **_TERMINATE},
        },
    ),
}


def env_id(task: str, configuration: str = "Diverse") -> str:
    """
    The registered id of a task configuration, e.g. ``env_id("hopper", "peaked")`` is
    ``"SimpleHopperPeaked-v0"``.

    :param task: ``"Swimmer"``, ``"Hopper"``, ``"Walker"`` or ``"Ant"`` (any case)
    :param configuration: ``"Diverse"``, ``"Peaked"`` or ``"Terminate"`` (any case)
    :return: the gymnasium id
    """
    names = {name.lower(): name for name in TASKS}
    if task.lower() not in names:
        raise ValueError(f"Unknown task {task!r}: expected one of {sorted(TASKS)}")
    task = names[task.lower()]
    configurations = {name.lower(): name for name in TASKS[task][1]}
    if configuration.lower() not in configurations:
        raise ValueError(
            f"Task {task} has no configuration {configuration!r}: expected one of {sorted(TASKS[task][1])}"
        )
    return f"Simple{task}{configurations[configuration.lower()]}-v0"


ENV_IDS: tuple[str, ...] = tuple(env_id(task, config) for task in TASKS for config in TASKS[task][1])


def split_env_id(name: str) -> tuple[str, str]:
    """
    The task and configuration of a registered id (the inverse of :func:`env_id`), e.g.
    ``split_env_id("SimpleHopperPeaked-v0")`` is ``("Hopper", "Peaked")``.

    :param name: a gymnasium id
    :return: ``(task, configuration)``
    :raise ValueError: when ``name`` is not one of :data:`ENV_IDS`
    """
    for task, (_, configurations) in TASKS.items():
        for configuration in configurations:
            if env_id(task, configuration) == name:
                return task, configuration
    raise ValueError(f"{name!r} is not a simplepol_envs id: expected one of {', '.join(ENV_IDS)}")


def register() -> None:
    """
    Register every id of :data:`TASKS` with gymnasium that is not registered yet (done on import; call it again
    after adding a configuration to ``TASKS`` at run time).
    """
    for task, (entry_point, configurations) in TASKS.items():
        for configuration, kwargs in configurations.items():
            name = env_id(task, configuration)
            if name not in gym.registry:
                gym.register(name, entry_point=entry_point, max_episode_steps=MAX_EPISODE_STEPS, kwargs=dict(kwargs))


def make(env_name: str, **kwargs: Any) -> gym.Env:
    """
    ``gym.make`` with a clear error for an unknown id.

    :param env_name: a gymnasium id (``"SimpleHopperDiverse-v0"``, ``"Hopper-v5"``, ...)
    :param kwargs: passed to ``gym.make``
    :return: the environment
    """
    try:
        return gym.make(env_name, **kwargs)
    except (gym.error.NameNotFound, gym.error.NamespaceNotFound, gym.error.VersionNotFound) as error:
        raise ValueError(
            f"Unknown environment {env_name!r} ({error}); simplepol_envs registers {', '.join(ENV_IDS)}"
        ) from error


register()

__all__ = [
    "ENV_IDS",
    "TASKS",
    "PushPerturbation",
    "SimpleAntEnv",
    "SimpleHopperEnv",
    "SimpleSwimmerEnv",
    "SimpleWalker2dEnv",
    "TurnPerturbation",
    "env_id",
    "make",
    "register",
    "split_env_id",
]
