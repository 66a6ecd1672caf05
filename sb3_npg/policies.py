"""
Gaussian policies for NPG: linear, random Fourier features (the paper's "RBF" policy) and MLP, each registered once
(:func:`register_policy`): its alias (NPG's ``policy_aliases``), its shipped-policy kind and its Optuna search space.
"""

import copy
import functools
from collections.abc import Callable
from typing import Any, ClassVar, TypeVar

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.distributions import DiagGaussianDistribution
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.preprocessing import get_flattened_obs_dim, is_image_space, preprocess_obs
from stable_baselines3.common.torch_layers import create_mlp
from stable_baselines3.common.type_aliases import PyTorchObs, Schedule
from torch import nn

from sb3_npg.actors import ActorMean, GaussianActor, NumpyConstantMean, NumpyLinearHead, NumpyMeanAction
from sb3_npg.hyperparameters import is_int, is_number
from sb3_npg.normalization import RunningObservationNormalizer
from sb3_npg.sanitize import non_finite_entries
from sb3_npg.torch_layers import (
    FeatureMap,
    IdentityFeatures,
    QuadraticFeatures,
    RandomFourierFeatures,
    TorchAsNumpy,
    WrappedFeatureMap,
)
from sb3_npg.value_functions import StandardizedRegressor, epoch_permutations, fit_least_squares, fit_regression

VALUE_FUNCTIONS = ("mlp", "quadratic")
#: Allowed ``log_std_init``: std from 2e-9 to 7.4, SB3's bounds for a Gaussian's log-std. Outside, the first
#: rollout is deterministic or pure noise and every natural-gradient step is refused.
LOG_STD_INIT_RANGE = (-20.0, 2.0)


def check_layer_sizes(name: str, sizes: Any) -> list[int]:
    """
    :param name: the argument's name, for the error
    :param sizes: hidden layer sizes
    :return: them as a list, after checking that they are positive integers
    """
    if sizes is None:
        return []
    try:
        sizes = list(sizes)
    except TypeError:
        raise ValueError(f"{name} must be a list of positive integers, got {sizes!r}") from None
    if not all(is_int(n) and n >= 1 for n in sizes):
        raise ValueError(f"{name} must be a list of positive integers, got {sizes!r}")
    return [int(n) for n in sizes]


