"""
The command-line vocabulary of both packages' commands (``simplepol ...`` and ``sb3-npg ...``, the benchmarks
included): the argparse ``type`` functions that turn a bad value into a usage error (exit status 2) instead of a
traceback, the hidden aliases that keep an old spelling working with one deprecation line, and
:func:`vocabulary`, the parent parser of the options every command spells the same way (``--env``, ``--seed``,
``--seeds``, ``--episodes``, ``--max-episode-steps``, ``--policy``, ``--out``, ``-params``, ``--parallel-runs``;
the table is in CONTRIBUTING.md).
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from collections.abc import Callable, Sequence
from typing import Any


def deprecated(old: str, new: str) -> None:
    """
    Say on stderr that a spelling is deprecated.

    :param old: the old spelling, as the user wrote it
    :param new: what to write instead
    """
    print(f"warning: {old} is deprecated and will be removed in the next release; use {new}", file=sys.stderr)


def _number(text: str, kind: type[int] | type[float], holds: Callable[[float], bool], rule: str) -> int | float:
    """
    :param text: an argument
    :param kind: ``int`` or ``float`` (a float must also be finite)
    :param holds: what the number must satisfy
    :param rule: what that is, for the message (``"an integer >= 1"``)
    :return: the number
    :raise argparse.ArgumentTypeError: for text that is not such a number, or a number outside the rule
    """
    try:
        value = kind(text)
    except ValueError:
        article = "an integer" if kind is int else "a number"
        raise argparse.ArgumentTypeError(f"expected {article}, got {text!r}") from None
    if kind is float and not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be a finite number, got {text!r}")
    if not holds(value):
        raise argparse.ArgumentTypeError(f"must be {rule}, got {text!r}")
    return value


def positive_int(text: str) -> int:
    """
    An argparse ``type``: an integer >= 1.

    :param text: the argument
    :return: the number
    """
    return int(_number(text, int, lambda value: value >= 1, "an integer >= 1"))


def non_negative_int(text: str) -> int:
    """
    An argparse ``type``: an integer >= 0 (such as a seed).

    :param text: the argument
    :return: the number
    """
    return int(_number(text, int, lambda value: value >= 0, "an integer >= 0"))


def finite_float(text: str) -> float:
    """
    An argparse ``type``: a finite number.

    :param text: the argument
    :return: the number
    """
    return float(_number(text, float, lambda value: True, "a finite number"))


def non_negative_float(text: str) -> float:
    """
    An argparse ``type``: a finite number >= 0.

    :param text: the argument
    :return: the number
    """
    return float(_number(text, float, lambda value: value >= 0, "a finite number >= 0"))


def positive_float(text: str) -> float:
    """
    An argparse ``type``: a finite number > 0.

    :param text: the argument
    :return: the number
    """
    return float(_number(text, float, lambda value: value > 0, "a finite number > 0"))


class DeprecatedAlias(argparse.Action):
    """An old option that stores into the new one's ``dest``, with a deprecation warning."""

    def __init__(self, option_strings: list[str], dest: str, new: str, **kwargs: Any) -> None:
        """
        :param option_strings: the old option
        :param dest: the new option's ``dest``
        :param new: the new option, for the warning
        :param kwargs: the other arguments of ``add_argument``
        """
        self.new = new
        super().__init__(option_strings, dest, **kwargs)

    def __call__(
        self,
        parser: argparse.ArgumentParser,
        namespace: argparse.Namespace,
        values: str | Sequence[Any] | None,
        option_string: str | None = None,
    ) -> None:
        deprecated(str(option_string), self.new)
        setattr(namespace, self.dest, values)


def add_deprecated_alias(
    parser: argparse.ArgumentParser | argparse._ArgumentGroup, old: str, new: str, **kwargs: Any
) -> None:
    """
    Keep an old option spelling working, hidden from ``--help``, with a deprecation line when used.

    :param parser: the parser (or group) of the new option
    :param old: the old option, e.g. ``"--steps"``
    :param new: the new option, e.g. ``"--max-episode-steps"``; the old one stores into its ``dest``
    :param kwargs: ``add_argument``'s other arguments (``type``, ``nargs``)
    """
    dest = new.lstrip("-").replace("-", "_")
    parser.add_argument(old, dest=dest, action=DeprecatedAlias, new=new, help=argparse.SUPPRESS, **kwargs)


