"""
The patches of rl_zoo3 that ``sb3-npg-zoo`` (:mod:`sb3_npg.zoo`) runs the zoo's commands with. rl_zoo3 has no plugin
mechanism: it keeps its algorithms in module-level registries and runs each command as a script, so what it lacks is
added by extending its registries and by replacing one of its objects for the duration of a command. Each patch, and
what rl_zoo3 lacks that it makes up for:

1. :func:`register` (on import): ``npg`` in ``rl_zoo3.utils.ALGOS``, NPG's Optuna sampler in
   ``HYPERPARAMS_SAMPLER`` and its converter in ``HYPERPARAMS_CONVERTER`` (``rl_zoo3.hyperparams_opt``). The zoo
   knows only its own algorithms; extending these registries from a wrapper is its documented way.
2. ``rl_zoo3.train.ExperimentManager`` (:func:`npg_train`, ``train``): this module's :class:`ExperimentManager`. The
   zoo's manager has no hook for what NPG adds: the search context of each ``-optimize`` trial (its sampler sees the
   config, the observation normalization it samples applies to the trial's envs), ``delta: lin_X`` (the zoo reads
   ``lin_`` for a fixed list of keys), ``n_workers`` spreading the env copies, checkpoints with their VecNormalize
   statistics, the refusal to continue a normalized run without its statistics, and a note when the steps asked
   for are not whole iterations.
3. ``rl_zoo3.exp_manager.yaml`` (inside :meth:`ExperimentManager.read_hyperparameters`): for a configuration of a
   :mod:`simplepol_envs` task that has no entry in the ``-conf`` file, a ``yaml`` whose ``safe_load`` adds the entry
   of the task's Diverse configuration. The zoo reads the file inside ``read_hyperparameters`` with no hook for the
   lookup, and would stop with "Hyperparameters not found".
4. ``type(model).learn`` (inside :meth:`ExperimentManager.learn`, ``train -i``): called with
   ``reset_num_timesteps=False``. The zoo calls ``model.learn(n_timesteps, **kwargs)``, which restarts the step count
   and the TensorBoard curve of a continued model at 0.
5. ``rl_zoo3.enjoy.download_from_hub`` (:func:`no_download`, ``enjoy``): an error instead of a download. The zoo
   downloads from the Hugging Face hub an agent it does not find, with no option to turn it off.
6. ``subprocess.call`` (:func:`npg_record_training`, ``record_training``): ``python -m rl_zoo3.record_video`` runs
   ``python -m sb3_npg.zoo record_video`` instead, in which ``npg`` is known; with imageio-ffmpeg's ffmpeg on the
   ``PATH`` when there is none. The zoo records each video in a fresh interpreter that knows only its own
   algorithms, and calls ``ffmpeg`` through ``os.system``.
7. ``rl_zoo3.utils.StoreDict.__call__`` (:func:`usage_errors`, every command): a usage error naming the item whose
   value does not evaluate. The zoo's action evaluates each ``key:value`` of ``-params``, ``--env-kwargs``, ... as
   Python and lets a bad one end in a traceback.

Importing this module also sets ``HF_HUB_OFFLINE=1`` before rl_zoo3 imports huggingface_hub (the zoo's commands run
offline) and registers the ``Simple*-v0`` tasks.
"""

import os

# Before huggingface_hub is imported (by rl_zoo3): the zoo's commands run offline.
os.environ.setdefault("HF_HUB_OFFLINE", "1")

import argparse
import functools
import math
import shutil
import subprocess
import sys
import tempfile
import threading
from collections import OrderedDict
from collections.abc import Callable, Iterator, Sequence
from contextlib import ExitStack, contextmanager
from typing import Any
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
from sb3_npg.collection import SegmentOnPolicyAlgorithm
from sb3_npg.configs import ConfigError, check_config_file, entry_source, worker_layout
from sb3_npg.hyperparameters import is_int
from sb3_npg.hyperparams_opt import convert_npg_params, current_context, sample_npg_params, search_context
from sb3_npg.npg import NPG
from simplepol_envs.extras import import_extra
from simplepol_envs.vecnormalize import normalizes_inside

#: The zoo's name of the algorithm.
ALGO = "npg"


def register() -> None:
    """Add NPG to the zoo's algorithms, hyperparameter samplers and converters (idempotent)."""
    ALGOS[ALGO] = NPG
    HYPERPARAMS_SAMPLER[ALGO] = sample_npg_params
    HYPERPARAMS_CONVERTER[ALGO] = convert_npg_params


register()


