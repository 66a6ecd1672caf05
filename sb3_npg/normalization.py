"""
Observation normalization: the policy's own running statistics, and frozen statistics applied in NumPy.

The policy's statistics (:class:`RunningObservationNormalizer`) are buffers of the policy, so they are saved in the
model's zip and a loaded model acts on raw observations with nothing beside it. NPG updates them from each sampled
batch (the whole batch, in the main process, so workers change nothing); acting and ``predict`` only read them.
Augmented Random Search (Mania et al. 2018) normalizes its linear policies' inputs the same way. The arithmetic is
``VecNormalize``'s: SB3's ``RunningMeanStd`` for the moments, ``(s - mean) / sqrt(var + epsilon)`` clipped to
``[-clip, clip]``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import torch as th
from stable_baselines3.common.running_mean_std import RunningMeanStd
from stable_baselines3.common.vec_env import VecNormalize
from torch import nn

#: ``VecNormalize``'s defaults: the clip of a normalized observation and the variance's epsilon.
CLIP_OBS = 10.0
EPSILON = 1e-8


@dataclass(frozen=True, eq=False)
class ObservationNormalizer:
    """
    Frozen observation statistics, applied as ``VecNormalize.normalize_obs`` applies them; picklable (sent to
    sampling workers).

    :param mean: running mean of the raw observations
    :param var: running variance of the raw observations
    :param epsilon: added to the variance
    :param clip_obs: normalized observations are clipped to ``[-clip_obs, clip_obs]``
    """

    mean: np.ndarray
    var: np.ndarray
    epsilon: float
    clip_obs: float
    std: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        # Computed once, not at every env step: the same float64 sqrt VecNormalize takes, so the same numbers.
        object.__setattr__(self, "std", np.sqrt(self.var + self.epsilon))

    @classmethod
    def of(cls, vec_normalize: VecNormalize | None) -> ObservationNormalizer | None:
        """:return: a copy of the env's current observation statistics, or None if it normalizes no observation"""
        if vec_normalize is None or not vec_normalize.norm_obs:
            return None
        rms = vec_normalize.obs_rms
        return cls(rms.mean.copy(), rms.var.copy(), vec_normalize.epsilon, vec_normalize.clip_obs)

    def __call__(self, observations: np.ndarray) -> np.ndarray:
        # VecNormalize._normalize_obs and normalize_obs's float32 cast, with statistics that do not move: it needs a
        # VecNormalize instance (and wraps a VecEnv), which a worker does not have.
        normalized = (observations - self.mean) / self.std
        # np.clip's per-call overhead is about three times that of the two ufuncs (it runs on every env step).
        return np.minimum(np.maximum(normalized, -self.clip_obs), self.clip_obs).astype(np.float32)


class RunningObservationNormalizer(nn.Module):
    """
    Running mean and variance of the observations a policy has been trained on, kept as float64 buffers.

    :param obs_dim: size of the flattened observation
    :param clip_obs: normalized observations are clipped to ``[-clip_obs, clip_obs]``
    :param epsilon: added to the variance
    """

    def __init__(self, obs_dim: int, clip_obs: float = CLIP_OBS, epsilon: float = EPSILON) -> None:
        super().__init__()
        self.clip_obs = clip_obs
        self.epsilon = epsilon
        initial = RunningMeanStd(shape=(obs_dim,))
        self.register_buffer("mean", th.as_tensor(initial.mean))
        self.register_buffer("var", th.as_tensor(initial.var))
        self.register_buffer("count", th.tensor(float(initial.count), dtype=th.float64))

    def update(self, observations: np.ndarray) -> None:
        """
        Merge a batch into the statistics (SB3's ``RunningMeanStd`` update).

        :param observations: raw observations, shape (N, obs_dim)
        """
        batch = np.asarray(observations, dtype=np.float64).reshape(len(observations), -1)
        rms = RunningMeanStd(shape=batch.shape[1:])
        rms.mean, rms.var, rms.count = self.mean.numpy().copy(), self.var.numpy().copy(), float(self.count)
        rms.update(batch)
        self.mean.copy_(th.as_tensor(rms.mean))
        self.var.copy_(th.as_tensor(rms.var))
        self.count.fill_(rms.count)

    def forward(self, observations: th.Tensor) -> th.Tensor:
        # In place on one float64 copy: the same operations in the same order as out-of-place ones (bitwise equal),
        # without a temporary per operation; on a 16384 x 348 Humanoid batch that is about 4x less time.
        normalized = observations.to(th.float64, copy=True)
        normalized.sub_(self.mean).div_(th.sqrt(self.var + self.epsilon)).clamp_(-self.clip_obs, self.clip_obs)
        return normalized.to(observations.dtype)

    def numpy_form(self) -> ObservationNormalizer:
        """:return: the current statistics, frozen, as a NumPy function (the same float64 arithmetic)"""
        return ObservationNormalizer(self.mean.numpy().copy(), self.var.numpy().copy(), self.epsilon, self.clip_obs)

    def problems(self) -> list[str]:
        """:return: what is wrong with the statistics (non-finite, a negative variance, a count <= 0), if anything"""
        found = []
        if not (bool(th.isfinite(self.mean).all()) and bool(th.isfinite(self.var).all())):
            found.append("non-finite observation statistics (mean or var)")
        elif bool((self.var < 0).any()):
            found.append("a negative observation variance")
        if not (bool(th.isfinite(self.count)) and float(self.count) > 0):
            found.append(f"an observation count of {float(self.count)} (must be > 0)")
        return found
