"""
Fixed (never trained) feature maps used by the NPG policies and value functions.

A :class:`FeatureMap` is declared once and gives both forms that NPG needs: the batched torch form (``forward``,
used by the update's log-likelihoods) and the per-step NumPy form (:meth:`FeatureMap.numpy_form`, used by the
rollouts). The NumPy form defaults to the torch form itself, so a new map is correct before it is fast; a map may
override it with a faster NumPy twin, which a test compares with ``forward``.
"""

import copy
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch as th
from torch import nn

from sb3_npg.hyperparameters import is_int, is_number

#: Observations used for the bandwidth estimate; pairwise distances grow quadratically with the count.
MAX_BANDWIDTH_SAMPLES = 2000


def mean_pairwise_distance(observations: th.Tensor, max_samples: int = MAX_BANDWIDTH_SAMPLES) -> float:
    """
    Mean Euclidean distance over all distinct pairs of observation vectors.

    :param observations: a batch of observations, shape (n, obs_dim), with n >= 2
    :param max_samples: if there are more observations, an evenly spaced subset of this size is used
    :return: the mean pairwise distance
    """
    observations = observations.reshape(observations.shape[0], -1).to(th.float64)
    if observations.shape[0] < 2:
        raise ValueError(f"Need at least 2 observations to estimate a bandwidth, got {observations.shape[0]}")
    if observations.shape[0] > max_samples:
        index = th.linspace(0, observations.shape[0] - 1, max_samples).long()
        observations = observations[index]
    return float(th.pdist(observations).mean())


@dataclass(frozen=True, eq=False)
class TorchAsNumpy:
    """
    A torch module called on NumPy arrays (float32 in, float32 out): the NumPy form of any map, picklable.

    :param module: a frozen copy of the module
    """

    module: nn.Module

    def __call__(self, inputs: np.ndarray) -> np.ndarray:
        with th.no_grad():
            return self.module(th.as_tensor(inputs, dtype=th.float32)).numpy()


def identity(inputs: np.ndarray) -> np.ndarray:
    """:return: ``inputs`` (the NumPy form of :class:`IdentityFeatures`; a named function, so it pickles)"""
    return inputs


class FeatureMap(nn.Module):
    """
    A fixed feature map ``phi`` from flattened observations, shape (N, obs_dim), to features, shape (N,
    ``features_dim``). Subclasses implement ``forward``; they may override :meth:`numpy_form` (a faster NumPy twin)
    and :meth:`fit` with :attr:`needs_fit` (a map that sets itself from the first batch, such as the RFF bandwidth).

    :param features_dim: the number of features
    """

    def __init__(self, features_dim: int) -> None:
        super().__init__()
        self.features_dim = features_dim

    @property
    def needs_fit(self) -> bool:
        """Whether :meth:`fit` must see a batch before the map can be used (False here)."""
        return False

    def fit(self, observations: th.Tensor) -> None:
        """
        Set the map from a batch of (normalized) observations; called once, on the first batch, if :attr:`needs_fit`.

        :param observations: the batch, shape (N, obs_dim)
        """

    def numpy_form(self) -> Callable[[np.ndarray], np.ndarray]:
        """
        :return: the map as a picklable function of a NumPy batch of float32 observations (here the torch form
            itself, on a frozen copy; subclasses may return a faster NumPy twin)
        """
        return TorchAsNumpy(copy.deepcopy(self).eval())


class IdentityFeatures(FeatureMap):
    """
    ``phi(s) = s``: the linear policy's map.

    :param obs_dim: size of the flattened observation
    """

    def __init__(self, obs_dim: int) -> None:
        super().__init__(obs_dim)

    def forward(self, observations: th.Tensor) -> th.Tensor:
        return observations

    def numpy_form(self) -> Callable[[np.ndarray], np.ndarray]:
        return identity


class WrappedFeatureMap(FeatureMap):
    """
    Any fixed ``nn.Module`` as a :class:`FeatureMap` (its NumPy form derived from its torch form).

    :param module: the map
    :param features_dim: its output size
    """

    def __init__(self, module: nn.Module, features_dim: int) -> None:
        super().__init__(features_dim)
        self.module = module

    def forward(self, observations: th.Tensor) -> th.Tensor:
        return self.module(observations)


