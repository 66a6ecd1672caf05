"""
``sb3-npg COMMAND [flags]`` (or ``python -m sb3_npg ...``), as rl_zoo3's ``rl_zoo3/cli.py``: each command is a
module's ``main``, handed the flags. The old scripts ``sb3-npg-zoo``, ``sb3-npg-experiments`` and
``sb3-npg-pretrained`` are deprecated aliases.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from simplepol_envs.program import Command, deprecated_script, dispatch, exit_with

PROGRAM = "sb3-npg"
DESCRIPTION = "Natural Policy Gradient for Stable-Baselines3: train, run the paper's experiments, shipped policies."
COMMANDS = {
    "zoo": Command("sb3_npg.zoo", "rl-baselines3-zoo with the algorithm npg: train, enjoy, record_video, plots"),
    "experiments": Command("sb3_npg.experiments.__main__", "run, list and report the paper's experiments"),
    "pretrained": Command("sb3_npg.pretrained.__main__", "the shipped policies: list, check, add, gallery"),
    "bench": Command("sb3_npg.benchmarks.__main__", "the benchmarks: throughput, sample_efficiency, ..."),
}


def run(argv: Sequence[str] | None = None) -> Any:
    """
    :param argv: ``[command, *flags]`` (``None``: ``sys.argv[1:]``)
    :return: the command's exit status
    """
    return dispatch(PROGRAM, DESCRIPTION, COMMANDS, argv)


def main() -> None:
    """The console script ``sb3-npg``."""
    exit_with(run())


zoo = deprecated_script("sb3-npg-zoo", "sb3-npg zoo", COMMANDS["zoo"].module)
experiments = deprecated_script("sb3-npg-experiments", "sb3-npg experiments", COMMANDS["experiments"].module)
pretrained = deprecated_script("sb3-npg-pretrained", "sb3-npg pretrained", COMMANDS["pretrained"].module)
