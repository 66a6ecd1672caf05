"""
rl-baselines3-zoo with NPG: ``sb3-npg-zoo <command> [zoo flags]`` or ``python -m sb3_npg.zoo <command> ...``.

Each command runs rl_zoo3's own entry point, with every one of its flags, after adding the algorithm ``npg``
to ``rl_zoo3.ALGOS`` (``trpo``, the paper's neural-network baseline, is already there), NPG's Optuna sampler
to the zoo's ``HYPERPARAMS_SAMPLER`` and the ``Simple*-v0`` tasks of :mod:`simplepol_envs` to gymnasium's
registry. rl_zoo3 has no plugin mechanism; extending its registries from a wrapper is its documented way, and
:mod:`sb3_npg.zoo_patches` lists every patch of rl_zoo3 that the commands run with, and why.

Differences from ``python -m rl_zoo3.<command>``:

- ``train --algo npg`` without ``-conf`` reads the shipped ``npg_linear.yml`` (:mod:`sb3_npg.configs`; rl_zoo3 has
  no ``npg.yml``);
- ``train`` of a configuration of a :mod:`simplepol_envs` task that has no entry in the ``-conf`` file (a variant
  added to ``simplepol_envs.TASKS``) uses the entry of the task's Diverse configuration, and says so; the zoo
  would stop with "Hyperparameters not found";
- ``enjoy``, ``record_video`` and ``record_training`` read ``logs/`` by default instead of
  ``rl-trained-agents/``, and never download from the Hugging Face hub;
- ``record_training`` runs this module's ``record_video`` (so that ``npg`` is known) and uses the ffmpeg of
  ``imageio-ffmpeg`` when there is none on the ``PATH``;
- ``train --save-freq N`` checkpoints also hold the VecNormalize statistics of their step
  (``rl_model_vecnormalize_<steps>_steps.pkl``; the zoo's checkpoints leave them out, so a normalized run could
  not be continued from one);
- ``train --algo npg -params n_workers:N`` samples with ``N`` workers (``NPG(n_workers=N)``; add
  ``sampler_kwargs:"dict(ray_address='HOST:6379')"`` for Ray actors). A config with fewer than ``N`` env copies gets
  ``n_envs = N`` and ``n_steps`` divided to match, so the batch ``n_steps * n_envs`` stays the config's (printed, and
  saved in ``config.yml``); a batch that does not divide is a usage error;
- ``delta: lin_X`` in a config (or ``-params "delta:'lin_X'"``: the zoo evaluates ``-params`` values as Python) is a
  linear schedule of NPG's step size from ``X`` to 0, as the zoo's ``lin_`` learning rates;
- ``train -i/--trained-agent model.zip`` continues the model's step count and TensorBoard curve
  (``learn(..., reset_num_timesteps=False)``; the zoo restarts both at 0): ``-n`` is then the number of steps
  to add, and the curve goes on in the model's TensorBoard run folder. As with the zoo, the VecNormalize
  statistics are read from ``<folder of model.zip>/<env>/vecnormalize.pkl``; where the config normalizes and that
  file is missing, ``train`` stops with an error naming it (the zoo would go on with fresh statistics);
- ``train`` says how many steps it trains when ``n_timesteps`` is not a multiple of ``n_steps * n_envs`` (on-policy
  algorithms train whole iterations), and gives usage errors instead of tracebacks for an unreadable, empty or
  malformed ``-conf`` YAML file and for ``-params`` values that do not evaluate (``delta:abc``);
- ``plot_train`` names the run folders it leaves out (no Monitor files, fewer episodes than its ``-w`` window) and
  ``all_plots`` those without ``evaluations.npz`` (trained with ``--eval-freq -1``), an error when none has one;
- started by the experiment runner, a command ends when the runner does, even by SIGKILL
  (:mod:`sb3_npg.lifeline`).
"""

import os

# Before huggingface_hub is imported (by rl_zoo3): the zoo's commands run offline.
os.environ.setdefault("HF_HUB_OFFLINE", "1")

import argparse
import runpy
import sys
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any, NoReturn

import rl_zoo3.enjoy
import rl_zoo3.train

from sb3_npg import lifeline
from sb3_npg.configs import DEFAULT_CONFIG, ConfigError, check_config_file, config_file
from sb3_npg.zoo_patches import (
    ALGO,
    no_download,
    npg_record_training,
    npg_train,
    patched,
    usage_errors,
)
from simplepol_envs.extras import import_extra

#: Where ``enjoy``/``record_video``/``record_training`` look for agents unless ``-f/--folder`` says otherwise.
DEFAULT_FOLDER = "logs"


@contextmanager
def _argv(command: str, args: Sequence[str]) -> Iterator[None]:
    """Run a zoo entry point (which parses ``sys.argv``) on ``args``."""
    with patched(sys, "argv", [f"sb3-npg-zoo {command}", *args]):
        yield