class NPGPolicy(BasePolicy):
    """
    Policy and value function for NPG: ``a ~ N(W h(phi(s)) + b, diag(sigma^2))`` where ``phi`` is a fixed
    (never trained) feature map, ``h`` an optional MLP, and ``sigma`` state independent. The value function
    ``V(s)`` sees the observation itself, never the actor's features.

    Subclasses choose ``phi`` with :meth:`make_actor_features`, which returns a
    :class:`~sb3_npg.torch_layers.FeatureMap`: the rollouts' NumPy mean action is composed from that map's own NumPy
    form (:meth:`numpy_mean_action`), so a new map cannot act off-policy.

    With ``normalize_observations``, both the actor and the value function see ``(s - mean) / sqrt(var + 1e-8)``
    clipped to [-10, 10], with running statistics kept as buffers of the policy (saved in the model's zip): NPG
    updates them from every sampled batch; acting and ``predict`` only read them.

    :param observation_space: observation space (a ``Box``)
    :param action_space: action space (a ``Box``)
    :param lr_schedule: learning rate schedule of the value function optimizer
    :param use_sde: must be False (gSDE is not supported)
    :param net_arch: hidden layers of the actor's MLP ``h``; empty (default) for a linear head
    :param activation_fn: activation of all hidden layers
    :param log_std_init: initial log standard deviation (the authors' code uses 0)
    :param value_function: ``"mlp"`` (an MLP trained by regression on standardized returns) or ``"quadratic"``
        (least squares on the features ``[1, s, s^2]``, fitted in closed form, as in the paper's baseline)
    :param value_net_arch: hidden layers of the MLP value function
    :param optimizer_class: optimizer of the MLP value function
    :param optimizer_kwargs: extra keyword arguments of the optimizer
    :param normalize_observations: normalize the observations with the policy's own running statistics (NPG turns
        it on unless the env already normalizes them with ``VecNormalize``)
    """

    #: The Optuna search space of the policy's own keyword arguments (the zoo's ``-optimize``): name -> choices.
    search_space: ClassVar[dict[str, list[Any]]] = {}

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        lr_schedule: Schedule,
        use_sde: bool = False,
        net_arch: list[int] | None = None,
        activation_fn: type[nn.Module] = nn.Tanh,
        log_std_init: float = 0.0,
        value_function: str = "mlp",
        value_net_arch: list[int] | None = None,
        optimizer_class: type[th.optim.Optimizer] = th.optim.Adam,
        optimizer_kwargs: dict[str, Any] | None = None,
        normalize_observations: bool = False,
    ) -> None:
        if not isinstance(action_space, spaces.Box):
            raise ValueError(f"{type(self).__name__} supports only Box action spaces, got {action_space}")
        if not isinstance(observation_space, spaces.Box):
            raise ValueError(f"{type(self).__name__} supports only Box observation spaces, got {observation_space}")
        if use_sde:
            raise ValueError("NPG policies do not support gSDE (use_sde=True)")
        if value_function not in VALUE_FUNCTIONS:
            raise ValueError(f"value_function must be one of {VALUE_FUNCTIONS}, got {value_function!r}")
        low, high = LOG_STD_INIT_RANGE
        number = is_number(log_std_init)
        if not (number and low <= log_std_init <= high):
            raise ValueError(f"log_std_init must be a number in [{low}, {high}], got {log_std_init!r}")
        if is_image_space(observation_space, check_channels=False):
            raise ValueError(
                f"{type(self).__name__} takes vector observations, got the image space {observation_space}: "
                "NPG's policies would flatten raw 0-255 pixels; convert them to float features first"
            )
        if not isinstance(normalize_observations, bool | np.bool_):
            raise ValueError(f"normalize_observations must be True or False, got {normalize_observations!r}")
        net_arch = check_layer_sizes("net_arch", net_arch)
        value_net_arch = None if value_net_arch is None else check_layer_sizes("value_net_arch", value_net_arch)
        super().__init__(
            observation_space,
            action_space,
            optimizer_class=optimizer_class,
            optimizer_kwargs=optimizer_kwargs,
            squash_output=False,
        )
        self.net_arch = list(net_arch or [])
        self.activation_fn = activation_fn
        self.log_std_init = log_std_init
        self.value_function = value_function
        self.value_net_arch = [64, 64] if value_net_arch is None else list(value_net_arch)
        self.normalize_observations = bool(normalize_observations)
        obs_dim = get_flattened_obs_dim(observation_space)
        action_dim = int(np.prod(action_space.shape))

        self.observation_normalizer = RunningObservationNormalizer(obs_dim) if normalize_observations else None
        self.actor_features = self._as_feature_map(self.make_actor_features(obs_dim))
        self.actor = GaussianActor(self.actor_features_dim, action_dim, self.net_arch, activation_fn, log_std_init)
        self.action_dist = DiagGaussianDistribution(action_dim)
        if value_function == "quadratic":
            quadratic = QuadraticFeatures(obs_dim)
            self.value_features: nn.Module = quadratic
            self.value_net: nn.Module = nn.Linear(quadratic.features_dim, 1)
            nn.init.zeros_(self.value_net.weight)
            nn.init.zeros_(self.value_net.bias)
        else:
            self.value_features = nn.Identity()
            mlp = nn.Sequential(*create_mlp(obs_dim, 1, self.value_net_arch, activation_fn))
            self.value_net = StandardizedRegressor(mlp)
        # Only the value function is trained by gradient descent; the actor moves by natural-gradient steps.
        self.optimizer = self.optimizer_class(self.value_net.parameters(), lr=lr_schedule(1), **self.optimizer_kwargs)

    # -- pieces a subclass may change ---------------------------------------------------------------------

    def make_actor_features(self, obs_dim: int) -> FeatureMap | nn.Module:
        """
        :param obs_dim: size of the flattened observation
        :return: the actor's fixed feature map ``phi`` (identity here: the actor sees the observation). A
            :class:`~sb3_npg.torch_layers.FeatureMap` declares its size and, optionally, a faster NumPy form and a
            fit on the first batch; a plain ``nn.Module`` is accepted when ``self.actor_features_dim`` is set to its
            output size (its NumPy form is then its torch form)
        """
        return IdentityFeatures(obs_dim)

    def _as_feature_map(self, features: FeatureMap | nn.Module) -> FeatureMap:
        """:return: ``features`` as a :class:`FeatureMap`, with ``actor_features_dim`` set to its size"""
        if isinstance(features, FeatureMap):
            self.actor_features_dim = features.features_dim
            return features
        size = getattr(self, "actor_features_dim", None)
        if not isinstance(features, nn.Module) or not (isinstance(size, int) and size >= 1):
            raise ValueError(
                f"{type(self).__name__}.make_actor_features must return a FeatureMap (or an nn.Module with "
                f"self.actor_features_dim set to its output size), got {features!r} with actor_features_dim={size!r}"
            )
        return WrappedFeatureMap(features, size)

    def normalized_observations(self, obs: PyTorchObs) -> th.Tensor:
        """:return: the flattened observations as the actor and the value function see them (normalized if asked)"""
        flat = self.flat_observations(obs)
        return flat if self.observation_normalizer is None else self.observation_normalizer(flat)

    def update_observation_statistics(self, observations: np.ndarray) -> None:
        """
        Merge a batch of raw (flattened or not) observations into the normalization statistics; nothing without them.

        :param observations: the batch, shape ``(N, *obs_shape)``
        """
        if self.observation_normalizer is not None:
            self.observation_normalizer.update(np.asarray(observations).reshape(len(observations), -1))

    @property
    def needs_feature_fit(self) -> bool:
        """Whether the feature map still has to be fitted on a batch (the RFF bandwidth before the first rollout)."""
        return self.actor_features.needs_fit

    def fit_actor_features(self, observations: th.Tensor) -> None:
        """
        Fit the feature map on a batch of observations (normalized as the actor sees them), if it needs a fit.

        :param observations: raw observations, shape ``(N, *obs_shape)``
        """
        if self.needs_feature_fit:
            self.actor_features.fit(self.normalized_observations(observations))

    def actor_inputs(self, obs: th.Tensor) -> th.Tensor:
        """:return: the fixed features ``phi(s)`` that the trainable actor sees, shape (N, features_dim)."""
        inputs = self.normalized_observations(obs)
        if self.needs_feature_fit:
            if not self.mean_ignores_observations():
                raise RuntimeError(
                    f"{type(self).__name__} has trained weights but an unfitted feature map: fit it with "
                    "fit_actor_features(observations)"
                )
            # Before the map is fitted W = 0, so the mean W y + b = b does not depend on y.
            return th.zeros(inputs.shape[0], self.actor_features_dim, dtype=inputs.dtype, device=inputs.device)
        return self.actor_features(inputs)

    def numpy_mean_action(self) -> Callable[[np.ndarray], np.ndarray]:
        """
        A NumPy copy of the current mean action, for rollouts, composed from the NumPy forms of the normalization,
        the feature map and the head: what :meth:`mean_and_log_std` computes, without a PyTorch call per step for
        linear heads (an MLP head runs its torch form).

        :return: a picklable function from a batch of (raw) observations to mean actions
        """
        if self.needs_feature_fit:
            if not self.mean_ignores_observations():
                raise RuntimeError(f"{type(self).__name__} has trained weights but an unfitted feature map")
            return NumpyConstantMean(self.actor.action_net.bias.detach().cpu().numpy().copy())
        head: Callable[[np.ndarray], np.ndarray]
        if self.actor.is_linear:
            weight_t = self.actor.action_net.weight.detach().cpu().numpy().T.copy()
            bias = self.actor.action_net.bias.detach().cpu().numpy().copy()
            head = NumpyLinearHead(weight_t, bias)
        else:
            head = TorchAsNumpy(ActorMean(copy.deepcopy(self.actor)).eval())
        normalize = None if self.observation_normalizer is None else self.observation_normalizer.numpy_form()
        return NumpyMeanAction(normalize, self.actor_features.numpy_form(), head)

    def mean_ignores_observations(self) -> bool:
        """Whether the mean action is the same for every observation (an output layer with ``W = 0``, as at start)."""
        return not bool(self.actor.action_net.weight.any())

    def value_fit(
        self, observations: th.Tensor, returns: th.Tensor, ridge: float, n_epochs: int, batch_size: int
    ) -> Callable[[], float]:
        """
        :param observations: the batch's raw observations
        :param returns: their value targets
        :param ridge: relative ridge coefficient of the quadratic value function's least squares
        :param n_epochs: epochs of the MLP value function's regression
        :param batch_size: its minibatch size
        :return: the value function's fit on this batch, to be called now or in another thread, returning its loss:
            its inputs (the normalized observations, the minibatch orders drawn from PyTorch's seeded generator) are
            prepared here
        """
        flat_obs = self.normalized_observations(observations)
        if self.value_function == "quadratic":
            return functools.partial(fit_least_squares, self.value_net, self.value_features(flat_obs), returns, ridge)
        permutations = epoch_permutations(flat_obs.shape[0], n_epochs)
        return functools.partial(
            fit_regression,
            self.value_net,
            self.optimizer,
            flat_obs,
            returns,
            n_epochs,
            batch_size,
            permutations=permutations,
        )

    def clamp_log_std(self) -> bool:
        """
        Clamp the actor's log-std into ``LOG_STD_INIT_RANGE``, the bound :meth:`state_problems` (and so ``NPG.load``)
        accepts.

        :return: whether a finite entry was outside it
        """
        low, high = LOG_STD_INIT_RANGE
        log_std = self.actor.log_std.detach()
        outside = bool((th.isfinite(log_std) & ((log_std < low) | (log_std > high))).any())
        if outside:
            with th.no_grad():
                self.actor.log_std.clamp_(low, high)
        return outside

    def state_problems(self) -> list[str]:
        """
        :return: what makes the policy's current state unusable (non-finite weights or buffers, a log-std outside
            [-20, 2], broken normalization statistics), for ``set_parameters`` to refuse; empty if none
        """
        found = [
            f"non-finite values in {name}"
            for name, tensor in self.named_parameters()
            if not bool(th.isfinite(tensor).all())
        ]
        found += [
            f"non-finite values in the buffer {name}"
            for name, tensor in self.named_buffers()
            if not name.endswith("bandwidth") and tensor.is_floating_point() and not bool(th.isfinite(tensor).all())
        ]
        low, high = LOG_STD_INIT_RANGE
        log_std = self.actor.log_std.detach()
        if bool(th.isfinite(log_std).all()) and not bool(((log_std >= low) & (log_std <= high)).all()):
            found.append(f"actor.log_std outside [{low}, {high}]: {log_std.tolist()}")
        for name, module in self.named_modules():
            bandwidth = getattr(module, "bandwidth", None)
            set_but_invalid = isinstance(bandwidth, th.Tensor) and not bool(th.isnan(bandwidth))
            if set_but_invalid and not (bool(th.isfinite(bandwidth)) and float(bandwidth) > 0):
                found.append(f"{name}.bandwidth = {float(bandwidth)} (must be a positive number, or NaN: unset)")
        if self.needs_feature_fit and not self.mean_ignores_observations():
            found.append("trained weights on an unfitted feature map (a NaN bandwidth?)")
        if self.observation_normalizer is not None:
            found += [f"observation_normalizer: {problem}" for problem in self.observation_normalizer.problems()]
        return found

    # -- SB3 policy interface -----------------------------------------------------------------------------

    def flat_observations(self, obs: PyTorchObs) -> th.Tensor:
        """:return: observations as a float tensor of shape (N, obs_dim)."""
        observations = preprocess_obs(obs, self.observation_space, normalize_images=False)
        return observations.reshape(observations.shape[0], -1)

    def mean_and_log_std(self, obs: PyTorchObs) -> tuple[th.Tensor, th.Tensor]:
        """:return: the Gaussian's mean action, shape (N, action_dim), and its log standard deviation."""
        return self.actor(self.actor_inputs(obs))

    def get_distribution(self, obs: PyTorchObs) -> DiagGaussianDistribution:
        mean, log_std = self.mean_and_log_std(obs)
        return self.action_dist.proba_distribution(mean, log_std)

    def predict_values(self, obs: PyTorchObs) -> th.Tensor:
        return self.value_net(self.value_features(self.normalized_observations(obs)))

    def forward(self, obs: th.Tensor, deterministic: bool = False) -> tuple[th.Tensor, th.Tensor, th.Tensor]:
        distribution = self.get_distribution(obs)
        actions = distribution.get_actions(deterministic=deterministic)
        return actions, self.predict_values(obs), distribution.log_prob(actions)

    def evaluate_actions(self, obs: PyTorchObs, actions: th.Tensor) -> tuple[th.Tensor, th.Tensor, th.Tensor]:
        distribution = self.get_distribution(obs)
        return self.predict_values(obs), distribution.log_prob(actions), distribution.entropy()

    def _predict(self, observation: PyTorchObs, deterministic: bool = False) -> th.Tensor:
        if isinstance(observation, th.Tensor) and not bool(th.isfinite(observation).all()):
            raise ValueError(
                f"{type(self).__name__}.predict: the observation has "
                f"{non_finite_entries(observation.detach().cpu().numpy())}; the policy acts on finite observations"
            )
        return self.get_distribution(observation).get_actions(deterministic=deterministic)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.pop("normalize_images")  # Box observations only: there are no images to normalize
        data.update(
            net_arch=self.net_arch,
            activation_fn=self.activation_fn,
            log_std_init=self.log_std_init,
            value_function=self.value_function,
            value_net_arch=self.value_net_arch,
            optimizer_class=self.optimizer_class,
            optimizer_kwargs=self.optimizer_kwargs,
            lr_schedule=self._dummy_schedule,
        )
        if self.normalize_observations:  # absent (False) in models saved before it existed: they load unchanged
            data["normalize_observations"] = True
        return data


