"""
The zoo's plot commands, ``plot_train``, ``all_plots`` and ``plot_from_file`` of ``rl_zoo3.plots`` (imported when run:
they need ``rl_zoo3[plots]``, seaborn, ...), with what they leave unsaid said: the run folders they leave out, and
why; and figures that reach a file on a machine without a display, where the zoo's ``plt.show()`` shows nothing.
"""

from __future__ import annotations

import argparse
import pickle
import re
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from sb3_npg.zoo_args import known_options, note, run_folders, usage_error, zoo_argv
from sb3_npg.zoo_patches import patched


def _check_plot_train(args: Sequence[str]) -> None:
    """
    Say which run folders ``plot_train`` leaves out and why (it skips them silently): no Monitor files, or fewer
    finished episodes than its rolling window (``-w``, 100 by default).
    """
    known = known_options(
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
        usage_error("plot_train", f"no folder {log_path}: -f is a zoo log folder, with <algo>/<env>_<n>/ run folders")
    folders = run_folders(log_path, known.env)
    if not folders:
        usage_error("plot_train", f"no run folder of {' '.join(known.env)} in {log_path}")
    for folder in folders:
        try:
            episodes = load_results(str(folder))
        except LoadMonitorResultsError:
            note("plot_train", f"{folder} has no Monitor files (*.monitor.csv): not drawn")
            continue
        if known.max_timesteps is not None:
            episodes = episodes[episodes.l.cumsum() <= known.max_timesteps]
        if len(episodes) < known.episode_window:
            fix = f"-w {len(episodes)} draws it" if len(episodes) else "it has no finished episode"
            note(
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
    known = known_options(
        args,
        (("-a", "--algos"), {"nargs": "+"}),
        (("-e", "--env"), {"nargs": "+"}),
        (("-f", "--exp-folders"), {"nargs": "+"}),
    )
    if known is None:
        return
    if not (known.algos and known.env and known.exp_folders):
        usage_error("all_plots", "-a/--algos, -e/--env and -f/--exp-folders are required")
    evaluated, missing = [], []
    for algo in known.algos:
        for exp_folder in known.exp_folders:
            log_path = Path(exp_folder) / algo.lower()
            if log_path.is_dir():
                for folder in run_folders(log_path, known.env):
                    (evaluated if (folder / "evaluations.npz").is_file() else missing).append(folder)
    searched = f"{' '.join(known.env)} ({' '.join(known.algos)}) in {' '.join(known.exp_folders)}"
    if not evaluated and not missing:
        usage_error("all_plots", f"no run folder of {searched}: -f is a zoo log folder, with <algo>/<env>_<n>/ runs")
    why = (
        "all_plots draws the evaluations made during training, which the zoo writes only with --eval-freq N > 0 "
        "(every N steps; --eval-freq -1 turns them off)"
    )
    if not evaluated:
        usage_error(
            "all_plots",
            f"no evaluations.npz in any run folder of {searched}: {why}. Train with --eval-freq, or draw the "
            "training episodes (Monitor files) with `sb3-npg zoo plot_train`",
        )
    for folder in missing:
        note("all_plots", f"no evaluations.npz in {folder}: left out ({why})")


#: What each plot command checks before the zoo's runs.
_PLOT_CHECKS: dict[str, Callable[[Sequence[str]], None]] = {
    "plot_train": _check_plot_train,
    "all_plots": _check_all_plots,
}


def headless() -> bool:
    """:return: whether matplotlib draws without a display (a backend that is not interactive: nothing shown)"""
    from matplotlib import pyplot as plt

    return plt.get_backend().lower() in {"agg", "cairo", "pdf", "pgf", "ps", "svg", "template"}


def save_figures(stem: Path) -> list[Path]:
    """
    Save every open figure, ``<stem>.png`` for one, ``<stem>_<figure label>.png`` each for several.

    :param stem: the files' path without its suffix
    :return: the files written
    """
    from matplotlib import pyplot as plt

    numbers = plt.get_fignums()
    written = []
    for number in numbers:
        figure = plt.figure(number)
        label = re.sub(r"[^A-Za-z0-9._-]+", "_", figure.get_label() or str(number)).strip("_")
        path = stem.with_name(f"{stem.name}_{label}.png") if len(numbers) > 1 else stem.with_suffix(".png")
        path.parent.mkdir(parents=True, exist_ok=True)
        figure.savefig(path)
        written.append(path)
    return written


def _figures_to_files(command: str, stem: Path | None) -> Callable[..., None]:
    """:return: a ``plt.show`` that saves the figures (into ``stem``; ``None``: shows them) and says where they went"""
    from matplotlib import pyplot as plt

    show = plt.show

    def save_or_show(*args: Any, **kwargs: Any) -> None:
        if stem is None:
            show(*args, **kwargs)
            return
        for path in save_figures(stem):
            note(command, f"wrote {path}")

    return save_or_show


def _plot_train_output(args: list[str]) -> tuple[list[str], Path | None]:
    """
    ``plot_train``'s figure: into ``-o/--output FILE`` (an option the zoo's ``plot_train`` lacks; taken out of the
    flags handed to it) or, with no display, into ``<-f>/<algo>/plot_train.png``; else shown.

    :return: the zoo's flags, and the figure's file stem (``None``: show it)
    """
    parser = argparse.ArgumentParser(add_help=False)
    parser.add_argument("-o", "--output")
    known, rest = parser.parse_known_args(args)
    if known.output is not None:
        return rest, Path(known.output).with_suffix("")
    folders = known_options(rest, (("-a", "--algo"), {}), (("-f", "--exp-folder"), {}))
    if headless() and folders is not None and folders.algo and folders.exp_folder:
        return rest, Path(folders.exp_folder) / folders.algo / "plot_train"
    return rest, None


def _all_plots_output(args: list[str]) -> tuple[list[str], Path | None]:
    """``all_plots``'s figures, with no display: beside its ``-o`` pickle (``<o>_<figure>.png``), else not saved"""
    known = known_options(args, (("-o", "--output"), {}), (("--no-display",), {"action": "store_true"}))
    if known is None or known.output is None or known.no_display or not headless():
        return args, None
    return args, Path(known.output)


def _plot_from_file_output(args: list[str]) -> tuple[list[str], Path | None]:
    """
    ``plot_from_file``'s figure in the format its ``-o`` file name asks for (the zoo writes SVG unless ``--format``
    says otherwise, whatever the name); a results file of fewer than two runs a usage error (the zoo's curves then
    end in ``min() arg is an empty sequence``).
    """
    known = known_options(args, (("-i", "--input"), {}), (("-o", "--output"), {}), (("--format",), {}))
    if known is None:
        return args, None
    if known.input is None:
        usage_error("plot_from_file", "-i/--input is required: the results file all_plots wrote with -o")
    _check_results(known.input)
    suffix = Path(known.output).suffix.lstrip(".").lower() if known.output else ""
    if known.format is None and suffix:
        args = [*args, "--format", suffix]
    return args, None


def _check_results(name: str) -> None:
    """
    Exit with a usage error for a results file ``plot_from_file`` cannot draw: missing, or an entry whose final
    evaluations are one number in every env. ``all_plots`` keeps one number when a folder holds one run, or its runs
    evaluated one episode each; ``plot_from_file`` skips such an env and, when it skips them all, ends in
    ``min() arg is an empty sequence``.
    """
    path = Path(name if name.endswith(".pkl") else f"{name}.pkl")
    if not path.is_file():
        usage_error("plot_from_file", f"-i {name}: no file {path} (all_plots -o NAME writes NAME.pkl)")
    with open(path, "rb") as file:
        results = pickle.load(file)
    envs = {env: entries for env, entries in results.items() if env != "results_table" and isinstance(entries, dict)}
    if not envs:
        return
    for key in next(iter(envs.values())):
        finals = [entries[key].get("last_evals") for entries in envs.values() if isinstance(entries.get(key), dict)]
        if finals and all(np.ndim(final) == 0 for final in finals):
            usage_error(
                "plot_from_file",
                f"-i {path}: {key} has one final score per env, not one per run, so there is nothing to compare: "
                "all_plots keeps one number when a folder holds a single run or its runs evaluated one episode each. "
                "Train two runs or more (--seed) with --eval-episodes 2 or more",
            )


#: How each plot command's figures reach a file: its flags -> the flags for the zoo and the figures' file stem.
_OUTPUTS: dict[str, Callable[[list[str]], tuple[list[str], Path | None]]] = {
    "plot_train": _plot_train_output,
    "all_plots": _all_plots_output,
    "plot_from_file": _plot_from_file_output,
}


def _plot(command: str) -> Callable[[Sequence[str]], None]:
    """A plot command of ``rl_zoo3.plots``, imported when run (it needs ``rl_zoo3[plots]``: seaborn, ...)."""

    def run(args: Sequence[str]) -> None:
        import rl_zoo3.plots
        from matplotlib import pyplot as plt

        args, stem = _OUTPUTS[command](list(args))
        _PLOT_CHECKS.get(command, lambda _: None)(args)
        with zoo_argv(command, args), patched(plt, "show", _figures_to_files(command, stem)):
            getattr(rl_zoo3.plots, command)()

    checked = " (run folders it leaves out are named, with why)" if command in _PLOT_CHECKS else ""
    run.__doc__ = f"``rl_zoo3.{command}``{checked}.\n\n:param args: the zoo's ``{command}`` flags"
    return run


#: The plot commands of the zoo.
PLOT_COMMANDS: dict[str, Callable[[Sequence[str]], None]] = {
    command: _plot(command) for command in ("plot_train", "plot_from_file", "all_plots")
}