def _option_value(args: Sequence[str], *names: str) -> str | None:
    """:return: the value given to option ``names`` in ``args`` (abbreviations included, as argparse reads it)."""
    parser = argparse.ArgumentParser(add_help=False)
    parser.add_argument(*names, dest="value", default=None)
    known, _ = parser.parse_known_args(list(args))
    return known.value


def _with_default_folder(args: Sequence[str]) -> list[str]:
    # argparse keeps the last value of an option, so a user's -f/--folder after this one wins.
    return ["--folder", DEFAULT_FOLDER, *args]


def _usage_error(command: str, message: str) -> NoReturn:
    """Exit as argparse does on a usage error: the message on stderr, status 2."""
    print(f"sb3-npg-zoo {command}: error: {message}", file=sys.stderr)
    raise SystemExit(2)


def _check_n_timesteps(args: Sequence[str]) -> None:
    """Exit with a usage error when ``-n`` is given but not a positive integer (the zoo would train its config's)."""
    value = _option_value(args, "-n", "--n-timesteps")
    if value is None:
        return
    try:
        valid = int(value) >= 1
    except ValueError:
        valid = False
    if not valid:
        _usage_error(
            "train",
            f"-n/--n-timesteps must be an integer >= 1, got {value!r} (leave it out to train the config's n_timesteps)",
        )


def train(args: Sequence[str]) -> None:
    """
    ``rl_zoo3.train`` (training, ``-optimize`` hyperparameter search), with NPG's search additions.

    :param args: the zoo's ``train`` flags
    """
    args = list(args)
    _check_n_timesteps(args)
    algo = _option_value(args, "--algo")
    conf = _option_value(args, "-conf", "--conf-file")
    if algo == ALGO and conf is None:
        args = ["-conf", str(config_file(DEFAULT_CONFIG)), *args]
    try:
        if conf is not None and conf.endswith((".yml", ".yaml")):
            check_config_file(conf, _option_value(args, "--env"))
        with _argv("train", args), npg_train():
            rl_zoo3.train.train()
    except ConfigError as error:
        _usage_error("train", str(error))


def enjoy(args: Sequence[str]) -> None:
    """
    ``rl_zoo3.enjoy``: run a trained agent, reading ``logs/`` by default and never downloading.

    :param args: the zoo's ``enjoy`` flags
    """
    with _argv("enjoy", _with_default_folder(args)), no_download(DEFAULT_FOLDER):
        rl_zoo3.enjoy.enjoy()


def _require_moviepy(command: str) -> None:
    """Fail with the extra to install when moviepy (with which SB3's ``VecVideoRecorder`` writes) is missing."""
    import_extra("moviepy", "video", f"sb3-npg-zoo {command}")


def record_video(args: Sequence[str]) -> None:
    """
    ``rl_zoo3.record_video``: record an mp4 of a trained agent (``logs/`` by default).

    :param args: the zoo's ``record_video`` flags
    """
    _require_moviepy("record_video")
    with _argv("record_video", _with_default_folder(args)):
        runpy.run_module("rl_zoo3.record_video", run_name="__main__")


def record_training(args: Sequence[str]) -> None:
    """
    ``rl_zoo3.record_training``: one video of the final, best and checkpoint models (``logs/`` by default).

    :param args: the zoo's ``record_training`` flags
    """
    _require_moviepy("record_training")
    with _argv("record_training", _with_default_folder(args)), npg_record_training():
        runpy.run_module("rl_zoo3.record_training", run_name="__main__")


def _known(args: Sequence[str], *options: tuple[tuple[str, ...], dict[str, Any]]) -> argparse.Namespace | None:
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


def _note(command: str, message: str) -> None:
    print(f"sb3-npg-zoo {command}: {message}", file=sys.stderr)


def _run_folders(log_path: Path, envs: Sequence[str]) -> list[Path]:
    """:return: the zoo's run folders of ``envs`` in ``<folder>/<algo>`` (a name containing the env id, as the zoo)"""
    return [entry for entry in sorted(log_path.iterdir()) if entry.is_dir() and any(env in entry.name for env in envs)]


def _check_plot_train(args: Sequence[str]) -> None:
    """
    Say which run folders ``plot_train`` leaves out and why (it skips them silently): no Monitor files, or fewer
    finished episodes than its rolling window (``-w``, 100 by default).
    """
    known = _known(
        args,
        (("-a", "--algo"), {}),
        (("-e", "--env"), {"nargs": "+"}),
        (("-f", "--exp-folder"), {}),
        (("-max", "--max-timesteps"), {"type": int}),
        (("-w", "--episode-window"), {"type": int, "default": 100}),
    )
    if known is None or known.algo is None or not known.env or known.exp_folder is None:
        return
    from stable_baselines3.common.monitor import LoadMonitorResultsError, load_results

    log_path = Path(known.exp_folder) / known.algo
    if not log_path.is_dir():
        _usage_error("plot_train", f"no folder {log_path}: -f is a zoo log folder, with <algo>/<env>_<n>/ run folders")
    folders = _run_folders(log_path, known.env)
    if not folders:
        _usage_error("plot_train", f"no run folder of {' '.join(known.env)} in {log_path}")
    for folder in folders:
        try:
            episodes = load_results(str(folder))
        except LoadMonitorResultsError:
            _note("plot_train", f"{folder} has no Monitor files (*.monitor.csv): not drawn")
            continue
        if known.max_timesteps is not None:
            episodes = episodes[episodes.l.cumsum() <= known.max_timesteps]
        if len(episodes) < known.episode_window:
            fix = f"-w {len(episodes)} draws it" if len(episodes) else "it has no finished episode"
            _note(
                "plot_train",
                f"{folder}: {len(episodes)} finished episodes, fewer than the rolling window of {known.episode_window} "
                f"(-w/--episode-window): not drawn; {fix}",
            )


