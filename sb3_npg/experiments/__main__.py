"""
Command line: ``sb3-npg experiments {list,run,report,evaluate} ...`` or ``python -m sb3_npg.experiments ...``;
see ``--help``. The old script ``sb3-npg-experiments`` is a deprecated alias.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence
from pathlib import Path

from sb3_npg import lifeline
from sb3_npg.experiments.evaluations import EVALUATIONS
from sb3_npg.experiments.evaluator import add_evaluations, evaluate_run, load_spec
from sb3_npg.experiments.execution import SAVE_FREQ, RayUnreachable, Stopped, run_local, run_ray, stop_on_signals
from sb3_npg.experiments.grid import EXPERIMENTS, build_grid, get_experiment, parse_params
from sb3_npg.experiments.resume import RunnerBusy, lock_runs, move_aside, run_damage, run_state, training_differences
from sb3_npg.experiments.spec import RunSpec
from sb3_npg.hyperparameters import HYPERPARAMETER_RULES
from simplepol_envs.vocabulary import (
    add_deprecated_alias,
    non_negative_int,
    positive_float,
    positive_int,
    vocabulary,
)

#: The command (``sb3-npg experiments``); ``python -m sb3_npg.experiments`` is the same program.
PROGRAM = "sb3-npg experiments"

EPILOG = "experiments:\n" + "\n".join(f"  {name:<11} {e.description}" for name, e in EXPERIMENTS.items())


def save_freq(text: str) -> str | int:
    """:return: ``text`` as an integer >= 0 (for argparse; 0: no checkpoints)"""
    try:
        return non_negative_int(text)
    except argparse.ArgumentTypeError:
        raise argparse.ArgumentTypeError(f"must be an integer >= 0 (0: no checkpoints), got {text!r}") from None


def _grid_arguments(parser: argparse.ArgumentParser, optional_name: bool = False) -> None:
    if optional_name:
        parser.add_argument(
            "name", nargs="?", choices=list(EXPERIMENTS), help="the experiment (left out: list the experiments)"
        )
    else:
        parser.add_argument("name", choices=list(EXPERIMENTS), help="the experiment")
    budget = parser.add_mutually_exclusive_group()
    budget.add_argument(
        "--budget", type=positive_float, default=1.0, help="fraction of each config's n_timesteps to train (default: 1)"
    )
    budget.add_argument(
        "--steps", type=positive_int, help="env steps per run, the same for every task (e.g. 1000000 for a 1M table)"
    )
    parser.add_argument(
        "--budget-s",
        type=positive_float,
        metavar="SECONDS",
        help="seconds of training clock per run of a clocked experiment, its evaluations left out (default: the "
        "experiment's, 1200 for peers)",
    )
    parser.add_argument("--only", nargs="+", default=[], metavar="PATTERN", help="run ids to keep (shell patterns)")
    add_deprecated_alias(parser, "--params", "--hyperparams", nargs="+")
    parser.add_argument(
        "--eval-episodes", type=positive_int, default=10, help="final evaluation episodes per action mode"
    )
    parser.add_argument("--robustness-episodes", type=positive_int, default=5, help="robustness episodes per magnitude")


def _vocabulary(writes: bool) -> argparse.ArgumentParser:
    """:return: the parent parser of the runner's options of the shared vocabulary"""
    return vocabulary(
        seeds={"default": [0, 1, 2], "help": "the seeds of each run (default: 0 1 2, as the paper)"},
        out={"default": "results", "help": "results folder (default: results/)", **({} if writes else {"type": str})},
        hyperparams={
            "help": "extra zoo -params for every run, each value a Python expression as the zoo reads it (e.g. "
            "n_steps:500; n_workers:2 samples each run with 2 workers)"
        },
    )


def _checked_params(items: Sequence[str]) -> dict[str, str]:
    """
    The ``-params`` of every run, checked before anything is launched: each value must evaluate as the zoo
    evaluates it (Python, in the namespace of ``rl_zoo3.utils``), and a value of a hyperparameter of NPG must keep
    its rule (:data:`~sb3_npg.hyperparameters.HYPERPARAMETER_RULES`; ``lin_X`` is a schedule).

    :param items: the ``key:value`` items
    :return: key -> value expression, as :func:`~sb3_npg.experiments.grid.parse_params`
    :raise ValueError: naming the item and what is wrong
    """
    import rl_zoo3.utils  # the zoo's namespace for its values (torch and SB3: imported only when params are given)

    params = parse_params(items)
    for key, text in params.items():
        try:
            value = eval(text, dict(vars(rl_zoo3.utils)))  # what the zoo does with it
        except Exception as error:
            raise ValueError(
                f"-params {key}:{text}: the value {text!r} is not a Python expression that evaluates "
                f"({type(error).__name__}: {error}); the zoo evaluates each value as Python, so a string needs "
                f"quotes: {key}:\"'{text}'\""
            ) from None
        schedule = isinstance(value, str) and value.startswith("lin_")
        rule = HYPERPARAMETER_RULES.get(key)
        if rule is not None and not schedule and not rule.holds(value):
            raise ValueError(f"-params {key}:{text}: {key} must be {rule.expected}, got {value!r}")
    return params