def folder_problem(path: str) -> str | None:
    """
    :param path: a folder a command is to write into (made if missing)
    :return: why it cannot be (a file, or below a file, or not writable), or ``None`` when it can
    """
    if os.path.exists(path) and not os.path.isdir(path):
        return f"{path} is a file, not a folder"
    existing = os.path.abspath(path)
    while not os.path.exists(existing):
        existing = os.path.dirname(existing)
    if not os.path.isdir(existing):
        return f"{path} is below {existing}, which is a file, not a folder"
    if not os.access(existing, os.W_OK | os.X_OK):
        return f"{path} cannot be written: {existing} is not writable"
    return None


def output_folder(text: str) -> str:
    """
    An argparse ``type``: a folder to write into (it need not exist; its first existing ancestor must be a writable
    folder).

    :param text: the argument
    :return: the path
    """
    problem = folder_problem(text)
    if problem is not None:
        raise argparse.ArgumentTypeError(problem)
    return text


def policy_kind(text: str) -> str:
    """
    An argparse ``type``: a policy kind, ``linear`` or ``rff`` (the class names ``LinearPolicy`` and ``RFFPolicy``
    are read as their kinds).

    :param text: the argument
    :return: the kind
    """
    kinds = {"linear": "linear", "rff": "rff", "LinearPolicy": "linear", "RFFPolicy": "rff"}
    if text not in kinds:
        raise argparse.ArgumentTypeError(f"expected linear or rff, got {text!r}")
    return kinds[text]


#: The options of the vocabulary: name -> (flags, ``add_argument`` keywords).
OPTIONS: dict[str, tuple[tuple[str, ...], dict[str, Any]]] = {
    "env": (("--env",), {"metavar": "ENV", "help": "gymnasium id"}),
    "envs": (("--envs",), {"nargs": "+", "metavar": "ENV", "help": "gymnasium ids"}),
    "seed": (("--seed",), {"type": non_negative_int, "help": "seed"}),
    "seeds": (("--seeds",), {"type": non_negative_int, "nargs": "+", "metavar": "SEED", "help": "seeds, a list"}),
    "episodes": (("--episodes",), {"type": positive_int, "metavar": "N", "help": "number of episodes"}),
    "max_episode_steps": (
        ("--max-episode-steps",),
        {"type": positive_int, "metavar": "STEPS", "help": "steps per episode at most"},
    ),
    "steps": (("--steps",), {"type": positive_int, "metavar": "STEPS", "help": "env steps to train"}),
    "policy": (("--policy",), {"type": policy_kind, "metavar": "{linear,rff}", "help": "policy kind"}),
    "out": (("--out",), {"type": output_folder, "metavar": "DIR", "help": "folder to write into"}),
    "hyperparams": (
        ("-params", "--hyperparams"),
        {"nargs": "+", "default": [], "metavar": "KEY:VALUE", "help": "hyperparameter overrides, as the zoo's -params"},
    ),
    "parallel_runs": (
        ("--parallel-runs",),
        {"type": positive_int, "metavar": "N", "help": "trainings side by side"},
    ),
}


def vocabulary(**options: dict[str, Any]) -> argparse.ArgumentParser:
    """
    The parent parser (``argparse.ArgumentParser(parents=[vocabulary(...)])``) of some options of the vocabulary.

    :param options: option name (a key of :data:`OPTIONS`) -> ``add_argument`` keywords that change or add to its
        own (``default``, ``help``, ``nargs``, ``required``); a default is shown in the help
    :return: the parser, without ``-h``
    """
    parser = argparse.ArgumentParser(add_help=False)
    for name, changes in options.items():
        flags, kwargs = OPTIONS[name]
        kwargs = {**kwargs, **changes}
        shown = "default" in changes and changes["default"] is not None and "(default" not in kwargs["help"]
        if shown and not kwargs.get("required"):
            kwargs["help"] += " (default: %(default)s)"
        parser.add_argument(*flags, **kwargs)
    return parser
