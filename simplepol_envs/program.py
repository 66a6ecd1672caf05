"""
One program of subcommands, as rl_zoo3's ``rl_zoo3/cli.py``: ``PROGRAM COMMAND [flags]`` runs the command module's
``main`` with the flags, so each command keeps its own parser; and the old console scripts of the commands, kept as
aliases that say the new form once on stderr and then run as before.
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Callable, Mapping, Sequence
from typing import Any, NamedTuple


class Command(NamedTuple):
    """A subcommand: the module whose ``main(argv)`` runs it, and its one-line help."""

    module: str
    help: str


def usage(program: str, description: str, commands: Mapping[str, Command]) -> str:
    """
    :param program: the program's name
    :param description: what it does, one line
    :param commands: its subcommands
    :return: its ``--help`` text
    """
    width = max(map(len, commands))
    listed = "\n".join(f"  {name:<{width}}  {command.help}" for name, command in commands.items())
    return (
        f"usage: {program} {{{','.join(commands)}}} ...\n\n{description}\n\ncommands:\n{listed}\n\n"
        f"`{program} COMMAND -h` gives the options of a command.\n"
    )


def run_command(module: str, argv: Sequence[str], prog: str) -> Any:
    """
    Run a command module's ``main`` on ``argv``, with ``sys.argv`` set as if it were its own program.

    :param module: the module
    :param argv: the command's flags
    :param prog: the command's name, for ``sys.argv[0]``
    :return: what ``main`` returns (an exit status or ``None``)
    """
    main = importlib.import_module(module).main
    saved = sys.argv
    sys.argv = [prog, *argv]
    try:
        return main(list(argv))
    finally:
        sys.argv = saved


def dispatch(program: str, description: str, commands: Mapping[str, Command], argv: Sequence[str] | None = None) -> Any:
    """
    ``PROGRAM COMMAND [flags]``: run ``COMMAND`` on the flags; ``-h`` (or nothing) lists the commands.

    :param program: the program's name
    :param description: what it does, one line
    :param commands: its subcommands
    :param argv: the arguments (``None``: ``sys.argv[1:]``)
    :return: the command's exit status
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help"):
        print(usage(program, description, commands), end="", file=sys.stdout if argv else sys.stderr)
        return 0 if argv else 2
    name, *flags = argv
    if name not in commands:
        print(usage(program, description, commands), end="", file=sys.stderr)
        print(f"{program}: error: unknown command {name!r}, expected one of {', '.join(commands)}", file=sys.stderr)
        return 2
    return run_command(commands[name].module, flags, f"{program} {name}")


def exit_with(status: Any) -> None:
    """Exit with a command's status (``None``: 0), as a console script does."""
    raise SystemExit(status)


def deprecated_script(old: str, new: str, module: str) -> Callable[[], None]:
    """
    :param old: the old console script, e.g. ``simplepol-play``
    :param new: what to type instead, e.g. ``simplepol play``
    :param module: the command's module
    :return: the old script's entry point: one deprecation line on stderr, then the command
    """

    def main() -> None:
        print(f"warning: {old} is deprecated and will be removed in the next release; use {new}", file=sys.stderr)
        exit_with(run_command(module, sys.argv[1:], new))

    main.__doc__ = f"The deprecated ``{old}``: ``{new}``."
    return main
