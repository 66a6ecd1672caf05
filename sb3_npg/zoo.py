"""
rl-baselines3-zoo with NPG: ``sb3-npg-zoo <command> [zoo flags]`` or ``python -m sb3_npg.zoo <command> ...``.

Each command runs rl_zoo3's own entry point, with every one of its flags, after adding the algorithm ``npg``
to ``rl_zoo3.ALGOS`` (``trpo``, the paper's neural-network baseline, is already there), NPG's Optuna sampler
to the zoo's ``HYPERPARAMS_SAMPLER`` and the ``Simple*-v0`` tasks of :mod:`simplepol_envs` to gymnasium's
registry. rl_zoo3 has no plugin mechanism; extending its registries from a wrapper is its documented way.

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
  (:mod:`sb3_npg.experiments.lifeline`).
"""

import os

# Before huggingface_hub is imported (by rl_zoo3): the zoo's commands run offline.
os.environ.setdefault("HF_HUB_OFFLINE", "1")

import argparse
import functools
import math
import runpy
import shutil
import subprocess
import sys
import tempfile
import threading
from collections import OrderedDict
from collections.abc import Callable, Iterator, Sequence
from contextlib import ExitStack, contextmanager
from pathlib import Path
from typing import Any, NoReturn
from unittest import mock

import optuna
import rl_zoo3.enjoy
import rl_zoo3.exp_manager
import rl_zoo3.train
import rl_zoo3.utils
import yaml
from rl_zoo3.hyperparams_opt import HYPERPARAMS_CONVERTER, HYPERPARAMS_SAMPLER
from rl_zoo3.utils import ALGOS
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import CheckpointCallback
from stable_baselines3.common.on_policy_algorithm import OnPolicyAlgorithm
from stable_baselines3.common.utils import LinearSchedule
from stable_baselines3.common.vec_env import VecEnv

import simplepol_envs  # noqa: F401  (registers the Simple*-v0 tasks)
from sb3_npg.configs import (
    DEFAULT_CONFIG,
    ConfigError,
    check_config_file,
    config_file,
    entry_source,
    worker_layout,
)
from sb3_npg.experiments import lifeline
from sb3_npg.hyperparams_opt import convert_npg_params, current_context, sample_npg_params, search_context
from sb3_npg.npg import NPG
from simplepol_envs.extras import missing_extra

ALGO = "npg"
#: Where ``enjoy``/``record_video``/``record_training`` look for agents unless ``-f/--folder`` says otherwise.
DEFAULT_FOLDER = "logs"


def register() -> None:
    """Add NPG to the zoo's algorithms, hyperparameter samplers and converters (idempotent)."""
    ALGOS[ALGO] = NPG
    HYPERPARAMS_SAMPLER[ALGO] = sample_npg_params
    HYPERPARAMS_CONVERTER[ALGO] = convert_npg_params


register()