@contextmanager
def patched(owner: Any, name: str, value: Any) -> Iterator[None]:
    """Set ``owner.name = value`` for the duration of the block."""
    original = getattr(owner, name)
    setattr(owner, name, value)
    try:
        yield
    finally:
        setattr(owner, name, original)


@contextmanager
def npg_train() -> Iterator[None]:
    """Run ``rl_zoo3.train`` with this module's :class:`ExperimentManager` (patches 2 to 4)."""
    with patched(rl_zoo3.train, "ExperimentManager", ExperimentManager):
        yield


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

        with patched(rl_zoo3.exp_manager, "yaml", WithEntry()):
            yield

    def _check_vecnormalize(self, normalize: Any) -> None:
        """
        Refuse to continue a model trained on normalized observations without its VecNormalize statistics (the zoo
        would start fresh ones, and the model would see observations scaled unlike the ones it learnt on). A model
        whose policy normalizes its observations itself needs none: it is refused only where the config normalizes
        the env's observations too (they would be normalized twice).

        :param normalize: the config's ``normalize`` (read as the zoo does: a string or a dict normalizes)
        :raise ConfigError: when it normalizes and there is no ``<folder of the model>/<env>/vecnormalize.pkl``, or
            when the model normalizes inside its policy and the config normalizes observations
        """
        if not (isinstance(normalize, str | dict) or normalize):
            return
        if normalizes_inside(self.trained_agent):
            try:
                kwargs = eval(normalize) if isinstance(normalize, str) else normalize  # as rl_zoo3 reads it
            except Exception:  # rl_zoo3 says what is wrong with it
                return
            if isinstance(kwargs, dict) and kwargs.get("norm_obs", True) is False:
                return
            raise ConfigError(
                f"-i {self.trained_agent}: the model normalizes its observations inside its policy "
                f"(normalize_observations=True) and the config normalizes the env's too (normalize: {normalize!r}): "
                "they would be normalized twice. Continue it with a config entry without normalize, or with "
                '--hyperparams normalize:"dict(norm_obs=False)"; it needs no vecnormalize.pkl'
            )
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
        if note and not (isinstance(model, SegmentOnPolicyAlgorithm) and model.verbose >= 1):  # NPG says it itself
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
    if not all(is_int(value) for value in (n_workers, n_envs, n_steps)):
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
def no_download(folder: str) -> Iterator[None]:
    """
    Refuse, in ``rl_zoo3.enjoy``, to download an agent from the Hugging Face hub.

    :param folder: the default log folder, for the message
    """

    def refuse(*args: Any, **kwargs: Any) -> None:
        raise ValueError(
            "sb3_npg.zoo does not download pretrained agents: train one first (`sb3-npg zoo train ...`) "
            f"and point -f/--folder at its log folder (default: {folder}/)"
        )

    with patched(rl_zoo3.enjoy, "download_from_hub", refuse):
        yield


def _call_with_npg(original: Callable[..., int]) -> Callable[..., int]:
    """Wrap ``subprocess.call`` so that ``python -m rl_zoo3.record_video`` runs ``sb3_npg.zoo record_video``."""

    def call(command: Any, *args: Any, **kwargs: Any) -> int:
        if isinstance(command, list) and command[1:3] == ["-m", "rl_zoo3.record_video"]:
            command = [sys.executable, "-m", "sb3_npg.zoo", "record_video", *command[3:]]
        return original(command, *args, **kwargs)

    return call


@contextmanager
def _ffmpeg_on_path() -> Iterator[None]:
    """Put imageio-ffmpeg's binary on the ``PATH`` as ``ffmpeg`` if there is no ffmpeg there."""
    if shutil.which("ffmpeg") is not None:
        yield
        return
    needed_by = "sb3-npg zoo record_training (without an ffmpeg)"
    imageio_ffmpeg = import_extra("imageio_ffmpeg", "video", needed_by, package="imageio-ffmpeg")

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


@contextmanager
def npg_record_training() -> Iterator[None]:
    """Run ``rl_zoo3.record_training`` with this module's ``record_video`` and an ffmpeg (patch 6)."""
    with ExitStack() as stack:
        stack.enter_context(patched(subprocess, "call", _call_with_npg(subprocess.call)))
        stack.enter_context(_ffmpeg_on_path())
        yield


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


@contextmanager
def usage_errors() -> Iterator[None]:
    """Give a usage error instead of a traceback for a ``key:value`` of the zoo that does not evaluate (patch 7)."""
    with patched(rl_zoo3.utils.StoreDict, "__call__", _store_dict):
        yield
