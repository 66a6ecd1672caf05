"""Tests of sb3_npg.policies: the Gaussian policies' math and SB3 interface."""

import gymnasium as gym
import numpy as np
import pytest
import torch as th

from sb3_npg import NPG
from sb3_npg.natural_gradient import gaussian_kl, gaussian_log_prob
from sb3_npg.policies import (
    POLICY_ALIASES,
    POLICY_KINDS,
    LinearPolicy,
    MlpPolicy,
    NPGPolicy,
    RFFPolicy,
    register_policy,
)
from sb3_npg.torch_layers import FeatureMap

OBS = gym.spaces.Box(-np.inf, np.inf, (3,), np.float32)
ACT = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)


def constant(_):
    return 1e-3


def test_log_prob_matches_torch_normal():
    mean, log_std, actions = th.randn(5, 2), th.randn(2) * 0.3, th.randn(5, 2)
    expected = th.distributions.Normal(mean, th.exp(log_std)).log_prob(actions).sum(-1)
    th.testing.assert_close(gaussian_log_prob(actions, mean, log_std), expected)


def test_kl_matches_torch():
    p_mean, q_mean, p_ls, q_ls = th.randn(4, 2), th.randn(4, 2), th.randn(2) * 0.2, th.randn(2) * 0.2
    p = th.distributions.Normal(p_mean, th.exp(p_ls))
    q = th.distributions.Normal(q_mean, th.exp(q_ls))
    th.testing.assert_close(gaussian_kl(p_mean, p_ls, q_mean, q_ls), th.distributions.kl_divergence(p, q).sum(-1))


def test_linear_policy_mean_is_ws_plus_b_and_log_std_is_configurable():
    policy = LinearPolicy(OBS, ACT, constant, log_std_init=-0.5)
    with th.no_grad():
        policy.actor.action_net.weight.copy_(th.arange(6.0).reshape(2, 3))
        policy.actor.action_net.bias.copy_(th.tensor([0.1, -0.1]))
    obs = th.tensor([[1.0, 2.0, 3.0]])
    mean, log_std = policy.mean_and_log_std(obs)
    th.testing.assert_close(mean, th.tensor([[8.1, 25.9]]))
    th.testing.assert_close(log_std, th.tensor([-0.5, -0.5]))
    assert policy.numpy_mean_action()(obs.numpy()) == pytest.approx(mean.detach().numpy())


def test_deterministic_predict_is_the_gaussian_mean():
    policy = LinearPolicy(OBS, ACT, constant)
    with th.no_grad():
        policy.actor.action_net.weight.fill_(0.1)
    obs = np.array([[1.0, -1.0, 2.0]], dtype=np.float32)
    action, _ = policy.predict(obs, deterministic=True)
    mean, _ = policy.mean_and_log_std(th.as_tensor(obs))
    np.testing.assert_allclose(action, np.clip(mean.detach().numpy(), -1, 1), rtol=1e-6)


def test_rff_policy_uses_the_fourier_features():
    policy = RFFPolicy(OBS, ACT, constant, n_features=8, bandwidth=2.0)
    obs = th.randn(4, 3)
    expected = th.sin(obs @ policy.actor_features.projection.T / 2.0 + policy.actor_features.phase)
    th.testing.assert_close(policy.actor_inputs(obs), expected)
    assert policy.actor.action_net.in_features == 8
    trainable = {name for name, _ in policy.actor.named_parameters()}
    assert trainable == {"action_net.weight", "action_net.bias", "log_std"}


def test_rff_policy_without_bandwidth_refuses_trained_weights():
    policy = RFFPolicy(OBS, ACT, constant, n_features=8)
    assert policy.needs_bandwidth
    mean, _ = policy.mean_and_log_std(th.randn(2, 3))  # W = 0: the mean is b, whatever the features
    assert th.equal(mean, th.zeros(2, 2))
    with th.no_grad():
        policy.actor.action_net.weight.fill_(1.0)
    with pytest.raises(RuntimeError, match="unfitted feature map"):
        policy.mean_and_log_std(th.randn(2, 3))