class ExperimentManager(rl_zoo3.exp_manager.ExperimentManager):
    """
    The zoo's experiment manager, plus what NPG's hyperparameter search needs: each trial's sampler sees the
    config (policy, ``policy_kwargs``) and the observation normalization it samples is applied to the trial's
    training and evaluation envs. Other algorithms, and training without ``-optimize``, are unchanged.
    """

    _normalization_lock = threading.Lock()

    def create_callbacks(self) -> None:
        """The zoo's callbacks, with the VecNormalize statistics saved in every checkpoint."""
        super().create_callbacks()
        for callback in self.callbacks:
            if isinstance(callback, CheckpointCallback):
                callback.save_vecnormalize = True  # saved only when the model has a VecNormalize env

    @staticmethod
    def _preprocess_schedules(hyperparams: dict[str, Any]) -> dict[str, Any]:
        """
        The zoo's schedules (``learning_rate: lin_0.001``, ...), and NPG's ``delta: lin_X``: from ``X`` at the start
        to 0 at the end of the training, as the zoo's ``lin_`` learning rates (rl_zoo3 reads ``lin_`` for a fixed
        list of keys only). A number stays a number.

        :param hyperparams: the hyperparameters, changed in place
        :return: them
        """
        hyperparams = rl_zoo3.exp_manager.ExperimentManager._preprocess_schedules(hyperparams)
        delta = hyperparams.get("delta")
        if isinstance(delta, str):
            kind, _, initial = delta.partition("_")
            try:
                start = float(initial)
            except ValueError:
                start = math.nan
            if kind != "lin" or not math.isfinite(start) or start <= 0:
                raise ConfigError(f"delta: {delta!r} is neither a number nor 'lin_X' with X > 0 (e.g. lin_0.05)")
            hyperparams["delta"] = LinearSchedule(start, 0.0, 1.0)
        return hyperparams

    def read_hyperparameters(self) -> tuple[dict[str, Any], dict[str, Any]]:
        """
        The zoo's hyperparameters; for NPG with more sampling workers than env copies, the copies spread to the workers.

        :return: the hyperparameters and the ones saved in ``config.yml``
        """
        with self._entry_of_its_task():
            hyperparams, saved_hyperparams = super().read_hyperparameters()
        if self.continue_training:
            self._check_vecnormalize(hyperparams.get("normalize", False))
        if self.algo == ALGO and spread_env_copies(hyperparams):
            saved_hyperparams = OrderedDict((key, hyperparams[key]) for key in sorted(hyperparams))
        return hyperparams, saved_hyperparams

    @contextmanager
    def _entry_of_its_task(self) -> Iterator[None]:
        """
        While the zoo reads a YAML config that has no entry for a variant of a :mod:`simplepol_envs` task, give it
        the entry of the task's Diverse configuration (:func:`sb3_npg.configs.entry_source`), and say so; the zoo
        saves it in the run's ``config.yml``. rl_zoo3 reads the file inside ``read_hyperparameters`` with no hook
        for the lookup, so its module's ``yaml`` is replaced for the call by one whose ``safe_load`` adds the entry.
        """
        env_id = self.env_name.gym_id
        if not str(self.config).endswith((".yml", ".yaml")):
            yield
            return
        config = check_config_file(self.config, env_id)
        source = entry_source(config, env_id)
        if source in (None, env_id):
            yield
            return
        print(f"{env_id} has no entry in {self.config}: it trains with the entry of {source}, the same task's")

        class WithEntry:
            def __getattr__(self, name: str) -> Any:
                return getattr(yaml, name)

            @staticmethod
            def safe_load(stream: Any) -> Any:
                loaded = yaml.safe_load(stream)
                loaded[env_id] = loaded[source]
                return loaded

        with _patched(rl_zoo3.exp_manager, "yaml", WithEntry()):
            yield

    def _check_vecnormalize(self, normalize: Any) -> None:
        """
        Refuse to continue a model trained on normalized observations without its VecNormalize statistics (the zoo
        would start fresh ones, and the model would see observations scaled unlike the ones it learnt on).

        :param normalize: the config's ``normalize`` (read as the zoo does: a string or a dict normalizes)
        :raise ConfigError: when it normalizes and there is no ``<folder of the model>/<env>/vecnormalize.pkl``
        """
        if not (isinstance(normalize, str | dict) or normalize):
            return
        path = os.path.join(os.path.dirname(self.trained_agent), str(self.env_name), "vecnormalize.pkl")
        if not os.path.exists(path):
            raise ConfigError(
                f"-i {self.trained_agent}: the config normalizes the env (normalize: {normalize!r}) but there is no "
                f"{path}, where the zoo reads the statistics the model was trained with; without it the training "
                "would go on with fresh statistics. Copy the run's <env>/vecnormalize.pkl there (for a checkpoint "
                "rl_model_<steps>_steps.zip: rl_model_vecnormalize_<steps>_steps.pkl, renamed)"
            )

    def learn(self, model: BaseAlgorithm) -> None:
        """
        Train (see rl_zoo3); a model given with ``-i/--trained-agent`` keeps its step count and TensorBoard run.

        :param model: the model
        """
        note = iterations_note(model, self.n_timesteps)
        if note:
            print(note)
        if not self.continue_training:
            super().learn(model)
            return
        # rl_zoo3 calls ``model.learn(n_timesteps, **kwargs)``: continue instead of restarting at step 0. Patched on
        # the class for the call, not on the instance, whose attributes the checkpoints save.
        learn = type(model).learn
        continued = functools.partialmethod(learn, reset_num_timesteps=False)
        with mock.patch.object(type(model), "learn", continued):
            super().learn(model)

    def objective(self, trial: optuna.Trial) -> float:
        """
        Train and evaluate one trial (see rl_zoo3).

        :param trial: the Optuna trial
        :return: the last mean evaluation return
        """
        if self.algo != ALGO:
            return super().objective(trial)
        with search_context(self._hyperparams):
            return super().objective(trial)

    def create_envs(self, n_envs: int, eval_env: bool = False, no_log: bool = False) -> VecEnv:
        """
        Create the (wrapped) vectorized env (see rl_zoo3), normalized as the current trial sampled, if any.

        :param n_envs: number of envs
        :param eval_env: an evaluation env (no reward normalization, frozen statistics)
        :param no_log: no Monitor log files
        :return: the env
        """
        context = current_context()
        if context is None or context.env_hyperparams is None:
            return super().create_envs(n_envs, eval_env=eval_env, no_log=no_log)
        with self._normalization_lock:
            saved = self.normalize, self.normalize_kwargs
            self.normalize, self.normalize_kwargs = False, {}
            try:
                # The zoo's own reading of a ``normalize`` config value.
                self._preprocess_normalization(dict(context.env_hyperparams))
                return super().create_envs(n_envs, eval_env=eval_env, no_log=no_log)
            finally:
                self.normalize, self.normalize_kwargs = saved


