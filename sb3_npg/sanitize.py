"""
What NPG does with non-finite (NaN, +-inf) data, decided in one place.

- Observation (also a reset or terminal observation): its non-finite entries are replaced by 0 where the env hands
  it over (:meth:`NonFiniteGuard.repair`, called by the rollout loop, :func:`sb3_npg.rollout.rollout_segment`, once
  per step), so that the policy acts, the callbacks see and the buffer stores finite numbers only; the batch it falls
  in is dropped.
- Reward, return, advantage, value target (and anything else in the rollout buffer): the batch is dropped; so is a
  batch whose rewards, returns, advantages or values are finite but so large that their squares overflow float32
  (a reward scale such as 1e30: the advantages' and value targets' standardization would give NaN).
- VecNormalize statistics made non-finite by the env below them: ``ValueError`` at the next rollout.

A dropped batch takes no policy step and no value-function fit, so neither the policy nor the value function ever
sees, or keeps, non-finite numbers; training goes on with the next rollout. The first drop is reported with a
``RuntimeWarning``; the logger counts drops in ``train/dropped_batches`` and
repaired observations in ``train/repaired_observations``. On finite data nothing changes.
"""

from __future__ import annotations

import warnings

import numpy as np
from stable_baselines3.common.buffers import RolloutBuffer
from stable_baselines3.common.logger import Logger
from stable_baselines3.common.vec_env import VecEnv, unwrap_vec_normalize

#: The rollout buffer's arrays that must be finite for a batch to be used.
BUFFER_ARRAYS = ("observations", "actions", "rewards", "returns", "advantages", "values", "log_probs")


def zero_non_finite(observations: np.ndarray) -> np.ndarray:
    """
    :param observations: a batch of observations
    :return: the same, with non-finite entries replaced by 0 (the same object when all are finite)
    """
    finite = np.isfinite(observations)
    return observations if finite.all() else np.where(finite, observations, 0).astype(observations.dtype)


def non_finite_entries(observations: np.ndarray) -> str:
    """
    :param observations: a batch of observations, shape ``(n, *obs_shape)``
    :return: where they are NaN and where infinite, for an error: ``"NaN at entries [0, 3]"`` (of a batch of one),
        ``"inf at entries [(1, 2)]"`` (row, then the entry, of a larger batch); empty when all are finite
    """
    observations = np.asarray(observations)
    single = observations.shape[:1] == (1,)
    parts = []
    for name, mask in (("NaN", np.isnan(observations)), ("inf", np.isinf(observations))):
        where = np.argwhere(mask[0] if single else mask)
        if len(where):
            entries = [int(i[0]) if len(i) == 1 else tuple(int(j) for j in i) for i in where[:10]]
            parts.append(f"{name} at entries {entries}{' ...' if len(where) > 10 else ''}")
    return " and ".join(parts)


#: The rollout buffer's arrays that are standardized or squared (advantages, the value targets, explained variance).
SQUARED_ARRAYS = ("rewards", "returns", "advantages", "values")


def overflowing_arrays(rollout_buffer: RolloutBuffer, skip: list[str]) -> str:
    """
    :param rollout_buffer: the full rollout buffer
    :param skip: arrays already known to be non-finite
    :return: the arrays among :data:`SQUARED_ARRAYS` whose largest magnitude would overflow a float32 mean of
        squares over the batch (such as the returns of a reward of 1e30), with that magnitude; empty if none
    """
    found = []
    for name in SQUARED_ARRAYS:
        array = getattr(rollout_buffer, name)
        if name not in skip and array.size:
            largest = float(np.max(np.abs(array)))
            if largest > np.sqrt(np.finfo(np.float32).max / array.size):
                found.append(f"{name} (|x| up to {largest:.3g})")
    return ", ".join(found)


class NonFiniteGuard:
    """Counts repaired observations and dropped batches of one model, and reports the first drop."""

    def __init__(self) -> None:
        self.repaired_observations = 0
        self.dropped_batches = 0
        self._repaired_in_rollout = 0
        self._warned = False

    def repair(self, observations: np.ndarray) -> np.ndarray:
        """
        :param observations: a batch of observations (an array, or what ``np.asarray`` makes one of)
        :return: the same, with non-finite entries replaced by 0 (the same object when all are finite)
        """
        observations = np.asarray(observations)
        repaired = zero_non_finite(observations)
        if repaired is not observations:
            bad_rows = ~np.isfinite(observations).reshape(len(observations), -1).all(axis=1)
            self._repaired_in_rollout += int(bad_rows.sum())
        return repaired

    def start_rollout(self, env: VecEnv, last_obs: np.ndarray) -> np.ndarray:
        """
        Start a rollout: check the VecNormalize statistics, reset the rollout's count and repair ``last_obs``; the
        rollout loop repairs what ``env`` returns with :meth:`repair`.

        :param env: the training env
        :param last_obs: the observation the rollout starts from
        :return: ``last_obs``, repaired
        :raises ValueError: if the env's VecNormalize statistics are non-finite
        """
        vec_normalize = unwrap_vec_normalize(env)
        if vec_normalize is not None:
            statistics = [vec_normalize.obs_rms.mean, vec_normalize.obs_rms.var, vec_normalize.ret_rms.var]
            if not all(np.isfinite(array).all() for array in statistics):
                raise ValueError(
                    "VecNormalize's running statistics are non-finite: a non-finite observation or reward reached "
                    "them inside the env (below VecNormalize, where NPG cannot repair it); fix the env"
                )
        self._repaired_in_rollout = 0
        return self.repair(last_obs)

    def drop_batch(self, rollout_buffer: RolloutBuffer, logger: Logger) -> bool:
        """
        Decide whether the collected batch is used; log the counters.

        :param rollout_buffer: the full rollout buffer
        :param logger: the model's logger
        :return: True if the batch holds non-finite data (or repaired observations) and must not be trained on
        """
        bad = [name for name in BUFFER_ARRAYS if not np.isfinite(getattr(rollout_buffer, name)).all()]
        if self._repaired_in_rollout:
            bad.insert(0, f"observations ({self._repaired_in_rollout}, repaired to 0 for acting)")
        self.repaired_observations += self._repaired_in_rollout
        self._repaired_in_rollout = 0
        problems = [f"non-finite data in {', '.join(bad)}"] if bad else []
        overflowing = overflowing_arrays(rollout_buffer, skip=bad)
        if overflowing:
            problems.append(
                f"{overflowing} too large for float32 statistics (their squares overflow): the reward scale is too "
                "large; scale the rewards down (a reward wrapper, or VecNormalize(norm_reward=True))"
            )
        if problems:
            self.dropped_batches += 1
            if not self._warned:
                self._warned = True
                warnings.warn(
                    f"NPG: dropped a batch with {'; and '.join(problems)}: no policy step and no value "
                    "fit on it; training goes on. Drops are counted in train/dropped_batches; only the first is told.",
                    RuntimeWarning,
                    stacklevel=3,
                )
        logger.record("train/dropped_batches", self.dropped_batches)
        logger.record("train/repaired_observations", self.repaired_observations)
        return bool(problems)
