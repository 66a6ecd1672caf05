"""Tests of sb3_npg.npg's refusals: a bad constructor argument, env, step count, seed, observation or saved file gets
an error that names it."""

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from stable_baselines3.common.buffers import RolloutBuffer
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import VecNormalize
from torch.nn.utils import parameters_to_vector

from sb3_npg import NPG

PENDULUM = "Pendulum-v1"


def test_a_delta_schedule_below_zero_stops_with_an_error_naming_it():
    model = NPG("LinearPolicy", PENDULUM, n_steps=256, seed=0, delta=lambda progress: progress - 0.5)
    with pytest.raises(ValueError, match=r"delta schedule .* gave -0\.5 at remaining progress 0\.000"):
        model.learn(512)  # the first iteration (progress 0.5: delta 0, a step of size 0) passes, the second stops


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"delta": 0.0}, "delta"),
        ({"delta": -1.0}, "delta"),
        ({"cg_max_steps": -1}, "cg_max_steps"),
        ({"cg_max_steps": 2.5}, "cg_max_steps"),
        ({"cg_damping": -1e-3}, "cg_damping"),
        ({"fixed_step_size": 0.0}, "fixed_step_size"),
        ({"line_search_max_iter": -1}, "line_search_max_iter"),
        ({"line_search_max_iter": 2.0}, "line_search_max_iter"),
        ({"gamma": 1.5}, "gamma"),
        ({"gae_lambda": -0.1}, "gae_lambda"),
        ({"n_steps": 0}, "n_steps"),
        ({"n_steps": 1}, "fewer than 2 samples"),
        ({"batch_size": 0}, "batch_size"),
        ({"n_critic_updates": -1}, "n_critic_updates"),
        ({"vf_ridge": float("nan")}, "vf_ridge"),
        ({"fisher": "exact"}, "fisher must be one of"),
        ({"policy_kwargs": {"value_function": "cubic"}}, "value_function"),
        ({"policy_kwargs": {"n_features": 0}}, "n_features"),
    ],
)
def test_constructor_errors_name_the_problem(kwargs, match):
    policy = "RFFPolicy" if "n_features" in kwargs.get("policy_kwargs", {}) else "LinearPolicy"
    with pytest.raises(ValueError, match=match):
        NPG(policy, PENDULUM, **kwargs)


def test_discrete_action_space_is_rejected_with_what_is_supported():
    with pytest.raises(ValueError, match=r"continuous \(gymnasium.spaces.Box\) action spaces"):
        NPG("LinearPolicy", "CartPole-v1")


def test_unknown_policy_name_is_rejected():
    with pytest.raises(ValueError, match="Policy"):
        NPG("CnnPolicy", PENDULUM)


@pytest.mark.parametrize("steps", [float("inf"), float("nan"), -5, 0, "100", 2.5])
def test_learn_refuses_a_step_count_that_is_not_a_positive_integer(steps):
    model = NPG("LinearPolicy", PENDULUM, n_steps=100)
    with pytest.raises(ValueError, match="total_timesteps must be a positive integer"):
        model.learn(steps)
    model.learn(100.0)  # an integral float, as YAML's 1e6 gives
    assert model.num_timesteps == 100


@pytest.mark.parametrize(("kwargs", "match"), [({"seed": 1.5}, "seed must be an integer"), ({"seed": "0"}, "seed")])
def test_a_non_integer_seed_is_refused(kwargs, match):
    with pytest.raises(ValueError, match=match):
        NPG("LinearPolicy", PENDULUM, **kwargs)


def test_a_policy_that_is_neither_a_name_nor_a_class_is_refused():
    with pytest.raises(ValueError, match="policy must be one of"):
        NPG(42, PENDULUM)


@pytest.mark.parametrize("bad", [dict, "RolloutBuffer", RolloutBuffer(8, gym.spaces.Box(-1, 1), gym.spaces.Box(-1, 1))])
def test_a_rollout_buffer_class_that_is_not_a_rollout_buffer_is_refused(bad):
    with pytest.raises(ValueError, match="rollout_buffer_class must be SB3's RolloutBuffer or a subclass"):
        NPG("LinearPolicy", PENDULUM, rollout_buffer_class=bad)


def test_an_env_is_required_unless_the_model_is_built_later():
    with pytest.raises(ValueError, match=r"NPG: env is required .*use NPG.load\(path\)"):
        NPG("LinearPolicy", None)
    assert NPG("LinearPolicy", None, _init_setup_model=False).env is None  # what SB3's load builds first


def test_a_policy_that_normalizes_itself_is_refused_in_a_vec_normalize_env_and_at_load(tmp_path):
    def normalized(**kwargs):
        return VecNormalize(make_vec_env(PENDULUM, n_envs=1, seed=0), **kwargs)

    with pytest.raises(ValueError, match=r"normalize_observations=True\) and the env is a VecNormalize with norm_obs"):
        NPG("LinearPolicy", normalized(), policy_kwargs={"normalize_observations": True})
    model = NPG("LinearPolicy", PENDULUM, n_steps=64, seed=0)  # normalizes inside its policy (the default)
    model.save(tmp_path / "model.zip")
    with pytest.raises(ValueError, match="observations would be normalized twice"):
        NPG.load(tmp_path / "model.zip", env=normalized())
    with pytest.raises(ValueError, match="observations would be normalized twice"):
        model.set_env(normalized())
    # Reward normalization alone is no second normalization of the observations.
    NPG("LinearPolicy", normalized(norm_obs=False), policy_kwargs={"normalize_observations": True})
    assert NPG.load(tmp_path / "model.zip", env=normalized(norm_obs=False)).policy.normalize_observations


def test_set_parameters_of_another_algorithms_zip_names_its_policy_and_keeps_the_parameters(tmp_path):
    from stable_baselines3 import PPO

    PPO("MlpPolicy", PENDULUM, n_steps=64, batch_size=64, device="cpu").save(tmp_path / "ppo.zip")
    model = NPG("LinearPolicy", PENDULUM, n_steps=64, seed=0)
    before = parameters_to_vector(model.policy.parameters()).clone()
    with pytest.raises(
        ValueError, match=r"was saved with the policy stable_baselines3.common.policies.ActorCriticPolicy"
    ):
        model.set_parameters(str(tmp_path / "ppo.zip"))
    assert th.equal(parameters_to_vector(model.policy.parameters()), before)


@pytest.mark.parametrize("policy", ["LinearPolicy", "MlpPolicy"])
def test_predict_refuses_a_nan_or_infinite_observation_naming_its_entries(policy):
    model = NPG(policy, PENDULUM, n_steps=64, seed=0)
    with pytest.raises(ValueError, match=rf"{policy}.predict: the observation has NaN at entries \[0, 2\]"):
        model.predict(np.array([np.nan, 0.0, np.nan], dtype=np.float32))
    with pytest.raises(ValueError, match=r"the observation has inf at entries \[1\]"):  # refused, as NaN, not clipped
        model.predict(np.array([0.0, -np.inf, 0.0], dtype=np.float32), deterministic=True)
    with pytest.raises(ValueError, match=r"NaN at entries \[\(1, 0\)\]"):  # a batch: (row, entry)
        model.predict(np.array([[0.0, 0.0, 0.0], [np.nan, 0.0, 0.0]], dtype=np.float32))
