"""
The trainable part of NPG's policies, the Gaussian actor (:class:`GaussianActor`), and its NumPy forms for the
rollouts. The actor's head decides how its natural gradient is computed (:meth:`GaussianActor.fisher_products`):
closed-form products for a head linear in the features, ``torch.func`` products through any other.
"""

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch as th
from stable_baselines3.common.torch_layers import create_mlp
from torch import nn
from torch.func import functional_call

from sb3_npg.natural_gradient import (
    AnalyticGaussianFisher,
    EmpiricalFisher,
    FisherProducts,
    LinearGaussianAnalyticFisher,
    LinearGaussianFisher,
    Params,
    gaussian_log_prob,
)


@dataclass(frozen=True, eq=False)
class NumpyLinearHead:
    """
    ``mean = s W^T + b`` in NumPy: a picklable copy of a linear mean action (sent to sampling workers).

    :param weight_t: ``W^T``, shape (input_dim, action_dim)
    :param bias: ``b``, shape (action_dim,)
    """

    weight_t: np.ndarray
    bias: np.ndarray

    def __call__(self, observations: np.ndarray) -> np.ndarray:
        return observations.reshape(len(observations), -1) @ self.weight_t + self.bias


@dataclass(frozen=True, eq=False)
class NumpyConstantMean:
    """
    ``mean = b`` whatever the observation: an RFF policy before its bandwidth is known (``W = 0``).

    :param bias: ``b``, shape (action_dim,)
    """

    bias: np.ndarray

    def __call__(self, observations: np.ndarray) -> np.ndarray:
        return np.broadcast_to(self.bias, (len(observations), self.bias.shape[0])).copy()


@dataclass(frozen=True, eq=False)
class NumpyMeanAction:
    """
    ``mean = head(phi(normalize(s)))`` in NumPy: the policy's mean action, composed from the NumPy forms of its
    parts, so that rollouts act with exactly what the update differentiates.

    :param normalize: the frozen observation normalization, or None
    :param features: the NumPy form of the feature map ``phi``
    :param head: the mean on the features (a linear head, or the actor's torch form)
    """

    normalize: Callable[[np.ndarray], np.ndarray] | None
    features: Callable[[np.ndarray], np.ndarray]
    head: Callable[[np.ndarray], np.ndarray]

    def __call__(self, observations: np.ndarray) -> np.ndarray:
        flat = observations.reshape(len(observations), -1)
        if self.normalize is not None:
            flat = self.normalize(flat)
        return self.head(self.features(flat))


class ActorMean(nn.Module):
    """
    The mean action of a :class:`GaussianActor` alone (its torch form, for :class:`TorchAsNumpy`).

    :param actor: the actor
    """

    def __init__(self, actor: "GaussianActor") -> None:
        super().__init__()
        self.actor = actor

    def forward(self, features: th.Tensor) -> th.Tensor:
        return self.actor(features)[0]


class GaussianActor(nn.Module):
    """
    The trainable part of the policy: ``mean = W h(y) + b`` and a state-independent ``log_std``.

    :param features_dim: size of the actor's fixed input features ``y``
    :param action_dim: size of the action
    :param net_arch: hidden layers of ``h``; empty for a policy that is linear in ``y``
    :param activation_fn: activation of the hidden layers
    :param log_std_init: initial log standard deviation of every action dimension
    """

    def __init__(
        self,
        features_dim: int,
        action_dim: int,
        net_arch: list[int],
        activation_fn: type[nn.Module],
        log_std_init: float,
    ) -> None:
        super().__init__()
        self.net = nn.Sequential(*create_mlp(features_dim, -1, net_arch, activation_fn))
        self.action_net = nn.Linear(net_arch[-1] if net_arch else features_dim, action_dim)
        # Zero initial mean action: the first rollout is pure exploration noise, whatever the features.
        nn.init.zeros_(self.action_net.weight)
        nn.init.zeros_(self.action_net.bias)
        self.log_std = nn.Parameter(th.full((action_dim,), float(log_std_init)))

    @property
    def is_linear(self) -> bool:
        """Whether the mean is linear in the features (no hidden layers)."""
        return len(self.net) == 0

    @property
    def linear_head_roles(self) -> dict[str, str]:
        """The parameter names of ``W``, ``b`` and ``log_std``, for the closed-form Fisher of a linear head."""
        return {"weight": "action_net.weight", "bias": "action_net.bias", "log_std": "log_std"}

    def forward(self, features: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
        return self.action_net(self.net(features)), self.log_std

    def fisher_products(
        self, features: th.Tensor, actions: th.Tensor, estimator: str, damping: float
    ) -> FisherProducts:
        """
        The Fisher-vector products of this actor at its current parameters, on a batch.

        :param features: the batch's features ``y``
        :param actions: its actions
        :param estimator: ``"empirical"`` (the sampled actions' scores) or ``"analytic"`` (the Gaussian's expected
            Fisher)
        :param damping: added to the Fisher's diagonal
        :return: closed-form products for a linear head, ``torch.func`` products through hidden layers
        """
        params = {name: param.detach() for name, param in self.named_parameters()}
        analytic = estimator == "analytic"
        if self.is_linear:
            linear_fisher = LinearGaussianAnalyticFisher if analytic else LinearGaussianFisher
            return linear_fisher(features, actions, params, self.linear_head_roles, damping=damping)

        def mean_and_log_std(params: Params) -> tuple[th.Tensor, th.Tensor]:
            return functional_call(self, params, (features,))

        def log_likelihood(params: Params) -> th.Tensor:
            return gaussian_log_prob(actions, *mean_and_log_std(params))

        if analytic:
            return AnalyticGaussianFisher(log_likelihood, mean_and_log_std, params, damping=damping)
        return EmpiricalFisher(log_likelihood, params, damping=damping)