def build_parser() -> argparse.ArgumentParser:
    """:return: the parser of ``sb3-npg experiments``"""
    parser = argparse.ArgumentParser(
        prog=PROGRAM,
        description="Run and report the paper's experiments as rl-zoo trainings.",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    commands = parser.add_subparsers(dest="command", required=True)
    run = commands.add_parser(
        "run",
        parents=[
            _vocabulary(writes=True),
            vocabulary(
                parallel_runs={"default": os.cpu_count() or 1, "help": "trainings side by side (default: the cores)"}
            ),
        ],
        help="train (and evaluate) every run of an experiment that is not done yet",
    )
    _grid_arguments(run)
    run.add_argument(
        "--redo-damaged",
        action="store_true",
        help="move damaged finished runs to <out>/<experiment>/damaged/ and train them again (default: refuse)",
    )
    add_deprecated_alias(run, "--workers", "--parallel-runs", type=positive_int)
    run.add_argument("--ray-address", help="run as Ray tasks on this cluster ('host:port' or 'auto')")
    run.add_argument(
        "--save-freq",
        type=save_freq,
        default=None,
        metavar="STEPS",
        help="checkpoint every STEPS environment steps (rounded up to whole iterations), so that an interrupted "
        "run continues from its newest checkpoint when the command is run again; the race evaluation (table1) has "
        "one point per checkpoint and one for the final model, so --save-freq 50000 gives a point every 50k steps; "
        "0: no checkpoints, the race has the final point only (default: 500000)",
    )
    show = commands.add_parser(
        "list",
        parents=[_vocabulary(writes=False)],
        help="print the runs of an experiment, their state and commands (no experiment: the experiments)",
    )
    _grid_arguments(show, optional_name=True)
    report = commands.add_parser(
        "report",
        parents=[vocabulary(out={"default": "results", "help": "results folder (default: results/)"})],
        help="write tables and plots of the finished runs under OUT/report/",
    )
    report.add_argument("name", choices=list(EXPERIMENTS), help="the experiment")
    evaluate = commands.add_parser("evaluate", help="evaluate one trained run folder (done by `run`)")
    evaluate.add_argument("run_dir", help="the run's folder")
    evaluate.add_argument(
        "--evaluations",
        nargs="+",
        metavar="NAME",
        help=f"only these evaluations ({', '.join(EVALUATIONS)}), added to the run's spec.json if it lacks them "
        "(e.g. race for a run trained before table1 named it); the others' entries in evaluation.json and their "
        "files are kept (default: every evaluation of spec.json, anew)",
    )
    return parser


def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    """
    :param argv: the arguments (``None``: ``sys.argv[1:]``)
    :return: the parsed arguments
    """
    return build_parser().parse_args(argv)


def main(argv: Sequence[str] | None = None) -> int:
    """
    :param argv: the arguments (``None``: ``sys.argv[1:]``)
    :return: the exit status
    """
    lifeline.watch_parent()  # started by a runner: end with it
    args = parse_args(argv)
    if args.command == "list" and args.name is None:
        print(f"experiments (`{PROGRAM} list NAME` prints the runs of one):")
        print("\n".join(f"  {name:<11} {experiment.description}" for name, experiment in EXPERIMENTS.items()))
        return 0
    if args.command == "evaluate":
        if args.evaluations:
            try:
                add_evaluations(load_spec(Path(args.run_dir)), args.evaluations)
            except ValueError as error:  # an unknown evaluation, or one that does not apply to the run
                print(f"error: {error}", file=sys.stderr)
                return 2
        evaluation = evaluate_run(args.run_dir, args.evaluations)
        if "stoc" in evaluation:  # the returns
            print(f"stoc {evaluation['stoc']['return_mean']:.2f}, mean {evaluation['mean']['return_mean']:.2f}")
        if "race" in evaluation:
            race = evaluation["race"]
            reached = race["steps_to_threshold"]
            print(
                f"race: threshold {race['threshold']:g} "
                + (f"reached at {reached} steps" if reached is not None else "not reached")
                + f", best return {race['best_return']:.2f} over {race['checkpoints']} points"
            )
        if "clock" in evaluation:
            clock = evaluation["clock"]
            seconds = clock["seconds_to_threshold"]
            print(
                f"clock: threshold {clock['threshold']:g} "
                + (f"reached at {seconds:.0f} s of training" if seconds is not None else "not reached")
                + f", best return {clock['best_return']:.2f}, {clock['steps_per_s']:.0f} steps/s"
            )
        return 0
    if args.command == "report":
        from sb3_npg.experiments.report import write_report  # pandas and matplotlib: the plots extra

        try:
            written = write_report(args.name, args.out)  # a LeftOut warning for each damaged run folder
        except (FileNotFoundError, ValueError) as error:
            print(f"error: {error}", file=sys.stderr)
            return 2
        for path in written.values():
            print(f"wrote {path}")
        return 0

    if len(args.seeds) == 1 and args.seeds[0] > 0:
        # --seeds was a count before it became a list: say so where an old command would now train one other seed.
        print(
            f"note: --seeds is a list of seeds: this runs seed {args.seeds[0]} only "
            f"(for seeds 0 to {args.seeds[0] - 1}, pass --seeds {' '.join(map(str, range(args.seeds[0])))})",
            file=sys.stderr,
        )
    try:
        specs = build_grid(
            args.name,
            seeds=args.seeds,
            budget=args.budget,
            steps=args.steps,
            clock_s=args.budget_s,
            only=args.only,
            extra_params=_checked_params(args.hyperparams),
            eval_episodes=args.eval_episodes,
            robustness_episodes=args.robustness_episodes,
        )
    except ValueError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    if args.command == "list":
        for spec in specs:
            print(f"{run_state(spec, args.out):<10} {spec.run_id}: {spec.shell_command(args.out)}")
        return 0
    try:
        with lock_runs(Path(args.out) / get_experiment(args.name).runs_folder):
            return _run(args, specs)
    except (RunnerBusy, RayUnreachable) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    except Stopped as stop:
        print(
            f"stopped by {stop}: finished runs are kept; run the same command again to resume (unfinished runs "
            "continue from their newest checkpoint)",
            file=sys.stderr,
        )
        return 128 + stop.signum
    except KeyboardInterrupt:
        print(
            "interrupted: finished runs are kept; run the same command again to resume (unfinished runs continue "
            "from their newest checkpoint)",
            file=sys.stderr,
        )
        return 130


def _run(args: argparse.Namespace, specs: list[RunSpec]) -> int:
    """The ``run`` command, under the runs folder's lock."""
    states = {spec.run_id: run_state(spec, args.out) for spec in specs}
    different = [spec for spec in specs if states[spec.run_id] == "different"]
    if different:
        print(
            "These run folders hold runs, finished or interrupted, made with other settings; they are kept. Run "
            "them with the settings they were made with (an interrupted one then continues from its newest "
            "checkpoint), use another --out, or delete them to start them again:\n  "
            + "\n  ".join(
                f"{spec.folder(args.out)}: {training_differences(spec, spec.folder(args.out))}" for spec in different
            ),
            file=sys.stderr,
        )
        return 2
    damaged = [spec for spec in specs if states[spec.run_id] == "damaged"]
    if damaged and not args.redo_damaged:
        print(
            "These run folders hold finished runs whose marker (run.json) or files are damaged; they are kept. "
            "Repair or remove them, or pass --redo-damaged to move them aside and train them again:\n  "
            + "\n  ".join(f"{spec.folder(args.out)}: {run_damage(spec.folder(args.out))}" for spec in damaged),
            file=sys.stderr,
        )
        return 2
    for spec in damaged:
        print(f"moved the damaged run {spec.run_id} to {move_aside(spec, args.out)}", file=sys.stderr)
    pending = [spec for spec in specs if states[spec.run_id] != "done"]
    print(f"{args.name}: {len(specs)} runs, {len(specs) - len(pending)} done, {len(pending)} to run", flush=True)
    save_freq = SAVE_FREQ if args.save_freq is None else args.save_freq
    prepare = get_experiment(args.name).prepare
    if prepare is not None and pending:
        prepare(pending, args.out)
    with stop_on_signals():
        if args.ray_address:
            results = run_ray(pending, args.out, args.ray_address, save_freq=save_freq)
        else:
            results = run_local(pending, args.out, args.parallel_runs, save_freq=save_freq)
    failed = [result for result in results if result.status not in ("done", "skipped")]
    for result in failed:
        print(f"{result.status}: {result.run_id} {result.message}", file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