def spread_env_copies(hyperparams: dict[str, Any]) -> bool:
    """
    Give each of ``n_workers`` sampling workers an env copy of its own, keeping the batch: with ``n_envs`` below
    ``n_workers``, set ``n_envs = n_workers`` and ``n_steps = n_steps * n_envs / n_workers``
    (:func:`sb3_npg.configs.worker_layout`).

    :param hyperparams: a config's hyperparameters, changed in place
    :return: whether they changed
    :raise ConfigError: when ``n_steps * n_envs`` does not divide by ``n_workers``
    """
    n_workers, n_envs, n_steps = (hyperparams.get(key) for key in ("n_workers", "n_envs", "n_steps"))
    n_envs = 1 if n_envs is None else n_envs
    if not all(isinstance(value, int) and not isinstance(value, bool) for value in (n_workers, n_envs, n_steps)):
        return False
    spread = worker_layout(n_workers, n_envs, n_steps)
    if spread == (n_envs, n_steps):
        return False
    hyperparams["n_envs"], hyperparams["n_steps"] = spread
    print(
        f"n_workers={n_workers}: n_envs {n_envs} -> {n_workers} and n_steps {n_steps} -> {hyperparams['n_steps']} "
        f"(each worker steps whole env copies; the batch stays {n_steps * n_envs} samples)"
    )
    return True