def _check_all_plots(args: Sequence[str]) -> None:
    """
    Say why ``all_plots`` draws nothing for a run: it reads the evaluations made during training
    (``<run>/evaluations.npz``, written by the zoo's ``EvalCallback`` every ``--eval-freq`` steps), which a run
    trained with ``--eval-freq -1`` does not have. Exit with an error when no run has them.
    """
    known = _known(
        args,
        (("-a", "--algos"), {"nargs": "+"}),
        (("-e", "--env"), {"nargs": "+"}),
        (("-f", "--exp-folders"), {"nargs": "+"}),
    )
    if known is None:
        return
    if not (known.algos and known.env and known.exp_folders):
        _usage_error("all_plots", "-a/--algos, -e/--env and -f/--exp-folders are required")
    evaluated, missing = [], []
    for algo in known.algos:
        for exp_folder in known.exp_folders:
            log_path = Path(exp_folder) / algo.lower()
            if log_path.is_dir():
                for folder in _run_folders(log_path, known.env):
                    (evaluated if (folder / "evaluations.npz").is_file() else missing).append(folder)
    searched = f"{' '.join(known.env)} ({' '.join(known.algos)}) in {' '.join(known.exp_folders)}"
    if not evaluated and not missing:
        _usage_error("all_plots", f"no run folder of {searched}: -f is a zoo log folder, with <algo>/<env>_<n>/ runs")
    why = (
        "all_plots draws the evaluations made during training, which the zoo writes only with --eval-freq N > 0 "
        "(every N steps; --eval-freq -1 turns them off)"
    )
    if not evaluated:
        _usage_error(
            "all_plots",
            f"no evaluations.npz in any run folder of {searched}: {why}. Train with --eval-freq, or draw the "
            "training episodes (Monitor files) with `sb3-npg-zoo plot_train`",
        )
    for folder in missing:
        _note("all_plots", f"no evaluations.npz in {folder}: left out ({why})")


#: What each plot command checks before the zoo's runs.
_PLOT_CHECKS: dict[str, Callable[[Sequence[str]], None]] = {
    "plot_train": _check_plot_train,
    "all_plots": _check_all_plots,
}


def _plot(command: str) -> Callable[[Sequence[str]], None]:
    """A plot command of ``rl_zoo3.plots``, imported when run (it needs ``rl_zoo3[plots]``: seaborn, ...)."""

    def run(args: Sequence[str]) -> None:
        import rl_zoo3.plots

        _PLOT_CHECKS.get(command, lambda _: None)(args)
        with _argv(command, args):
            getattr(rl_zoo3.plots, command)()

    checked = " (run folders it leaves out are named, with why)" if command in _PLOT_CHECKS else ""
    run.__doc__ = f"``rl_zoo3.{command}``{checked}.\n\n:param args: the zoo's ``{command}`` flags"
    return run


COMMANDS: dict[str, Callable[[Sequence[str]], None]] = {
    "train": train,
    "enjoy": enjoy,
    "record_video": record_video,
    "record_training": record_training,
    "plot_train": _plot("plot_train"),
    "plot_from_file": _plot("plot_from_file"),
    "all_plots": _plot("all_plots"),
}


USAGE = f"""usage: sb3-npg-zoo {{{",".join(COMMANDS)}}} [zoo flags]

rl-baselines3-zoo with the algorithm npg (and the Simple*-v0 tasks). Every command takes the flags of
`python -m rl_zoo3.<command>`; see `sb3-npg-zoo <command> -h`.

example: sb3-npg-zoo train --algo npg --env Hopper-v5 -conf zoo_configs/npg_linear.yml -tb runs
"""


def main(argv: Sequence[str] | None = None) -> None:
    """
    Run a zoo command.

    :param argv: ``[command, *flags]``; ``sys.argv[1:]`` by default
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help"):
        print(USAGE, end="", file=sys.stdout if argv else sys.stderr)
        raise SystemExit(0 if argv else 2)
    command, *args = argv
    if command not in COMMANDS:
        print(USAGE, end="", file=sys.stderr)
        print(f"sb3-npg-zoo: error: unknown command {command!r}, expected one of {list(COMMANDS)}", file=sys.stderr)
        raise SystemExit(2)
    lifeline.watch_parent()  # started by the experiment runner: end with it
    with usage_errors():
        COMMANDS[command](args)


if __name__ == "__main__":
    main()
