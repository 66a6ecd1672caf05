"""
The policies that installed packages ship (pretrained, as package data), found through the entry point group
:data:`PRETRAINED_ENTRY_POINT_GROUP`: what ``--pretrained KIND`` and a command without ``--model`` load.
simplepol_envs ships none itself and imports no provider by name.
"""

from __future__ import annotations

import importlib
import importlib.metadata
import sys

from simplepol_envs import TASKS, split_env_id
from simplepol_envs import env_id as task_env_id

#: The entry point group in which a package names the function that finds the policies it ships (pretrained, as
#: package data): called as ``function(env_id, kind)`` (``kind`` one of :func:`pretrained_kinds`, or ``None`` for the
#: package's best one for that env), it returns the model file and its algorithm (``module:Class``), or raises a
#: ``ValueError`` that names what it ships. The function's module names the kinds it ships in ``KINDS`` (their
#: names, or a mapping keyed by them). sb3-npg registers ``sb3_npg.pretrained:shipped_model``, whose module's
#: ``KINDS`` are ``linear`` and ``rff``.
PRETRAINED_ENTRY_POINT_GROUP = "simplepol_envs.pretrained"


def pretrained_kinds() -> tuple[str, ...]:
    """
    :return: the kinds of policy that the installed packages ship, which ``--pretrained`` chooses between (each
        provider's module's ``KINDS``, see :data:`PRETRAINED_ENTRY_POINT_GROUP`); none when no provider loads
    """
    kinds: list[str] = []
    for provider in importlib.metadata.entry_points(group=PRETRAINED_ENTRY_POINT_GROUP):
        try:
            module = importlib.import_module(provider.module)
        except ImportError:  # pretrained_model says why
            continue
        kinds += [str(kind) for kind in getattr(module, "KINDS", ())]
    return tuple(dict.fromkeys(kinds))


def pretrained_model(env_id: str, kind: str | None = None) -> tuple[str, str]:
    """
    The policy an installed package ships for an env (see :data:`PRETRAINED_ENTRY_POINT_GROUP`).

    :param env_id: the env id
    :param kind: one of :func:`pretrained_kinds`; ``None``: the best one shipped for that env
    :return: the model file and its algorithm (``module:Class``, for ``--algo``)
    :raise ValueError: when no installed package ships one, naming what they ship; a configuration of a
        simplepol_envs task without one of its own gets its task's Diverse one, which is said on stderr
    """
    kinds = pretrained_kinds()
    if kind is not None and kinds and kind not in kinds:
        raise ValueError(f"Unknown kind of policy {kind!r}: expected one of {', '.join(kinds)}")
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
    fallback = diverse_configuration(env_id)
    if fallback is not None:
        try:
            found = pretrained_model(fallback, kind)
        except ValueError:
            pass
        else:
            print(
                f"No policy is shipped for {env_id}: using the one of {fallback}, the same task in its Diverse "
                "configuration",
                file=sys.stderr,
            )
            return found
    raise ValueError("; ".join(errors))


def diverse_configuration(env_id: str) -> str | None:
    """
    :param env_id: a gymnasium id
    :return: the id of the Diverse configuration of its task, when it is another configuration of a simplepol_envs
        task (whose policies act on the same spaces); else ``None``
    """
    try:
        task, configuration = split_env_id(env_id)
    except ValueError:
        return None
    if configuration == "Diverse" or "Diverse" not in TASKS[task][1]:
        return None
    return task_env_id(task, "Diverse")
