"""
Trained policies shipped with sb3-npg as package data. One call loads one, ready for ``predict`` on raw observations
(each zip holds its policy's own observation statistics, nothing beside it)::

    import gymnasium as gym
    import simplepol_envs  # registers the tasks
    import sb3_npg.pretrained

    model = sb3_npg.pretrained.load("SimpleHopperDiverse-v0")  # the best kind shipped for it, or policy="linear"
    observation, _ = gym.make("SimpleHopperDiverse-v0").reset(seed=0)
    action, _ = model.predict(observation, deterministic=True)

:func:`available` lists the shipped policies with their figures (:class:`PretrainedPolicy`: how each was trained,
its mean-action return, its get-up figures, its :class:`TurnBack`, its :class:`Check`), :func:`path` gives a zip's
path and :func:`measure_check` repeats an entry's check. ``simplepol-play SimpleHopperDiverse-v0`` plays the shipped
policy (:func:`shipped_model` is what the simplepol commands find through the entry point group
``simplepol_envs.pretrained``, and :data:`KINDS` the kinds that their ``--pretrained`` chooses between).
``python -m sb3_npg.pretrained add ...`` adds one and ``... gallery`` re-measures them all and rebuilds the README's
table (see :mod:`sb3_npg.pretrained.__main__`).
"""

from __future__ import annotations

import atexit
import dataclasses
import json
import zipfile
from contextlib import ExitStack
from functools import cache
from importlib.resources import as_file, files
from pathlib import Path
from typing import TYPE_CHECKING

import gymnasium as gym

from sb3_npg.pretrained.catalog import (
    KINDS,
    MODELS_FOLDER,
    Check,
    CheckFigures,
    Evaluation,
    GetUp,
    PretrainedPolicy,
    TurnBack,
    read_catalog,
)
from simplepol_envs.extras import import_extra

if TYPE_CHECKING:
    from importlib.resources.abc import Traversable

    import pandas as pd

    from sb3_npg.npg import NPG

#: The folder of the catalog and of the ``models/`` inside the installed package.
PACKAGE: Traversable = files(__name__)
#: The algorithm of every shipped model, as ``--algo`` names it.
ALGO = "sb3_npg:NPG"

# Files that as_file had to extract (a package that is not a plain folder) stay until the process ends.
_extracted = ExitStack()
atexit.register(_extracted.close)


@cache
def _catalog() -> tuple[PretrainedPolicy, ...]:
    return tuple(read_catalog(PACKAGE))


def available(env_id: str | None = None) -> list[PretrainedPolicy]:
    """
    :param env_id: only the policies of this env (``None``: all)
    :return: the shipped policies with their figures, by env id and kind
    """
    return [entry for entry in _catalog() if env_id is None or entry.env_id == env_id]


def table() -> pd.DataFrame:
    """:return: :func:`available` as a table, one row per policy, its figures as columns (needs the ``plots`` extra)"""
    pd = import_extra("pandas", "plots", "sb3_npg.pretrained.table")
    rows = []
    for entry in available():
        getup = dataclasses.asdict(entry.getup) if entry.getup is not None else {}
        turn = dataclasses.asdict(entry.turn) if entry.turn is not None else {}
        rows.append(
            {
                "env_id": entry.env_id,
                "policy": entry.policy,
                "seed": entry.seed,
                "steps": entry.steps,
                "return_mean": entry.evaluation.return_mean,
                "return_std": entry.evaluation.return_std,
                **{name: getup.get(name) for name in ("up_share", "time_to_up", "speed_after_up", "speed_standing")},
                "ratio": getup.get("ratio"),
                **{f"turn_{name}": turn.get(name) for name in ("angle", "distance_unturned", "distance_turned")},
                "turn_ratio": turn.get("ratio"),
                "check_steps": entry.check.steps,
                "check_return_mean": entry.check.return_mean,
                "check_rel_tol": entry.check.rel_tol,
                "commit": entry.commit,
                "file": entry.file,
            }
        )
    return pd.DataFrame(rows)


def policy_kind(policy: str) -> str:
    """
    :param policy: a kind (``"linear"``, ``"rff"``) or the name of its policy class (``"RFFPolicy"``)
    :return: the kind
    :raise ValueError: for anything else, naming the kinds
    """
    classes = {name: kind for kind, name in KINDS.items()}
    if isinstance(policy, str) and (policy in KINDS or policy in classes):
        return classes.get(policy, policy)
    raise ValueError(
        f"Unknown policy kind {policy!r}: expected one of {', '.join(map(repr, KINDS))} "
        f"(or the class names {', '.join(classes)})"
    )


def _shipped() -> str:
    envs: dict[str, list[str]] = {}
    for entry in _catalog():
        envs.setdefault(entry.env_id, []).append(entry.policy)
    return "; ".join(f"{env_id} ({', '.join(kinds)})" for env_id, kinds in envs.items()) or "none"


