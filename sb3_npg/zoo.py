"""
rl-baselines3-zoo with NPG: ``sb3-npg zoo <command> [zoo flags]`` or ``python -m sb3_npg.zoo <command> ...``.

Each command runs rl_zoo3's own entry point, with every one of its flags, after adding the algorithm ``npg``
to ``rl_zoo3.ALGOS`` (``trpo``, the paper's neural-network baseline, is already there), NPG's Optuna sampler
to the zoo's ``HYPERPARAMS_SAMPLER`` and the ``Simple*-v0`` tasks of :mod:`simplepol_envs` to gymnasium's
registry. rl_zoo3 has no plugin mechanism; extending its registries from a wrapper is its documented way, and
:mod:`sb3_npg.zoo_patches` lists every patch of rl_zoo3 that the commands run with, and why.

Differences from ``python -m rl_zoo3.<command>``:

- ``-conf`` names a shipped config by its file name from any install (``-conf npg_rff.yml``, ``-conf npg_rff``, or
  the checkout's ``zoo_configs/npg_rff.yml``; a path that exists wins; :func:`shipped_config`);
- ``train`` checks ``--save-freq`` (an integer >= 1, or -1: none), and ``-f``/``-tb`` (a folder it can write), with
  usage errors naming the option; ``enjoy`` checks ``-n``;
- ``enjoy`` and ``record_video`` run the newest run folder that has a model (the zoo picks the newest, which has
  none when its training failed or was stopped), and say so;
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
- the plots reach files without a display (:mod:`sb3_npg.zoo_plots`): ``plot_train -o FILE`` (else, headless,
  ``<-f>/<algo>/plot_train.png``), ``all_plots`` beside its ``-o`` pickle, ``plot_from_file`` in the format its ``-o``
  name asks for, and a usage error for a results file of single runs;
- started by the experiment runner, a command ends when the runner does, even by SIGKILL
  (:mod:`sb3_npg.lifeline`).
"""

import os

# Before huggingface_hub is imported (by rl_zoo3): the zoo's commands run offline.
os.environ.setdefault("HF_HUB_OFFLINE", "1")

import argparse
import re
import runpy
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

import rl_zoo3.enjoy
import rl_zoo3.train

from sb3_npg import lifeline
from sb3_npg.configs import DEFAULT_CONFIG, ConfigError, check_config_file, config_file, config_names
from sb3_npg.zoo_args import PROGRAM, known_options, note, option_value, usage_error, zoo_argv
from sb3_npg.zoo_patches import (
    ALGO,
    no_download,
    npg_record_training,
    npg_train,
    usage_errors,
)
from sb3_npg.zoo_plots import PLOT_COMMANDS
from simplepol_envs.extras import import_extra
from simplepol_envs.vocabulary import folder_problem

#: Where ``enjoy``/``record_video``/``record_training`` look for agents unless ``-f/--folder`` says otherwise.
DEFAULT_FOLDER = "logs"


def _with_default_folder(args: Sequence[str]) -> list[str]:
    # argparse keeps the last value of an option, so a user's -f/--folder after this one wins.
    return ["--folder", DEFAULT_FOLDER, *args]


def _check_integer(
    command: str, args: Sequence[str], names: tuple[str, ...], rule: str, holds: Callable[[int], bool], hint: str = ""
) -> None:
    """Exit with a usage error when option ``names`` is given a value that is not an integer keeping ``holds``."""
    value = option_value(args, *names)
    if value is None:
        return
    try:
        valid = holds(int(value))
    except ValueError:
        valid = False
    if not valid:
        usage_error(command, f"{'/'.join(names)} must be {rule}, got {value!r}{hint}")


def _check_folders(command: str, args: Sequence[str], *options: tuple[str, ...]) -> None:
    """Exit with a usage error naming the option when a folder to write into is a file, or cannot be written."""
    for names in options:
        value = option_value(args, *names)
        problem = folder_problem(value) if value else None  # the zoo's "" (no TensorBoard) writes nothing
        if problem is not None:
            usage_error(command, f"argument {'/'.join(names)}: {problem}")


