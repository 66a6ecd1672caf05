"""How a worker rebuilds the training env's copies from their gymnasium specs (:func:`env_recipes`)."""

import dataclasses
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
from gymnasium.envs.registration import EnvSpec, load_env_creator
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import VecEnv

#: How SB3's Monitor appears among a spec's wrappers (it records no constructor arguments).
MONITOR_ENTRY_POINT = f"{Monitor.__module__}:{Monitor.__name__}"


@dataclass(frozen=True)
class EnvRecipe:
    """
    How a worker rebuilds one env copy.

    :param spec: gymnasium's spec of the copy (id, kwargs, time limit, wrappers in order, SB3's ``Monitor`` included)
    :param monitor_kwargs: keyword arguments of the ``Monitor`` (``info_keywords``)
    """

    spec: EnvSpec
    monitor_kwargs: dict[str, Any] = field(default_factory=dict)

    def make(self) -> gym.Env:
        """:return: a new copy of the env, wrapped as the original was"""
        env = gym.make(dataclasses.replace(self.spec, additional_wrappers=()))
        for wrapper in self.spec.additional_wrappers:
            if wrapper.entry_point == MONITOR_ENTRY_POINT:
                env = Monitor(env, **self.monitor_kwargs)
            else:
                env = load_env_creator(wrapper.entry_point)(env=env, **(wrapper.kwargs or {}))
        return env


def env_recipes(venv: VecEnv) -> list[EnvRecipe]:
    """
    :param venv: the training env (``VecNormalize`` and other ``VecEnvWrapper`` s are looked through)
    :return: one recipe per env copy, in the env's order
    :raises ValueError: naming the copy that a worker cannot rebuild, and why
    """
    specs = venv.get_attr("spec")
    monitored = venv.env_is_wrapped(Monitor)
    recipes = []
    for index, (spec, has_monitor) in enumerate(zip(specs, monitored, strict=True)):
        if spec is None:
            raise ValueError(
                f"NPG(n_workers>1): env copy {index} has no gymnasium spec, so a worker cannot rebuild it; make the "
                "env with gym.make from a registered id (or make_vec_env(id), or the zoo)"
            )
        for wrapper in spec.additional_wrappers:
            if wrapper.kwargs is None and wrapper.entry_point != MONITOR_ENTRY_POINT:
                raise ValueError(
                    f"NPG(n_workers>1): env copy {index} is wrapped in {wrapper.name}, which does not record its "
                    "constructor arguments (gymnasium.utils.RecordConstructorArgs), so a worker cannot rebuild it; "
                    "register the wrapped env as an id of its own"
                )
        monitor_kwargs = {}
        if has_monitor:
            monitor_kwargs["info_keywords"] = tuple(venv.get_attr("info_keywords", indices=[index])[0])
        recipes.append(EnvRecipe(spec, monitor_kwargs))
    return recipes


def check_worker_envs(venv: VecEnv, n_workers: int) -> list[EnvRecipe]:
    """
    :param venv: the training env
    :param n_workers: the number of workers that will step its copies
    :return: the copies' recipes (:func:`env_recipes`)
    :raises ValueError: if there are fewer copies than workers, or a worker cannot rebuild a copy
    """
    if venv.num_envs < n_workers:
        raise ValueError(
            f"NPG(n_workers={n_workers}) needs at least as many env copies, got n_envs={venv.num_envs}: "
            "each worker steps whole copies (e.g. make_vec_env(id, n_envs=n_workers) with n_steps divided by "
            "n_workers keeps the batch)"
        )
    return env_recipes(venv)
