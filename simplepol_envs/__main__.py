"""
``simplepol COMMAND [flags]`` (or ``python -m simplepol_envs ...``): the commands of the tasks, each with ``-h``;
the old scripts ``simplepol-play``, ``simplepol-getup``, ``simplepol-robustness`` and ``simplepol-filmstrip`` are
deprecated aliases.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from simplepol_envs.program import Command, deprecated_script, dispatch, exit_with

PROGRAM = "simplepol"
DESCRIPTION = "The Simple*-v0 tasks: watch, measure and draw a policy (a shipped one, or any SB3 model)."
COMMANDS = {
    "play": Command("simplepol_envs.play", "watch a trained policy in the MuJoCo viewer, or record it headless"),
    "getup": Command(
        "simplepol_envs.getup", "share of lying starts a policy gets up from, how fast, and its speed then"
    ),
    "robustness": Command(
        "simplepol_envs.robustness", "distance travelled under a sweep of pushes or turns (Figure 5)"
    ),
    "filmstrip": Command(
        "simplepol_envs.filmstrip", "a row of frames of one episode from a lying start (Figure 2), and an mp4"
    ),
}


def run(argv: Sequence[str] | None = None) -> Any:
    """
    :param argv: ``[command, *flags]`` (``None``: ``sys.argv[1:]``)
    :return: the command's exit status
    """
    return dispatch(PROGRAM, DESCRIPTION, COMMANDS, argv)


def main() -> None:
    """The console script ``simplepol``."""
    exit_with(run())


play = deprecated_script("simplepol-play", "simplepol play", COMMANDS["play"].module)
getup = deprecated_script("simplepol-getup", "simplepol getup", COMMANDS["getup"].module)
robustness = deprecated_script("simplepol-robustness", "simplepol robustness", COMMANDS["robustness"].module)
filmstrip = deprecated_script("simplepol-filmstrip", "simplepol filmstrip", COMMANDS["filmstrip"].module)

if __name__ == "__main__":
    main()
