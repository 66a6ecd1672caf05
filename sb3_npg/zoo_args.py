"""
Reading the zoo's command lines (:mod:`sb3_npg.zoo` runs rl_zoo3's own parsers): the value of one option, a few
options as the zoo's parser reads them, the run folders the zoo makes, and its usage errors and notes, said as
``sb3-npg zoo COMMAND``.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any, NoReturn

from sb3_npg.zoo_patches import patched

#: The program, in messages.
PROGRAM = "sb3-npg zoo"


@contextmanager
def zoo_argv(command: str, args: Sequence[str]) -> Iterator[None]:
    """Run a zoo entry point (which parses ``sys.argv``) on ``args``."""
    with patched(sys, "argv", [f"{PROGRAM} {command}", *args]):
        yield


def option_value(args: Sequence[str], *names: str) -> str | None:
    """:return: the value given to option ``names`` in ``args`` (abbreviations included, as argparse reads it)."""
    parser = argparse.ArgumentParser(add_help=False)
    parser.add_argument(*names, dest="value", default=None)
    known, _ = parser.parse_known_args(list(args))
    return known.value


def usage_error(command: str, message: str) -> NoReturn:
    """Exit as argparse does on a usage error: the message on stderr, status 2."""
    print(f"{PROGRAM} {command}: error: {message}", file=sys.stderr)
    raise SystemExit(2)


def known_options(args: Sequence[str], *options: tuple[tuple[str, ...], dict[str, Any]]) -> argparse.Namespace | None:
    """:return: the values of ``options`` in ``args`` as the zoo's parser reads them, ``None`` for -h or a bad value"""
    if "-h" in args or "--help" in args:
        return None
    parser = argparse.ArgumentParser(add_help=False, exit_on_error=False)
    for names, kwargs in options:
        parser.add_argument(*names, **kwargs)
    try:
        return parser.parse_known_args(list(args))[0]
    except argparse.ArgumentError:
        return None  # the zoo's parser says what is wrong


def note(command: str, message: str) -> None:
    print(f"{PROGRAM} {command}: {message}", file=sys.stderr)


def run_folders(log_path: Path, envs: Sequence[str]) -> list[Path]:
    """:return: the zoo's run folders of ``envs`` in ``<folder>/<algo>`` (a name containing the env id, as the zoo)"""
    return [entry for entry in sorted(log_path.iterdir()) if entry.is_dir() and any(env in entry.name for env in envs)]