def test_value_function_choices():
    quadratic = LinearPolicy(OBS, ACT, constant, value_function="quadratic")
    assert isinstance(quadratic.value_net, th.nn.Linear) and quadratic.value_net.in_features == 6
    mlp = LinearPolicy(OBS, ACT, constant, value_function="mlp", value_net_arch=[16])
    assert mlp.predict_values(th.zeros(3, 3)).shape == (3, 1)
    with pytest.raises(ValueError, match="value_function"):
        LinearPolicy(OBS, ACT, constant, value_function="cubic")


def test_mlp_policy_has_hidden_layers_and_its_numpy_mean_is_the_torch_mean():
    policy = MlpPolicy(OBS, ACT, constant)
    assert not policy.actor.is_linear
    with th.no_grad():
        policy.actor.action_net.weight.normal_()
    obs = th.randn(4, 3)
    mean = policy.mean_and_log_std(obs)[0].detach()
    np.testing.assert_allclose(policy.numpy_mean_action()(obs.numpy()), mean, rtol=1e-6)  # summed in another order


@pytest.mark.parametrize(
    ("policy_class", "kwargs", "match"),
    [
        (LinearPolicy, {"net_arch": [8]}, "no hidden layers"),
        (RFFPolicy, {"net_arch": [8]}, "no hidden layers"),
        (LinearPolicy, {"use_sde": True}, "gSDE"),
        (LinearPolicy, {"log_std_init": float("nan")}, "log_std_init"),
    ],
)
def test_policy_rejects_bad_arguments(policy_class, kwargs, match):
    with pytest.raises(ValueError, match=match):
        policy_class(OBS, ACT, constant, **kwargs)


def test_policy_rejects_discrete_actions():
    with pytest.raises(ValueError, match="Box action spaces"):
        LinearPolicy(OBS, gym.spaces.Discrete(3), constant)


def test_policy_save_load_round_trip(tmp_path):
    policy = RFFPolicy(OBS, ACT, constant, n_features=8, bandwidth=1.5)
    with th.no_grad():
        policy.actor.action_net.weight.normal_()
    policy.save(tmp_path / "policy.pth")
    loaded = RFFPolicy.load(tmp_path / "policy.pth")
    obs = np.random.default_rng(0).normal(size=(5, 3)).astype(np.float32)
    np.testing.assert_array_equal(
        policy.predict(obs, deterministic=True)[0], loaded.predict(obs, deterministic=True)[0]
    )


class SquaredFeatures(FeatureMap):
    """``[s, s * s]``: a new feature map written as CONTRIBUTING.md says (no NumPy twin: it is derived)."""

    def __init__(self, obs_dim: int) -> None:
        super().__init__(2 * obs_dim)

    def forward(self, observations: th.Tensor) -> th.Tensor:
        return th.cat([observations, observations * observations], dim=-1)


@pytest.fixture
def new_policies():
    """
    CONTRIBUTING's "add a policy": a feature map (above) and a policy class that registers itself; nothing else.
    Registered for one test: the registry is restored after it.
    """
    aliases, kinds = dict(POLICY_ALIASES), dict(POLICY_KINDS)

    @register_policy(kind="squared")
    class SquaredPolicy(NPGPolicy):
        def make_actor_features(self, obs_dim: int) -> FeatureMap:
            return SquaredFeatures(obs_dim)

    @register_policy()
    class PlainModulePolicy(NPGPolicy):
        """The older recipe: a plain module, its size in ``actor_features_dim``."""

        def make_actor_features(self, obs_dim: int) -> th.nn.Module:
            self.actor_features_dim = obs_dim
            return th.nn.Tanh()

    yield {"SquaredPolicy": SquaredPolicy, "PlainModulePolicy": PlainModulePolicy}
    for registry, saved in ((POLICY_ALIASES, aliases), (POLICY_KINDS, kinds)):
        registry.clear()
        registry.update(saved)


