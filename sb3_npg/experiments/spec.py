"""
A run of the runner: :class:`RunSpec`, everything that determines a training's result and its evaluations, and
what it is read against: the algorithms the zoo trains (:func:`algorithm_class`) and the shipped configs' entries
(:func:`hyperparameters`).

Every run is one ``python -m sb3_npg.zoo train ...`` command (see :meth:`RunSpec.command`), with the shipped
``zoo_configs/`` file and ``-params`` overrides only where the experiment varies a hyperparameter; a clocked run's
(``clock_s``) has the zoo's ``callback`` hyperparameter too, its training clock (:data:`CLOCK_CALLBACK`).
"""

from __future__ import annotations

import ast
import dataclasses
import json
import os
import shlex
import sys
from dataclasses import asdict, dataclass
from functools import cache
from pathlib import Path
from typing import TYPE_CHECKING, Any

from sb3_npg import NPG
from sb3_npg.configs import ConfigError, config_file, read_config, worker_layout
from sb3_npg.experiments.layout import TENSORBOARD_FOLDER, run_folder
from sb3_npg.hyperparameters import is_int

if TYPE_CHECKING:
    from stable_baselines3.common.base_class import BaseAlgorithm

#: Seed of the first evaluation episode is ``EVAL_SEED + run seed`` (training episodes use other seeds).
EVAL_SEED = 10_000
#: The callback that a clocked run's training gets (its ``clock_s``): the zoo imports it by this name.
CLOCK_CALLBACK = "sb3_npg.experiments.clock.ClockCallback"


