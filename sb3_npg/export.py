"""
Exporting a trained linear or RFF policy to one small ``.npz`` file of NumPy arrays (its observation normalization,
its feature map and its linear head), from which :mod:`sb3_npg.exported_policy` acts with NumPy alone::

    from sb3_npg import NPG
    from sb3_npg.export import export_policy

    export_policy(NPG.load("hopper_linear.zip"), "hopper_linear.npz")

The file's layout is described in :mod:`sb3_npg.exported_policy`, whose ``load_exported(path).act(observation)``
returns what ``model.predict(observation, deterministic=True)[0]`` returns.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.policies import BasePolicy

from sb3_npg.exported_policy import FORMAT_VERSION
from sb3_npg.normalization import RunningObservationNormalizer
from sb3_npg.policies import NPGPolicy
from sb3_npg.torch_layers import IdentityFeatures, RandomFourierFeatures

#: The path of the dependency-free acting module, to copy next to the code that deploys an exported policy.
ACTING_MODULE = Path(__file__).with_name("exported_policy.py")
#: The policy methods on ``predict(deterministic=True)``'s path: a subclass that overrides one acts otherwise than the
#: exported arithmetic, so it is refused.
ACTING_METHODS = (
    "predict",
    "_predict",
    "get_distribution",
    "mean_and_log_std",
    "actor_inputs",
    "normalized_observations",
    "flat_observations",
)


def _policy_of(model_or_policy: Any) -> BasePolicy:
    """:return: the policy of a model (refused if its env normalizes observations outside the policy), or the policy"""
    if isinstance(model_or_policy, BaseAlgorithm):
        vec_normalize = model_or_policy.get_vec_normalize_env()
        if vec_normalize is not None and vec_normalize.norm_obs:
            raise ValueError(
                "The model's env normalizes observations with VecNormalize, outside the policy: the exported policy "
                "would act on raw observations with weights trained on normalized ones. Fold the statistics into the "
                "policy first (sb3_npg.pretrained.folding.fold_vecnormalize) and export the folded model"
            )
        return model_or_policy.policy
    if isinstance(model_or_policy, BasePolicy):
        return model_or_policy
    raise ValueError(f"export_policy takes an SB3 model or policy, got {type(model_or_policy).__name__}")


def policy_arrays(model_or_policy: Any) -> dict[str, np.ndarray]:
    """
    :param model_or_policy: an NPG model (or its policy) with a linear or RFF policy, trained
    :return: the arrays of its exported file, by key (see :mod:`sb3_npg.exported_policy`)
    :raise ValueError: for a policy that cannot be exported, naming why: not an ``NPGPolicy``, hidden layers (an
        ``MlpPolicy``), another feature map, a non-``Box`` space, an RFF policy whose bandwidth is not set yet, or a
        model whose env normalizes its observations outside the policy
    """
    policy = _policy_of(model_or_policy)
    for name in ("observation", "action"):
        space = getattr(policy, f"{name}_space")
        if not isinstance(space, spaces.Box):
            raise ValueError(f"Only Box spaces can be exported, the policy's {name} space is {space}")
    if not isinstance(policy, NPGPolicy):
        raise ValueError(f"Only NPG's linear and RFF policies can be exported, got a {type(policy).__name__}")
    overridden = [name for name in ACTING_METHODS if getattr(type(policy), name) is not getattr(NPGPolicy, name)]
    if overridden:
        raise ValueError(f"{type(policy).__name__} overrides {', '.join(overridden)}: its actions cannot be exported")
    if not policy.actor.is_linear:
        raise ValueError(
            f"{type(policy).__name__} has hidden layers (net_arch={policy.net_arch}): only a head linear in the "
            "features (LinearPolicy, RFFPolicy) can be exported"
        )
    features = policy.actor_features
    if type(features) is RandomFourierFeatures:
        if not features.bandwidth_is_set:
            raise ValueError(
                "The RFF policy's bandwidth is not set yet (it is estimated from the first rollout): train the model "
                "or fit_actor_features(observations) before exporting it"
            )
        kind = "rff"
        feature_arrays = {
            "features": np.array("fourier"),
            "projection": features.projection.detach().cpu().numpy().copy(),
            "phase": features.phase.detach().cpu().numpy().copy(),
            "bandwidth": features.bandwidth.detach().cpu().numpy().copy(),
        }
    elif type(features) is IdentityFeatures:
        kind = "linear"
        feature_arrays = {"features": np.array("identity")}
    else:
        raise ValueError(
            f"{type(policy).__name__}'s feature map is a {type(features).__name__}: only the identity and random "
            "Fourier features can be exported"
        )
    normalizer = policy.observation_normalizer
    normalization: dict[str, np.ndarray] = {"normalize": np.array(normalizer is not None)}
    if normalizer is not None:
        if type(normalizer) is not RunningObservationNormalizer:
            raise ValueError(f"The observation normalizer {type(normalizer).__name__} cannot be exported")
        normalization.update(
            obs_mean=normalizer.mean.detach().cpu().numpy().copy(),
            obs_var=normalizer.var.detach().cpu().numpy().copy(),
            obs_epsilon=np.array(float(normalizer.epsilon)),
            obs_clip=np.array(float(normalizer.clip_obs)),
        )
    head = policy.actor.action_net
    return {
        "format_version": np.array(FORMAT_VERSION),
        "kind": np.array(kind),
        "observation_shape": np.array(policy.observation_space.shape, dtype=np.int64),
        "action_shape": np.array(policy.action_space.shape, dtype=np.int64),
        **normalization,
        **feature_arrays,
        "weight": head.weight.detach().cpu().numpy().copy(),
        "bias": head.bias.detach().cpu().numpy().copy(),
        "action_low": np.asarray(policy.action_space.low).copy(),
        "action_high": np.asarray(policy.action_space.high).copy(),
        "squash_output": np.array(bool(policy.squash_output)),
    }


def export_policy(model_or_policy: Any, path: str | os.PathLike[str]) -> Path:
    """
    Write a trained linear or RFF policy to one ``.npz`` file (NumPy arrays only, readable with
    ``allow_pickle=False``) from which ``sb3_npg.exported_policy.load_exported(path).act(observation)`` returns what
    ``predict(observation, deterministic=True)[0]`` returns, without PyTorch or Stable-Baselines3.

    :param model_or_policy: an NPG model or its policy (``LinearPolicy``, ``RFFPolicy``, or an ``NPGPolicy`` with the
        same pieces)
    :param path: the file to write (NumPy adds ``.npz`` if it lacks the suffix)
    :return: the path written
    :raise ValueError: for a policy that cannot be exported (see :func:`policy_arrays`), naming why
    """
    arrays = policy_arrays(model_or_policy)
    path = Path(path)
    if path.suffix != ".npz":
        path = path.with_name(path.name + ".npz")
    np.savez(path, **arrays)
    return path


__all__ = ["ACTING_MODULE", "export_policy", "policy_arrays"]
