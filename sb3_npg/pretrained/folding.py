"""
Folding ``VecNormalize`` statistics into an NPG policy: a model trained in a ``VecNormalize`` that normalizes
observations (every shipped zoo config: ``normalize: {'norm_obs': True, 'norm_reward': False}``) becomes one
self-contained zip whose policy normalizes raw observations itself (``normalize_observations=True``, its
:class:`~sb3_npg.normalization.RunningObservationNormalizer` buffers set to the statistics), so that
``predict(raw_observation)`` acts as the original did on ``vec_normalize.normalize_obs(raw_observation)``.
"""

from __future__ import annotations

import io

import torch as th
from stable_baselines3.common.preprocessing import get_flattened_obs_dim
from stable_baselines3.common.running_mean_std import RunningMeanStd
from stable_baselines3.common.vec_env import VecNormalize

from sb3_npg.normalization import CLIP_OBS, EPSILON
from sb3_npg.npg import NPG
from sb3_npg.policies import NPGPolicy


def fold_vecnormalize(model: NPG, vec_normalize: VecNormalize) -> NPG:
    """
    A copy of ``model`` whose policy normalizes raw observations with the observation statistics of
    ``vec_normalize`` (their mean, variance and count), which must be the policy normalizer's arithmetic: the same
    ``clip_obs`` and ``epsilon``. The model itself is left unchanged.

    :param model: an NPG model trained on observations normalized by ``vec_normalize``
    :param vec_normalize: its VecNormalize statistics (``VecNormalize.load``)
    :return: the self-contained model; ``save`` it to ship it
    :raise ValueError: when the policy already normalizes its observations (they would be normalized twice), the
        statistics normalize no observations or do not fit the policy's observations, or ``clip_obs`` or
        ``epsilon`` differ from the policy normalizer's
    """
    if not isinstance(model, NPG) or not isinstance(model.policy, NPGPolicy):
        raise ValueError(f"fold_vecnormalize takes an NPG model with an NPGPolicy, got {type(model).__name__}")
    if model.policy.normalize_observations:
        raise ValueError(
            "The policy already normalizes its observations (normalize_observations=True): it was trained on "
            "observations normalized twice, which its own statistics cannot hold; there is nothing to fold"
        )
    if not vec_normalize.norm_obs:
        raise ValueError("The VecNormalize statistics normalize no observations (norm_obs=False): nothing to fold")
    if not isinstance(vec_normalize.obs_rms, RunningMeanStd):
        raise ValueError("The VecNormalize statistics are per key of a Dict observation; NPG policies take a Box")
    for name, value, expected in (
        ("clip_obs", vec_normalize.clip_obs, CLIP_OBS),
        ("epsilon", vec_normalize.epsilon, EPSILON),
    ):
        if value != expected:
            raise ValueError(
                f"The VecNormalize statistics have {name}={value!r}, the policy's normalizer {expected!r}: folded, "
                "the policy would normalize otherwise than the env it was trained in"
            )
    rms = vec_normalize.obs_rms
    obs_dim = get_flattened_obs_dim(model.observation_space)
    if rms.mean.shape != (obs_dim,) or rms.var.shape != (obs_dim,):
        raise ValueError(
            f"The VecNormalize statistics are of observations of shape {rms.mean.shape}, the policy takes {obs_dim} "
            "numbers: they belong to another env"
        )

    buffer = io.BytesIO()
    model.save(buffer)  # a copy through SB3's own serialization: hyperparameters, policy and optimizer state
    buffer.seek(0)
    folded = NPG.load(buffer, device="cpu")
    old = folded.policy
    policy_kwargs = {**folded.policy_kwargs, "normalize_observations": True}
    policy = type(old)(**{**old._get_constructor_parameters(), "normalize_observations": True})
    state = old.state_dict()
    state.update(
        {
            "observation_normalizer.mean": th.as_tensor(rms.mean, dtype=th.float64).clone(),
            "observation_normalizer.var": th.as_tensor(rms.var, dtype=th.float64).clone(),
            "observation_normalizer.count": th.tensor(float(rms.count), dtype=th.float64),
        }
    )
    policy.load_state_dict(state)
    policy.optimizer.load_state_dict(old.optimizer.state_dict())
    folded.policy, folded.policy_kwargs = policy, policy_kwargs
    problems = policy.state_problems()
    if problems:
        raise ValueError(f"The folded policy is unusable: {'; '.join(problems)}")
    return folded
