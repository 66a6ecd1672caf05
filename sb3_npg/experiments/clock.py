"""
The training clock of a race: :class:`ClockCallback`, an SB3 callback that times a training without its
evaluations, evaluates the mean action every so many env steps or seconds of training (SB3's ``evaluate_policy`` on
an env with the training's observation statistics, frozen; the clock paused meanwhile) and stops the training once
its clock passes a budget.

The clock is the training process's CPU time (``time.process_time``): a run has one thread and its envs in its own
process, so on a quiet core that is its wall-clock, and on a shared 2-core machine it leaves out the time other
programs take, though sharing the cores still slows each step: a race wants a quiet machine all the same (a run
sampling in worker processes would need their time added: none of the races does).

Written here rather than SB3's ``EvalCallback`` because a race needs the training seconds and episodes at each
evaluation, the clock paused while it runs, and a budget of training seconds; the evaluation itself is SB3's.

The peers experiment's runs get it through the zoo's ``callback`` hyperparameter
(:meth:`~sb3_npg.experiments.spec.RunSpec.command`), with their run folder: each evaluation is a row of
``clock.csv`` (:data:`CLOCK_COLUMNS`), and the clock at each of the zoo's ``--save-freq`` checkpoints is kept in
``clock_checkpoints.json``, so that a run continued from a checkpoint goes on from the training seconds, episodes and
rows it had there. The sample-efficiency benchmark uses it in its own process
(:class:`sb3_npg.benchmarks.sample_efficiency.ThresholdCallback`).
"""

from __future__ import annotations

import csv
import time
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.vec_env import VecEnv, VecNormalize, sync_envs_normalization

from sb3_npg.experiments.context import frozen_env
from sb3_npg.experiments.layout import CLOCK_CHECKPOINTS_FILE, CLOCK_FILE, read_json_object, write_json

#: ``clock.csv``'s columns, one row per evaluation: ``train_s`` the training clock (evaluations left out),
#: ``episodes`` the training episodes finished by ``steps``, ``eval_s`` the seconds spent evaluating so far (outside
#: the clock), ``steps_per_s`` the training's steps per second of its clock so far.
CLOCK_COLUMNS = ("train_s", "steps", "episodes", "return_mean", "return_std", "eval_s", "steps_per_s")


class BudgetSpent(KeyboardInterrupt):
    """
    The training went on after :class:`ClockCallback` asked it to stop (sb3-contrib ARS ignores ``on_step``'s
    answer): raised at its next step. A ``KeyboardInterrupt``, so that the zoo saves the model, as after Ctrl-C.
    """


def read_clock(path: str | Path) -> list[dict[str, Any]]:
    """
    :param path: a ``clock.csv``
    :return: its rows, numbers (none when the file is missing)
    """
    if not Path(path).is_file():
        return []
    with open(path, newline="") as file:
        rows = list(csv.DictReader(file))
    counts = ("steps", "episodes")
    return [{key: int(float(value)) if key in counts else float(value) for key, value in row.items()} for row in rows]


def clock_spent(run_dir: Path, budget_s: float, steps: int) -> bool:
    """
    :param run_dir: a run's folder
    :param budget_s: the run's budget of training seconds
    :param steps: the step count of the run's saved model
    :return: whether its ``clock.csv`` has a row past the budget at most ``steps`` (the training that saved the
        model ran out of its clock)
    """
    return any(row["train_s"] >= budget_s and row["steps"] <= steps for row in read_clock(run_dir / CLOCK_FILE))


def _write_rows(path: Path, rows: list[dict[str, Any]]) -> None:
    with open(path, "w", newline="") as file:
        writer = csv.DictWriter(file, fieldnames=CLOCK_COLUMNS)
        writer.writeheader()
        writer.writerows(rows)