def iterations_note(model: BaseAlgorithm, n_timesteps: int) -> str | None:
    """
    :param model: the model to train
    :param n_timesteps: the steps asked for (``-n`` or the config's ``n_timesteps``)
    :return: for an on-policy model, which trains whole iterations of ``n_steps * n_envs`` steps, a line saying how
        many steps it trains when ``n_timesteps`` is not a multiple of that; else ``None``
    """
    if not isinstance(model, OnPolicyAlgorithm) or n_timesteps <= 0:
        return None
    batch = model.n_steps * model.n_envs
    trained = -(-n_timesteps // batch) * batch
    if trained == n_timesteps:
        return None
    return (
        f"n_timesteps {n_timesteps} is not a multiple of n_steps * n_envs = {model.n_steps} * {model.n_envs} = "
        f"{batch}: {type(model).__name__} trains whole iterations, {trained} steps ({trained // batch} iterations)"
    )


@contextmanager
def _patched(owner: Any, name: str, value: Any) -> Iterator[None]:
    """Set ``owner.name = value`` for the duration of the block."""
    original = getattr(owner, name)
    setattr(owner, name, value)
    try:
        yield
    finally:
        setattr(owner, name, original)


@contextmanager
def _argv(command: str, args: Sequence[str]) -> Iterator[None]:
    """Run a zoo entry point (which parses ``sys.argv``) on ``args``."""
    with _patched(sys, "argv", [f"sb3-npg-zoo {command}", *args]):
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


def _no_download(*args: Any, **kwargs: Any) -> None:
    raise ValueError(
        "sb3_npg.zoo does not download pretrained agents: train one first (`sb3-npg-zoo train ...`) "
        f"and point -f/--folder at its log folder (default: {DEFAULT_FOLDER}/)"
    )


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


def _store_dict(
    self: rl_zoo3.utils.StoreDict,
    parser: argparse.ArgumentParser,
    namespace: argparse.Namespace,
    values: Sequence[str],
    option_string: str | None = None,
) -> None:
    """
    The zoo's ``StoreDict`` action (``-params``, ``--env-kwargs``, ...: ``key:value`` with ``value`` evaluated as
    Python), with a usage error naming the item whose value does not evaluate instead of a traceback.
    """
    arg_dict = {}
    for item in values:
        key, _, value = item.partition(":")
        try:
            arg_dict[key] = eval(value, dict(vars(rl_zoo3.utils)))  # what the zoo does with it
        except Exception as error:
            parser.error(
                f"argument {option_string}: {item!r}: the value {value!r} is not a Python expression that evaluates "
                f"({type(error).__name__}: {error}); the zoo evaluates each value as Python, so a string needs "
                f"quotes: {key}:\"'{value}'\""
            )
    setattr(namespace, self.dest, arg_dict)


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
        with _argv("train", args), _patched(rl_zoo3.train, "ExperimentManager", ExperimentManager):
            rl_zoo3.train.train()
    except ConfigError as error:
        _usage_error("train", str(error))


def enjoy(args: Sequence[str]) -> None:
    """
    ``rl_zoo3.enjoy``: run a trained agent, reading ``logs/`` by default and never downloading.

    :param args: the zoo's ``enjoy`` flags
    """
    with _argv("enjoy", _with_default_folder(args)), _patched(rl_zoo3.enjoy, "download_from_hub", _no_download):
        rl_zoo3.enjoy.enjoy()


def _require_moviepy(command: str) -> None:
    """Fail with the extra to install when moviepy (with which SB3's ``VecVideoRecorder`` writes) is missing."""
    try:
        import moviepy  # noqa: F401
    except ImportError as error:
        raise missing_extra("moviepy", "video", f"sb3-npg-zoo {command}") from error


def record_video(args: Sequence[str]) -> None:
    """
    ``rl_zoo3.record_video``: record an mp4 of a trained agent (``logs/`` by default).

    :param args: the zoo's ``record_video`` flags
    """
    _require_moviepy("record_video")
    with _argv("record_video", _with_default_folder(args)):
        runpy.run_module("rl_zoo3.record_video", run_name="__main__")


@contextmanager
def _ffmpeg_on_path() -> Iterator[None]:
    """Put imageio-ffmpeg's binary on the ``PATH`` as ``ffmpeg`` if there is no ffmpeg there."""
    if shutil.which("ffmpeg") is not None:
        yield
        return
    try:
        import imageio_ffmpeg
    except ImportError as error:
        raise missing_extra("imageio-ffmpeg", "video", "sb3-npg-zoo record_training (without an ffmpeg)") from error

    path = os.environ.get("PATH")
    with tempfile.TemporaryDirectory() as folder:
        os.symlink(imageio_ffmpeg.get_ffmpeg_exe(), os.path.join(folder, "ffmpeg"))
        # rl_zoo3 calls ffmpeg through os.system, which sees the process environment.
        os.environ["PATH"] = folder + os.pathsep + (path or "")
        try:
            yield
        finally:
            if path is None:
                del os.environ["PATH"]
            else:
                os.environ["PATH"] = path


def _call_with_npg(original: Callable[..., int]) -> Callable[..., int]:
    """Wrap ``subprocess.call`` so that ``python -m rl_zoo3.record_video`` runs this module's ``record_video``."""

    def call(command: Any, *args: Any, **kwargs: Any) -> int:
        if isinstance(command, list) and command[1:3] == ["-m", "rl_zoo3.record_video"]:
            command = [sys.executable, "-m", "sb3_npg.zoo", "record_video", *command[3:]]
        return original(command, *args, **kwargs)

    return call


def record_training(args: Sequence[str]) -> None:
    """
    ``rl_zoo3.record_training``: one video of the final, best and checkpoint models (``logs/`` by default).

    :param args: the zoo's ``record_training`` flags
    """
    _require_moviepy("record_training")
    with ExitStack() as stack:
        stack.enter_context(_argv("record_training", _with_default_folder(args)))
        stack.enter_context(_patched(subprocess, "call", _call_with_npg(subprocess.call)))
        stack.enter_context(_ffmpeg_on_path())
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
    with _patched(rl_zoo3.utils.StoreDict, "__call__", _store_dict):
        COMMANDS[command](args)


if __name__ == "__main__":
    main()