#: The policy classes by alias (``NPG("LinearPolicy", ...)``): ``NPG.policy_aliases`` is this dict.
POLICY_ALIASES: dict[str, type[NPGPolicy]] = {}
#: The shipped-policy kinds (``sb3_npg.pretrained.load(env_id, kind)``) and the class of each.
POLICY_KINDS: dict[str, type[NPGPolicy]] = {}
SomePolicy = TypeVar("SomePolicy", bound=type[NPGPolicy])


def register_policy(alias: str | None = None, kind: str | None = None) -> Callable[[SomePolicy], SomePolicy]:
    """
    A class decorator that registers a policy class once: its alias, and the kind of its shipped policies if any.
    Its Fisher products come with its actor (:meth:`~sb3_npg.actors.GaussianActor.fisher_products`), its Optuna
    search space with its ``search_space``.

    :param alias: the name ``NPG`` takes for it (default: the class name)
    :param kind: the kind name of its shipped policies (``"linear"``, ``"rff"``), or None
    :return: the decorator
    """

    def register(policy_class: SomePolicy) -> SomePolicy:
        if not (isinstance(policy_class, type) and issubclass(policy_class, NPGPolicy)):
            raise TypeError(f"register_policy registers NPGPolicy subclasses, got {policy_class!r}")
        name = alias or policy_class.__name__
        for registry, key in ((POLICY_ALIASES, name), (POLICY_KINDS, kind)):
            if key is not None and registry.get(key, policy_class) is not policy_class:
                raise ValueError(f"register_policy: {key!r} is already {registry[key].__name__}")
        POLICY_ALIASES[name] = policy_class
        if kind is not None:
            POLICY_KINDS[kind] = policy_class
        return policy_class

    return register