@dataclass(frozen=True)
class RunSpec:
    """
    One training run: everything that determines its result (two runs with equal specs give equal results).

    :param experiment: the runs folder of the experiment
    :param variant: the variant's name
    :param env_id: the env id
    :param seed: the random seed
    :param algo: the zoo's ``--algo`` (see :func:`algorithm_class`)
    :param config: file name in ``zoo_configs/``
    :param n_timesteps: the step budget (``-n``)
    :param params: ``-params`` overrides, ``(key, Python expression)`` pairs
    :param eval_episodes: episodes of the final evaluation, per action mode (sampled and mean)
    :param robustness_env: evaluate robustness on this env id after training (``None``: no robustness)
    :param robustness_episodes: episodes per perturbation magnitude
    :param evaluations: the evaluations it gets after training, keys of
        :data:`sb3_npg.experiments.evaluations.EVALUATIONS`
    :param clock_s: a clocked run: seconds of training clock to train (evaluations, during the training, left out
        of it; :class:`~sb3_npg.experiments.clock.ClockCallback`), ``n_timesteps`` then a cap (``None``: steps only)
    :param eval_steps: a clocked run's evaluations, ``eval_episodes`` mean-action episodes, every this many steps
    :param eval_s: or every this many seconds of its training clock
    """

    experiment: str
    variant: str
    env_id: str
    seed: int
    algo: str
    config: str
    n_timesteps: int
    params: tuple[tuple[str, str], ...] = ()
    eval_episodes: int = 10
    robustness_env: str | None = None
    robustness_episodes: int = 5
    evaluations: tuple[str, ...] = ("returns",)
    clock_s: float | None = None
    eval_steps: int | None = None
    eval_s: float | None = None

    @property
    def run_id(self) -> str:
        """:return: the run's folder name, ``<variant>__<env>__seed<seed>``"""
        return f"{self.variant}__{self.env_id}__seed{self.seed}"

    def folder(self, out: str | Path) -> Path:
        """
        :param out: the results folder
        :return: the run's folder, ``<out>/<experiment>/<run id>``
        """
        return run_folder(out, self.experiment, self.run_id)

    def command(
        self,
        out: str | Path,
        python: str = sys.executable,
        config_folder: str | Path | None = None,
        save_freq: int = -1,
        continue_from: tuple[str | Path, int] | None = None,
    ) -> list[str]:
        """
        The zoo command that trains this run.

        :param out: the results folder (absolute for a subprocess in another working directory)
        :param python: the Python interpreter
        :param config_folder: the folder of the config files (``None``: the shipped ones, :mod:`sb3_npg.configs`)
        :param save_freq: the zoo's ``--save-freq``: a checkpoint every this many steps (not positive: none)
        :param continue_from: ``(model.zip, its step count)``: continue that model (``-i``) for the steps left
        :return: the argument list
        """
        folder = self.folder(out)
        command = [python, "-m", "sb3_npg.zoo", "train", "--algo", self.algo, "--env", self.env_id]
        config = config_file(self.config) if config_folder is None else Path(config_folder) / self.config
        command += ["-conf", str(config), "--seed", str(self.seed)]
        if continue_from is None:
            command += ["-n", str(self.n_timesteps)]
        else:
            path, steps = continue_from
            if not 0 < steps < self.n_timesteps:
                raise ValueError(f"Cannot continue from step {steps} of a {self.n_timesteps}-step run")
            command += ["-i", str(path), "-n", str(self.n_timesteps - steps)]
        command += ["-f", str(folder), "-tb", str(folder / TENSORBOARD_FOLDER)]
        command += ["--num-threads", "1", "--eval-freq", "-1"]
        if save_freq > 0:
            command += ["--save-freq", str(save_freq)]
        params = [f"{key}:{value}" for key, value in self.params]
        if self.clock_s is not None:
            params.append(f"callback:{_literal(self.clock_callback(folder, save_freq))}")
        if params:
            command += ["-params", *params]
        return command

    def clock_callback(self, folder: Path, save_freq: int) -> list[dict[str, dict[str, Any]]]:
        """
        :param folder: the run's folder
        :param save_freq: the zoo's ``--save-freq`` (the clock is kept at each checkpoint)
        :return: the zoo's ``callback`` hyperparameter of a clocked run: :data:`CLOCK_CALLBACK` and its arguments
        """
        kwargs = {
            "env_id": self.env_id,
            "eval_steps": self.eval_steps,
            "eval_s": self.eval_s,
            "budget_s": self.clock_s,
            "n_eval_episodes": self.eval_episodes,
            "eval_seed": EVAL_SEED + self.seed,
            "run_dir": str(folder),
            "save_freq": max(save_freq, 0),
            "env_kwargs": self.hyperparameter("env_kwargs"),
        }
        return [{CLOCK_CALLBACK: {key: value for key, value in kwargs.items() if value is not None}}]

    def hyperparameter(self, key: str, default: Any = None) -> Any:
        """
        :param key: a hyperparameter name
        :param default: the value when neither the config nor ``params`` sets it
        :return: its value in this run: the ``params`` override (a Python literal) or the config's entry
        """
        overrides = dict(self.params)
        if key in overrides:
            try:
                return ast.literal_eval(overrides[key])
            except (ValueError, SyntaxError):
                return overrides[key]
        return hyperparameters(self.config, self.env_id).get(key, default)

    def rollout_steps(self) -> int | None:
        """:return: the steps of one training iteration, ``n_steps * n_envs`` (``None`` when not set)"""
        n_steps = self.hyperparameter("n_steps")
        return int(n_steps) * int(self.hyperparameter("n_envs", 1)) if n_steps else None

    def normalized(self) -> bool:
        """:return: whether the run's env is wrapped in VecNormalize (the zoo's ``normalize``)"""
        value = self.hyperparameter("normalize", False)
        return value not in (False, None, "False", "false")

    def shell_command(self, out: str | Path) -> str:
        """
        :param out: the results folder
        :return: :meth:`command` as one shell line (``python``, the installed config file's path, so that it runs
            from any folder, a wheel install's too)
        """
        return shlex.join(self.command(out, python="python"))

    def check_workers(self) -> None:
        """
        :raise ConfigError: when NPG's ``n_workers`` cannot get whole env copies each without changing the batch
            (see :func:`sb3_npg.configs.worker_layout`)
        """
        defaults = {"n_workers": 1, "n_envs": 1, "n_steps": 0}
        values = [self.hyperparameter(key, default) for key, default in defaults.items()]
        if self.algo == "npg" and all(is_int(value) for value in values):
            try:
                worker_layout(*values)
            except ConfigError as error:
                raise ConfigError(f"{self.run_id}: {error}") from None

    def training(self) -> RunSpec:
        """
        :return: this spec without its evaluation settings (``eval_episodes``, but a clocked run's, ``robustness_env``,
            ``robustness_episodes``, ``evaluations``): two runs with equal ones train the same model
        """
        # A clocked run evaluates during its training: its episodes are a training setting.
        episodes = self.eval_episodes if self.clock_s is not None else 0
        return dataclasses.replace(
            self, eval_episodes=episodes, robustness_env=None, robustness_episodes=0, evaluations=()
        )

    def check_algo(self) -> None:
        """:raise ValueError: when the zoo knows no algorithm ``algo`` (see :func:`algorithm_class`)"""
        try:
            algorithm_class(self.algo)
        except ValueError as error:
            raise ValueError(f"{self.run_id}: {error}") from None

    def to_dict(self) -> dict[str, Any]:
        """:return: a JSON-compatible dict"""
        data = asdict(self)
        data["params"] = [list(pair) for pair in self.params]
        data["evaluations"] = list(self.evaluations)
        return data

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> RunSpec:
        """
        :param data: output of :meth:`to_dict` (one written before specs named their evaluations gets those its run
            got: the returns, and the robustness where it has a ``robustness_env``)
        :return: the spec
        """
        data = dict(data)
        data["params"] = tuple((str(key), str(value)) for key, value in data.get("params", ()))
        if "evaluations" in data:
            data["evaluations"] = tuple(str(name) for name in data["evaluations"])
        else:
            data["evaluations"] = legacy_evaluations(data.get("robustness_env"))
        return cls(**data)