def shipped_config(conf: str) -> str:
    """
    The ``-conf`` to hand the zoo: a path that exists, as given; else a config sb3-npg ships, named by its file name
    with or without ``.yml`` (``npg_rff.yml``, ``npg_rff``; also ``zoo_configs/npg_rff.yml``, the checkout's path,
    from any install).

    :param conf: the ``-conf`` value
    :return: the file to read
    """
    path = Path(conf)
    if path.exists() or path.parent not in (Path("."), Path("zoo_configs")):
        return conf
    name = path.name if path.suffix in (".yml", ".yaml") else f"{path.name}.yml"
    return str(config_file(name)) if name in config_names() else conf


def train(args: Sequence[str]) -> None:
    """
    ``rl_zoo3.train`` (training, ``-optimize`` hyperparameter search), with NPG's search additions.

    :param args: the zoo's ``train`` flags
    """
    args = list(args)
    keep = " (leave it out to train the config's n_timesteps)"
    _check_integer("train", args, ("-n", "--n-timesteps"), "an integer >= 1", lambda n: n >= 1, keep)
    checkpoints = "an integer >= 1, or -1 (the default: no checkpoints)"
    _check_integer("train", args, ("--save-freq",), checkpoints, lambda n: n >= 1 or n == -1)
    _check_folders("train", args, ("-f", "--log-folder"), ("-tb", "--tensorboard-log"))
    algo = option_value(args, "--algo")
    conf = option_value(args, "-conf", "--conf-file")
    if conf is not None and shipped_config(conf) != conf:
        conf = shipped_config(conf)
        args = [*args, "-conf", conf]  # argparse keeps the last value
    if algo == ALGO and conf is None:
        args = ["-conf", str(config_file(DEFAULT_CONFIG)), *args]
    try:
        if conf is not None and conf.endswith((".yml", ".yaml")):
            check_config_file(conf, option_value(args, "--env"))
        with zoo_argv("train", args), npg_train():
            rl_zoo3.train.train()
    except ConfigError as error:
        usage_error("train", str(error))


def _model_file(folder: Path, env: str, known: argparse.Namespace) -> Path | None:
    """:return: the model the zoo's ``get_model_path`` loads from a run folder, ``None`` when there is none"""
    if known.load_best:
        candidates = [folder / "best_model.zip"]
    elif known.load_checkpoint is not None:
        candidates = [folder / f"rl_model_{known.load_checkpoint}_steps.zip"]
    elif known.load_last_checkpoint:
        candidates = sorted(folder.glob("rl_model_*_steps.zip"))
    else:
        candidates = [folder / f"{env}.zip"]
    return next((path for path in candidates if path.is_file()), None)


def newest_run_with_a_model(command: str, args: Sequence[str]) -> list[str]:
    """
    The flags of ``enjoy`` or ``record_video`` to run the newest run that has a model: the zoo picks the newest run
    folder (``--exp-id 0``), which has none when its training failed or was stopped, though an older one may have.

    :param command: the command, for the note
    :param args: its flags
    :return: the flags, with ``--exp-id N`` added (and a note) when the newest run has no model but an older one has
    """
    known = known_options(
        args,
        (("--algo",), {}),
        (("--env",), {}),
        (("-f", "--folder"), {}),
        (("--exp-id",), {"type": int, "default": 0}),
        (("--load-best",), {"action": "store_true"}),
        (("--load-checkpoint",), {}),
        (("--load-last-checkpoint",), {"action": "store_true"}),
    )
    if known is None or not (known.algo and known.env and known.folder) or known.exp_id != 0:
        return list(args)
    log_path = Path(known.folder) / known.algo
    pattern = re.compile(rf"{re.escape(known.env)}_(\d+)")
    found = [
        (int(match[1]), entry)
        for entry in (log_path.iterdir() if log_path.is_dir() else ())
        if (match := pattern.fullmatch(entry.name)) and entry.is_dir()
    ]
    runs = sorted(found, reverse=True)
    if not runs or _model_file(runs[0][1], known.env, known) is not None:
        return list(args)
    older = next(((run_id, folder) for run_id, folder in runs if _model_file(folder, known.env, known)), None)
    if older is None:
        note(
            command, f"no run folder of {known.env} in {log_path} has a model (a training that failed or was stopped?)"
        )
        return list(args)
    note(
        command,
        f"the newest run folder, {runs[0][1]}, has no model (a training that failed or was stopped?): "
        f"using {older[1]}, the newest that has one (--exp-id {older[0]} says so; give --exp-id to choose)",
    )
    return [*args, "--exp-id", str(older[0])]