class ClockCallback(BaseCallback):
    """
    Time the training without its evaluations, evaluate the mean action every ``eval_steps`` env steps or every
    ``eval_s`` seconds of the clock (one of them), and stop once the clock passes ``budget_s`` (a last evaluation
    there).

    :param env_id: the env to evaluate on, made here (one copy, in a ``Monitor``; wrapped in ``VecNormalize`` when
        the training's env is, its statistics copied before each evaluation); or give ``eval_env``
    :param eval_env: the evaluation env (its statistics are synced from the training env's)
    :param eval_steps: env steps between evaluations
    :param eval_s: seconds of the training clock between evaluations
    :param budget_s: seconds of the training clock to train (``None``: no budget)
    :param n_eval_episodes: episodes per evaluation, mean actions
    :param eval_seed: the evaluation env's seed before each evaluation (the same starts for every one; ``None``: not
        seeded)
    :param run_dir: the run's folder, for ``clock.csv`` and ``clock_checkpoints.json`` (``None``: no files)
    :param save_freq: the zoo's ``--save-freq``: the clock is kept at each checkpoint (``0``: none)
    :param env_kwargs: ``gym.make`` arguments of ``env_id`` (rl-zoo's ``env_kwargs``)
    :param label: printed before each evaluation's line (empty: nothing printed)
    """

    def __init__(
        self,
        env_id: str | None = None,
        eval_env: VecEnv | None = None,
        eval_steps: int | None = None,
        eval_s: float | None = None,
        budget_s: float | None = None,
        n_eval_episodes: int = 10,
        eval_seed: int | None = None,
        run_dir: str | Path | None = None,
        save_freq: int = 0,
        env_kwargs: dict[str, Any] | None = None,
        label: str = "",
    ) -> None:
        super().__init__()
        if (eval_steps is None) == (eval_s is None):
            raise ValueError(f"Give one of eval_steps and eval_s, got {eval_steps!r} and {eval_s!r}")
        if (env_id is None) == (eval_env is None):
            raise ValueError("Give one of env_id and eval_env")
        if budget_s is not None and not budget_s > 0:
            raise ValueError(f"budget_s must be > 0, got {budget_s!r}")
        self.env_id, self.eval_env, self.env_kwargs = env_id, eval_env, env_kwargs or {}
        self.eval_steps, self.eval_s, self.budget_s = eval_steps, eval_s, budget_s
        self.n_eval_episodes, self.eval_seed, self.label = n_eval_episodes, eval_seed, label
        self.run_dir = None if run_dir is None else Path(run_dir)
        self.save_freq = save_freq
        self.history: list[dict[str, Any]] = []
        self.stopped = False
        self._ticks: dict[str, Any] = {}
        self._offset = {"train_s": 0.0, "episodes": 0.0, "eval_s": 0.0}
        self._start_steps = 0
        self._start = self._paused = 0.0
        self._next = 0.0

    def _make_eval_env(self) -> VecEnv:
        assert self.env_id is not None
        env = frozen_env(self.env_id, None, self.env_kwargs)
        training = self.model.get_vec_normalize_env()
        if training is None:
            return env
        return VecNormalize(
            env,
            training=False,
            norm_obs=training.norm_obs,
            norm_reward=False,
            clip_obs=training.clip_obs,
            gamma=training.gamma,
            epsilon=training.epsilon,
        )

    def _restore(self) -> None:
        """Go on from the clock kept at the step the model continues from (a checkpoint); drop later rows."""
        steps = self._start_steps
        if self.run_dir is None:
            return
        self.history = [row for row in read_clock(self.run_dir / CLOCK_FILE) if row["steps"] <= steps]
        _write_rows(self.run_dir / CLOCK_FILE, self.history)
        ticks = read_json_object(self.run_dir / CLOCK_CHECKPOINTS_FILE) or {}
        self._ticks = {key: value for key, value in ticks.items() if int(key) <= steps}
        if steps and str(steps) not in self._ticks:
            raise RuntimeError(
                f"{self.run_dir / CLOCK_CHECKPOINTS_FILE} has no clock at step {steps}, where this training continues"
            )
        if steps:
            self._offset = {key: float(self._ticks[str(steps)][key]) for key in self._offset}
        write_json(self.run_dir / CLOCK_CHECKPOINTS_FILE, self._ticks)

    def _on_training_start(self) -> None:
        if self.eval_env is None:
            self.eval_env = self._make_eval_env()
        self._start_steps = int(self.model.num_timesteps)
        self._restore()
        if self.eval_steps is not None:
            self._next = (self._start_steps // self.eval_steps + 1) * self.eval_steps
        else:
            self._next = (self._offset["train_s"] // self.eval_s + 1) * self.eval_s
        self._start, self._paused = time.process_time(), 0.0

    def _on_training_end(self) -> None:
        if self.env_id is not None and self.eval_env is not None:  # made here: closed here (the zoo ends it twice)
            self.eval_env.close()
            self.eval_env = None

    def train_s(self) -> float:
        """:return: the training clock now: seconds since the training started, less the evaluations'"""
        return self._offset["train_s"] + time.process_time() - self._start - self._paused

    def _episodes(self) -> int:
        """
        Training episodes finished by this step, from the training envs' ``Monitor`` (envs step in lockstep; an
        algorithm that replays a collected batch step by step, as NPG, has its Monitors ahead of the step): the
        runner's race counts them so from the Monitor files.
        """
        lengths = self.training_env.get_attr("episode_lengths")
        ends = [self._start_steps + np.cumsum(env_lengths) * len(lengths) for env_lengths in lengths]
        finished = sum(int(np.count_nonzero(env_ends <= self.num_timesteps)) for env_ends in ends)
        return int(self._offset["episodes"]) + finished

    def _tick(self) -> None:
        """Keep the clock at one of the zoo's checkpoints (``CheckpointCallback``'s rule, on the same step)."""
        self._ticks[str(self.num_timesteps)] = {
            "train_s": self.train_s(),
            "episodes": self._episodes(),
            "eval_s": self._offset["eval_s"] + self._paused,
        }
        if self.run_dir is not None:
            write_json(self.run_dir / CLOCK_CHECKPOINTS_FILE, self._ticks)

    def _on_step(self) -> bool:
        if self.stopped:
            raise BudgetSpent(f"the training went on after the clock stopped it at {self.history[-1]['train_s']:.0f} s")
        train_s = self.train_s()
        spent = self.budget_s is not None and train_s >= self.budget_s
        due = (self.num_timesteps if self.eval_steps is not None else train_s) >= self._next
        go_on = True
        if due or spent:
            step = self.eval_steps if self.eval_steps is not None else self.eval_s
            while self._next <= (self.num_timesteps if self.eval_steps is not None else train_s):
                self._next += step
            go_on = self._evaluate(train_s) and not spent
            self.stopped = not go_on
        # After the evaluation of this step, which a continuation from this step's checkpoint keeps.
        if self.save_freq > 0 and self.n_calls % max(self.save_freq // self.training_env.num_envs, 1) == 0:
            self._tick()
        return go_on

    def _evaluate(self, train_s: float) -> bool:
        """Evaluate (the clock paused), keep the row; :return: whether to go on (:meth:`_on_evaluation`)"""
        start = time.process_time()
        assert self.eval_env is not None
        sync_envs_normalization(self.training_env, self.eval_env)
        if self.eval_seed is not None:
            self.eval_env.seed(self.eval_seed)
        returns, _ = evaluate_policy(
            self.model, self.eval_env, self.n_eval_episodes, deterministic=True, return_episode_rewards=True
        )
        self._paused += time.process_time() - start
        row = {
            "train_s": train_s,
            "steps": int(self.num_timesteps),
            "episodes": self._episodes(),
            "return_mean": float(np.mean(returns)),
            "return_std": float(np.std(returns)),
            "eval_s": self._offset["eval_s"] + self._paused,
            "steps_per_s": self.num_timesteps / train_s if train_s > 0 else float("nan"),
        }
        self.history.append(row)
        if self.run_dir is not None:
            _write_rows(self.run_dir / CLOCK_FILE, self.history)
        if self.label:
            print(f"  {self.label}: " + " ".join(f"{key}={value:.0f}" for key, value in row.items()), flush=True)
        return self._on_evaluation(row)

    def _on_evaluation(self, row: dict[str, float]) -> bool:
        """
        :param row: the evaluation's row (:data:`CLOCK_COLUMNS`)
        :return: whether to go on training (here: always; the budget is checked apart)
        """
        return True
