"""
Which algorithm saved a model zip (a zip does not name its class): :func:`detect_algo` guesses it from the saved
policy class, the saved hyperparameters and the rl-zoo run folder; :func:`check_algo` refuses a zip of another
algorithm than the one it is to be loaded with.
"""

from __future__ import annotations

import functools
import importlib
import inspect
import os
from typing import Any

from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.on_policy_algorithm import OnPolicyAlgorithm
from stable_baselines3.common.policies import BasePolicy

from simplepol_envs.algorithms import ALGOS, KNOWN_PACKAGES, registered_algo, resolve_algo
from simplepol_envs.model_zip import saved_data
from simplepol_envs.zoo_runs import zoo_run


def _policy_package(data: dict[str, Any]) -> str:
    return str(data.get("policy_class", {}).get("__module__", "")).split(".")[0]


def _package_algorithms(package: str) -> dict[str, type[BaseAlgorithm]]:
    """
    :param package: the top-level package of a saved policy class
    :return: the algorithm classes it defines and exports, by ``package:Class`` (none for SB3 and sb3-contrib,
        whose algorithms are in :data:`ALGOS`, or when it cannot be imported)
    """
    if not package or package in KNOWN_PACKAGES:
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
    data = saved_data(model_path)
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
    data = saved_data(model_path)
    module = str(data.get("policy_class", {}).get("__module__", ""))
    parts = module.split(".")
    if parts[0] in KNOWN_PACKAGES and len(parts) > 1:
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
        if registered_algo(name) is not None:
            return name
        named = [path for path in package if path.split(":")[1].lower() == name]
        if len(named) == 1:
            return named[0]
    saved = set(data)
    vocabulary = set().union(*((_hyperparameters(cls) or (frozenset(),))[0] for cls in package.values()))
    fitting = [path for path, cls in package.items() if _fits(cls, saved, vocabulary)]
    return fitting[0] if len(fitting) == 1 else None