@dataclass(frozen=True, eq=False)
class NumpyFourierFeatures:
    """
    ``y = sin(s P^T / nu + phi)`` in NumPy (same float32 math as :class:`RandomFourierFeatures`), picklable.

    :param projection_t: ``P^T / nu``, shape (obs_dim, n_features)
    :param phase: ``phi``, shape (n_features,)
    """

    projection_t: np.ndarray
    phase: np.ndarray

    def __call__(self, observations: np.ndarray) -> np.ndarray:
        return np.sin(observations @ self.projection_t + self.phase)


class RandomFourierFeatures(FeatureMap):
    """
    Random Fourier features of the paper's "RBF" policy (Rajeswaran et al. 2017, eq. 6):
    ``y = sin(P s / nu + phi)`` with ``P ~ N(0, 1)`` of shape (n_features, obs_dim) and ``phi ~ U[-pi, pi)``.

    ``P``, ``phi`` and the bandwidth ``nu`` are buffers: saved with the model, never trained.

    :param obs_dim: size of the (flattened) observation
    :param n_features: number of random features (the paper uses up to 500)
    :param bandwidth: the bandwidth ``nu``; ``None`` to estimate it with :meth:`fit_bandwidth`
        (the mean pairwise distance between observations) from the first data the policy sees
    """

    def __init__(self, obs_dim: int, n_features: int = 500, bandwidth: float | None = None) -> None:
        if not (is_int(n_features) and n_features >= 1):
            raise ValueError(f"n_features must be a positive integer, got {n_features!r}")
        number = is_number(bandwidth)
        if bandwidth is not None and not (number and math.isfinite(bandwidth) and bandwidth > 0):
            raise ValueError(f"bandwidth must be a positive finite number or None, got {bandwidth!r}")
        n_features = int(n_features)
        super().__init__(n_features)
        self.obs_dim = obs_dim
        self.n_features = n_features
        self.register_buffer("projection", th.randn(n_features, obs_dim))
        self.register_buffer("phase", (th.rand(n_features) * 2.0 - 1.0) * math.pi)
        self.register_buffer("bandwidth", th.tensor(math.nan if bandwidth is None else float(bandwidth)))

    @property
    def bandwidth_is_set(self) -> bool:
        """Whether the bandwidth ``nu`` is known (given or estimated)."""
        return bool(th.isfinite(self.bandwidth))

    @property
    def needs_fit(self) -> bool:
        return not self.bandwidth_is_set

    def fit(self, observations: th.Tensor) -> None:
        self.fit_bandwidth(observations)

    def fit_bandwidth(self, observations: th.Tensor) -> float:
        """
        Set the bandwidth to the mean pairwise distance between ``observations``.

        :param observations: batch of observations, shape (n, obs_dim)
        :return: the new bandwidth
        """
        nu = mean_pairwise_distance(observations)
        if not (math.isfinite(nu) and nu > 0):
            raise ValueError(f"Cannot estimate the RFF bandwidth: all observations are identical (distance {nu})")
        self.bandwidth.fill_(nu)
        return nu

    def forward(self, observations: th.Tensor) -> th.Tensor:
        if not self.bandwidth_is_set:
            raise RuntimeError(
                "RandomFourierFeatures bandwidth is not set: pass `bandwidth=` in policy_kwargs, "
                "call `fit_bandwidth(observations)`, or train the model (it is estimated from the first rollout)"
            )
        return th.sin(observations @ self.projection.T / self.bandwidth + self.phase)

    def numpy_form(self) -> NumpyFourierFeatures:
        """
        :return: a NumPy version of :meth:`forward` for fast per-step rollouts (same float32 math)
        """
        if not self.bandwidth_is_set:
            raise RuntimeError("RandomFourierFeatures bandwidth is not set: fit it before asking for its NumPy form")
        projection_t = (self.projection.T / self.bandwidth).detach().cpu().numpy()
        return NumpyFourierFeatures(projection_t, self.phase.detach().cpu().numpy())


class QuadraticFeatures(nn.Module):
    """
    Quadratic features ``[s, s * s]`` of clipped observations, for the paper's least-squares value baseline.

    :param obs_dim: size of the (flattened) observation
    :param clip: observations are clipped to ``[-clip, clip]`` before squaring, so outliers cannot dominate
    """

    def __init__(self, obs_dim: int, clip: float = 10.0) -> None:
        super().__init__()
        self.obs_dim = obs_dim
        self.clip = clip
        self.features_dim = 2 * obs_dim

    def forward(self, observations: th.Tensor) -> th.Tensor:
        clipped = observations.clamp(-self.clip, self.clip)
        return th.cat([clipped, clipped * clipped], dim=-1)