def _literal(value: Any) -> str:
    """:return: ``value`` as a Python literal whose strings have double quotes (a shell line quotes it readably)"""
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, dict):
        return "{" + ", ".join(f"{_literal(key)}: {_literal(item)}" for key, item in value.items()) + "}"
    if isinstance(value, list | tuple):
        return "[" + ", ".join(map(_literal, value)) + "]"
    return repr(value)


@cache
def algorithms() -> dict[str, type[BaseAlgorithm]]:
    """:return: the algorithms the runs may train, as the zoo resolves ``--algo``: rl_zoo3's ``ALGOS`` and ``npg``"""
    os.environ.setdefault("HF_HUB_OFFLINE", "1")  # as sb3_npg.zoo: before huggingface_hub is imported by rl_zoo3
    from rl_zoo3.utils import ALGOS  # heavy (huggingface_hub, optuna ...): only where a run's algorithm is resolved

    return {**ALGOS, "npg": NPG}


def algorithm_class(algo: str) -> type[BaseAlgorithm]:
    """
    :param algo: the zoo's ``--algo`` (``"npg"``, ``"trpo"``, ``"ppo"``, ...)
    :return: the class that trains it, and that loads its saved models
    :raise ValueError: when the zoo does not know it
    """
    known = algorithms()
    if algo not in known:
        raise ValueError(f"unknown algorithm {algo!r}: the zoo trains one of {', '.join(sorted(known))}")
    return known[algo]


def hyperparameters(config: str, env_id: str) -> dict[str, Any]:
    """
    :param config: a shipped config's file name (see :mod:`sb3_npg.configs`)
    :param env_id: the env id
    :return: the config's entry for ``env_id``
    """
    entries = read_config(config)
    if env_id not in entries:
        raise ValueError(f"zoo_configs/{config} has no entry for {env_id}")
    return entries[env_id]


def legacy_evaluations(robustness_env: str | None) -> tuple[str, ...]:
    """
    :param robustness_env: the ``robustness_env`` of a spec written before specs named their evaluations
    :return: the evaluations that spec's run got
    """
    return ("returns", "robustness") if robustness_env else ("returns",)