def find(env_id: str, policy: str | None = None) -> PretrainedPolicy:
    """
    :param env_id: the env id
    :param policy: the kind (see :func:`policy_kind`); ``None``: the best one shipped for that env (the highest
        mean-action return)
    :return: the catalog's entry
    :raise ValueError: for an env without a shipped policy, an unknown kind or a kind not shipped for that env, naming
        what is shipped
    """
    if not isinstance(env_id, str):
        raise ValueError(f"env_id must be an env id (a str such as 'SimpleHopperDiverse-v0'), got {env_id!r}")
    kind = None if policy is None else policy_kind(policy)
    entries = available(env_id)
    if not entries:
        raise ValueError(f"sb3-npg ships no policy for {env_id!r}; it ships policies for: {_shipped()}")
    if kind is None:
        return max(entries, key=lambda entry: entry.evaluation.return_mean)
    for entry in entries:
        if entry.policy == kind:
            return entry
    kinds = ", ".join(entry.policy for entry in entries)
    raise ValueError(f"sb3-npg ships no {kind} policy for {env_id}, only: {kinds}")


def path(env_id: str, policy: str | None = None) -> Path:
    """
    :param env_id: the env id
    :param policy: the kind; ``None``: the best one shipped (see :func:`find`)
    :return: the path of its zip on disk
    :raise ValueError: see :func:`find`; or when the installed package lacks the zip its catalog names
    """
    entry = find(env_id, policy)
    resource = PACKAGE / MODELS_FOLDER / entry.file
    if not resource.is_file():
        raise ValueError(
            f"The catalog names {MODELS_FOLDER}/{entry.file} for the {entry.policy} policy of {env_id}, but the "
            "installed package has no such file (reinstall sb3-npg)"
        )
    return _extracted.enter_context(as_file(resource))


def _saved_shapes(file: Path) -> tuple[tuple[int, ...], tuple[int, ...]] | None:
    """:return: the observation and action shapes a model zip was saved with; ``None`` when they cannot be read"""
    try:
        with zipfile.ZipFile(file) as archive:
            data = json.loads(archive.read("data"))
        return tuple(data["observation_space"]["_shape"]), tuple(data["action_space"]["_shape"])
    except Exception:  # a damaged zip: NPG.load names what is wrong with it
        return None


def check_zip_env(env_id: str, file: Path) -> None:
    """
    :param env_id: the env of a catalog entry
    :param file: the zip the catalog names for it
    :raise ValueError: when the zip's observation or action space is not the env's (a zip of another env)
    """
    saved = _saved_shapes(file)
    env = gym.make(env_id)
    try:
        shapes = env.observation_space.shape, env.action_space.shape
    finally:
        env.close()
    if saved is not None and saved != shapes:
        raise ValueError(
            f"{file.name} is for another env: it takes observations of shape {saved[0]} and gives actions of shape "
            f"{saved[1]}, {env_id} has {shapes[0]} and {shapes[1]} (a swapped or misnamed zip: reinstall sb3-npg)"
        )


def load(env_id: str, policy: str | None = None, device: str = "cpu") -> NPG:
    """
    Load a shipped policy.

    :param env_id: the env id
    :param policy: the kind (``"linear"``, ``"rff"``); ``None``: the best one shipped for that env
    :param device: PyTorch device
    :return: the model, whose ``predict`` takes raw observations
    :raise ValueError: see :func:`find`
    """
    from sb3_npg.npg import NPG

    file = path(env_id, policy)
    check_zip_env(env_id, file)
    return NPG.load(file, device=device)


def measure_check(env_id: str, policy: str | None = None) -> CheckFigures:
    """
    Repeat an entry's check (the first ``check.steps`` steps of episodes of the registered env, its reset seeds, mean
    actions) on the shipped zip; its ``check.accepts`` tells whether the result is within the recorded tolerance.

    :param env_id: the env id
    :param policy: the kind; ``None``: the best one shipped
    :return: the return and action energy of each of the check's episodes now
    """
    from sb3_npg.pretrained.measure import run_check

    return run_check(load(env_id, policy), env_id, find(env_id, policy).check)


def shipped_model(env_id: str, kind: str | None = None) -> tuple[str, str]:
    """
    The provider of the entry point group ``simplepol_envs.pretrained``: what ``simplepol-play ENV`` and
    ``--pretrained KIND`` load.

    :param env_id: the env id
    :param kind: the kind; ``None``: the best one shipped
    :return: the zip's path and the algorithm (``module:Class``)
    :raise ValueError: see :func:`find`; or when the zip is of another env
    """
    file = path(env_id, kind)
    check_zip_env(env_id, file)
    return str(file), ALGO


__all__ = [
    "ALGO",
    "KINDS",
    "Check",
    "CheckFigures",
    "Evaluation",
    "GetUp",
    "PretrainedPolicy",
    "TurnBack",
    "available",
    "find",
    "load",
    "measure_check",
    "path",
    "policy_kind",
    "shipped_model",
    "table",
]