@pytest.mark.parametrize("policy", ["SquaredPolicy", "PlainModulePolicy", "LinearPolicy", "RFFPolicy", "MlpPolicy"])
def test_a_new_feature_map_acts_with_the_mean_the_update_differentiates(policy, new_policies):
    assert NPG.policy_aliases[policy] is {**new_policies, **POLICY_ALIASES}[policy]  # known to NPG by its name
    size = {"n_features": 16} if policy == "RFFPolicy" else {}
    trained = NPG(policy, "Pendulum-v1", n_steps=200, seed=0, policy_kwargs=size).learn(400)  # trains
    assert trained.n_skipped_steps == 0 and trained.logger.name_to_value["train/kl"] > 0
    policy_kwargs = {**size, "log_std_init": -20.0}  # std 2e-9: a sampled action is the mean
    model = NPG(policy, "Pendulum-v1", n_steps=200, seed=0, policy_kwargs=policy_kwargs)
    model.learn(200)  # the first batch fits the statistics (and the RFF bandwidth); the step moves W
    with th.no_grad():
        model.policy.actor.action_net.weight.normal_()  # a mean that depends on the observation
    model._setup_learn(200, callback=None, reset_num_timesteps=False)
    model.collect_rollouts(model.env, model._init_callback(None), model.rollout_buffer, model.n_steps)
    buffer = model.rollout_buffer
    observations = th.as_tensor(buffer.observations.reshape(-1, 3))
    with th.no_grad():
        mean, _ = model.policy.mean_and_log_std(observations)
    assert mean.abs().max() > 0.5
    np.testing.assert_allclose(buffer.actions.reshape(-1, 1), mean.numpy(), atol=1e-5)


def test_each_policy_kind_is_registered_once_with_its_alias_and_shipped_kind():
    assert NPG.policy_aliases is POLICY_ALIASES
    assert {"LinearPolicy": LinearPolicy, "RFFPolicy": RFFPolicy, "MlpPolicy": MlpPolicy} == POLICY_ALIASES
    assert {"linear": LinearPolicy, "rff": RFFPolicy} == POLICY_KINDS
    assert RFFPolicy.search_space == {"n_features": [100, 250, 500, 1000]} and LinearPolicy.search_space == {}
    with pytest.raises(ValueError, match="'LinearPolicy' is already LinearPolicy"):

        @register_policy(alias="LinearPolicy")
        class Impostor(NPGPolicy):
            pass


def test_normalized_policy_feeds_normalized_observations_to_actor_and_value_function():
    policy = LinearPolicy(OBS, ACT, constant, normalize_observations=True)
    batch = np.random.default_rng(0).normal(loc=5.0, scale=3.0, size=(500, 3))
    policy.update_observation_statistics(batch)
    with th.no_grad():
        policy.actor.action_net.weight.fill_(1.0)
    obs = th.as_tensor(batch[:4], dtype=th.float32)
    normalized = (obs.double() - th.as_tensor(batch.mean(0))) / th.sqrt(th.as_tensor(batch.var(0)) + 1e-8)
    th.testing.assert_close(policy.normalized_observations(obs), normalized.float(), rtol=1e-4, atol=1e-4)
    th.testing.assert_close(policy.mean_and_log_std(obs)[0], policy.actor(normalized.float())[0], rtol=1e-4, atol=1e-4)
    mean = policy.mean_and_log_std(obs)[0].detach()
    np.testing.assert_allclose(policy.numpy_mean_action()(obs.numpy()), mean, rtol=1e-6)  # summed in another order
    # predict reads the statistics, never updates them
    count = float(policy.observation_normalizer.count)
    policy.predict(batch[:10].astype(np.float32))
    assert float(policy.observation_normalizer.count) == count


def test_policy_save_load_keeps_the_statistics_bitwise(tmp_path):
    policy = RFFPolicy(OBS, ACT, constant, n_features=8, bandwidth=1.5, normalize_observations=True)
    policy.update_observation_statistics(np.random.default_rng(1).normal(size=(100, 3)) * 7)
    policy.save(tmp_path / "policy.pth")
    loaded = RFFPolicy.load(tmp_path / "policy.pth")
    for name in ("mean", "var", "count"):
        assert th.equal(getattr(policy.observation_normalizer, name), getattr(loaded.observation_normalizer, name))


def test_policy_refuses_a_non_boolean_normalize_observations():
    with pytest.raises(ValueError, match="normalize_observations"):
        LinearPolicy(OBS, ACT, constant, normalize_observations="yes")