@register_policy(kind="linear")
class LinearPolicy(NPGPolicy):
    """
    The paper's linear policy ``a ~ N(W s + b, sigma)`` (Section 2.2). Same parameters as :class:`NPGPolicy`
    except ``net_arch``, which is always empty.
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        if kwargs.get("net_arch"):
            raise ValueError("LinearPolicy has no hidden layers; use MlpPolicy for net_arch")
        super().__init__(*args, **kwargs)


@register_policy(kind="rff")
class RFFPolicy(NPGPolicy):
    """
    The paper's "RBF" policy: ``a ~ N(W y + b, sigma)`` on random Fourier features
    ``y = sin(P s / nu + phi)`` (eq. 6). Only ``W``, ``b`` and ``log sigma`` learn.

    :param n_features: number of random Fourier features (the paper uses up to 500)
    :param bandwidth: the bandwidth ``nu``; ``None`` (default) estimates it as the mean pairwise distance between
        the observations of the first rollout
    :param kwargs: the other parameters of :class:`NPGPolicy` (``net_arch`` must stay empty)
    """

    search_space: ClassVar[dict[str, list[Any]]] = {"n_features": [100, 250, 500, 1000]}

    def __init__(self, *args: Any, n_features: int = 500, bandwidth: float | None = None, **kwargs: Any) -> None:
        if kwargs.get("net_arch"):
            raise ValueError("RFFPolicy has no hidden layers; use MlpPolicy for net_arch")
        self.n_features = n_features
        self.initial_bandwidth = bandwidth
        super().__init__(*args, **kwargs)

    def make_actor_features(self, obs_dim: int) -> FeatureMap:
        return RandomFourierFeatures(obs_dim, self.n_features, self.initial_bandwidth)

    @property
    def needs_bandwidth(self) -> bool:
        """Whether the bandwidth ``nu`` still has to be estimated from data."""
        return self.needs_feature_fit

    def fit_bandwidth(self, observations: th.Tensor) -> float:
        """
        Estimate ``nu`` as the mean pairwise distance between ``observations`` (normalized as the actor sees them).

        :param observations: batch of raw observations
        :return: the bandwidth
        """
        return self.actor_features.fit_bandwidth(self.normalized_observations(observations))

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(n_features=self.n_features, bandwidth=self.initial_bandwidth)
        return data


@register_policy()
class MlpPolicy(NPGPolicy):
    """
    A neural-network Gaussian policy (the paper's NN comparison), trained by the same natural gradient.
    Same parameters as :class:`NPGPolicy`, with ``net_arch`` defaulting to two hidden layers of 64.
    """

    def __init__(self, *args: Any, net_arch: list[int] | None = None, **kwargs: Any) -> None:
        super().__init__(*args, net_arch=[64, 64] if net_arch is None else net_arch, **kwargs)
