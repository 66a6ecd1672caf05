"""``sb3-npg bench NAME [flags]`` (or ``python -m sb3_npg.benchmarks NAME ...``): run one benchmark."""

from __future__ import annotations

import sys
from collections.abc import Sequence
from typing import Any

from simplepol_envs.program import Command, dispatch

PROGRAM = "sb3-npg bench"
DESCRIPTION = "The benchmarks of sb3-npg (their figures are in the results pages)."
COMMANDS = {
    "throughput": Command(
        "sb3_npg.benchmarks.throughput", "training throughput against the simulator's own speed and against TRPO"
    ),
    "sample_efficiency": Command(
        "sb3_npg.benchmarks.sample_efficiency", "env steps, episodes and wall clock until a return threshold"
    ),
    "literal_call": Command(
        "sb3_npg.benchmarks.literal_call", "the README's literal call NPG(policy, env_id, seed=s).learn(steps)"
    ),
    "value_fit_cost": Command(
        "sb3_npg.benchmarks.value_fit_cost", "what the value fit costs against the simulator, and a thread's gain"
    ),
    "value_function": Command(
        "sb3_npg.benchmarks.value_function", "the value-function baselines: MLP regression against quadratic"
    ),
}


def main(argv: Sequence[str] | None = None) -> Any:
    """
    :param argv: ``[benchmark, *flags]`` (``None``: ``sys.argv[1:]``)
    :return: the benchmark's exit status
    """
    return dispatch(PROGRAM, DESCRIPTION, COMMANDS, argv)


if __name__ == "__main__":
    sys.exit(main())