def enjoy(args: Sequence[str]) -> None:
    """
    ``rl_zoo3.enjoy``: run a trained agent, reading ``logs/`` by default, never downloading, and from the newest run
    that has a model (see :func:`newest_run_with_a_model`).

    :param args: the zoo's ``enjoy`` flags
    """
    _check_integer("enjoy", args, ("-n", "--n-timesteps"), "an integer >= 1", lambda n: n >= 1)
    args = newest_run_with_a_model("enjoy", _with_default_folder(args))
    with zoo_argv("enjoy", args), no_download(DEFAULT_FOLDER):
        rl_zoo3.enjoy.enjoy()


def _require_moviepy(command: str) -> None:
    """Fail with the extra to install when moviepy (with which SB3's ``VecVideoRecorder`` writes) is missing."""
    import_extra("moviepy", "video", f"sb3-npg zoo {command}")


def record_video(args: Sequence[str]) -> None:
    """
    ``rl_zoo3.record_video``: record an mp4 of a trained agent (``logs/`` by default).

    :param args: the zoo's ``record_video`` flags
    """
    _require_moviepy("record_video")
    with zoo_argv("record_video", newest_run_with_a_model("record_video", _with_default_folder(args))):
        runpy.run_module("rl_zoo3.record_video", run_name="__main__")


def record_training(args: Sequence[str]) -> None:
    """
    ``rl_zoo3.record_training``: one video of the final, best and checkpoint models (``logs/`` by default).

    :param args: the zoo's ``record_training`` flags
    """
    _require_moviepy("record_training")
    with zoo_argv("record_training", _with_default_folder(args)), npg_record_training():
        runpy.run_module("rl_zoo3.record_training", run_name="__main__")


COMMANDS: dict[str, Callable[[Sequence[str]], None]] = {
    "train": train,
    "enjoy": enjoy,
    "record_video": record_video,
    "record_training": record_training,
    **PLOT_COMMANDS,
}


USAGE = f"""usage: sb3-npg zoo {{{",".join(COMMANDS)}}} [zoo flags]

rl-baselines3-zoo with the algorithm npg (and the Simple*-v0 tasks). Every command takes the flags of
`python -m rl_zoo3.<command>`; see `sb3-npg zoo <command> -h`. -conf takes a shipped config by its file name
(npg_linear.yml, npg_rff.yml, trpo.yml, ppo.yml; ars.yml and sac.yml for Hopper, HalfCheetah and Walker2d v5).
Without a display, plot_train writes <-f>/<algo>/plot_train.png (or -o FILE), all_plots its figures beside its -o
results, and plot_from_file the format its -o name asks for.

example: sb3-npg zoo train --algo npg --env Hopper-v5 -conf npg_rff.yml -tb runs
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
        print(f"{PROGRAM}: error: unknown command {command!r}, expected one of {list(COMMANDS)}", file=sys.stderr)
        raise SystemExit(2)
    lifeline.watch_parent()  # started by the experiment runner: end with it
    with usage_errors():
        COMMANDS[command](args)


if __name__ == "__main__":
    main()
