"""
Tests of sb3_npg.sampling and NPG(n_workers=...): reproducibility, the statistics one process gives on the same
transitions, callbacks, save/load, the Ray path on a local head, and faults (a killed, exiting, hung or raising
worker).
"""

import os
import re
import signal
import socket

import gymnasium as gym
import numpy as np
import pytest
import sampling_helpers
import torch as th
from sampling_helpers import assert_same_parameters, parameters
from stable_baselines3.common.callbacks import (
    BaseCallback,
    CheckpointCallback,
    EvalCallback,
    StopTrainingOnRewardThreshold,
)
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

import sb3_npg.sampling.collector
from sb3_npg import NPG, rollout
from sb3_npg.sampling import SampleRequest, SamplingError, SegmentWorker, env_recipes, worker_setups

PENDULUM = "Pendulum-v1"


def pendulum_model(n_workers: int, seed: int = 0, **kwargs) -> NPG:
    env = VecNormalize(make_vec_env(PENDULUM, n_envs=4, seed=seed), norm_reward=True)
    policy_kwargs = {"n_features": 16}
    return NPG("RFFPolicy", env, n_steps=100, seed=seed, n_workers=n_workers, policy_kwargs=policy_kwargs, **kwargs)


def trained(n_workers: int, seed: int = 0, **kwargs) -> tuple[dict[str, th.Tensor], np.ndarray, NPG]:
    model = pendulum_model(n_workers, seed, **kwargs)
    model.learn(1200)
    vec_normalize = model.get_vec_normalize_env()
    assert vec_normalize is not None
    statistics = np.concatenate([vec_normalize.obs_rms.mean, vec_normalize.obs_rms.var, [vec_normalize.ret_rms.var]])
    return parameters(model), statistics, model


@pytest.mark.slow
def test_same_seed_and_worker_count_give_the_same_parameters():
    first, first_statistics, model = trained(n_workers=2)
    second, second_statistics, _ = trained(n_workers=2)
    assert_same_parameters(first, second)
    np.testing.assert_array_equal(first_statistics, second_statistics)
    assert model.num_timesteps == 1200 and model.n_episodes == 4  # one 200-step episode per env copy
    assert model._workers.sampler is None  # learn stopped its workers
    other, _, _ = trained(n_workers=2, seed=1)
    assert not th.equal(first["actor.action_net.weight"], other["actor.action_net.weight"])


def test_the_default_never_starts_a_sampler(monkeypatch):
    def refuse(*args, **kwargs):
        raise AssertionError("the default path started a sampler")

    monkeypatch.setattr(sb3_npg.sampling.collector, "make_sampler", refuse)
    model = NPG("LinearPolicy", PENDULUM, n_steps=100, seed=0)
    model.learn(200)
    assert not model.parallel_sampling and model._workers.sampler is None


def clock_model(n_workers: int) -> NPG:
    env = VecNormalize(make_vec_env("SamplingClock-v0", n_envs=4, seed=7), norm_obs=True, norm_reward=True)
    policy_kwargs = {"value_function": "quadratic"}
    model = NPG("LinearPolicy", env, n_steps=60, seed=0, n_workers=n_workers, policy_kwargs=policy_kwargs)
    with th.no_grad():
        model.policy.value_net.bias.fill_(2.0)  # V(s) = 2 whatever the observation's normalization
    return model


@pytest.mark.slow
def test_workers_give_the_statistics_of_one_process_on_the_same_transitions():
    models = {}
    for n_workers in (1, 2):
        model = clock_model(n_workers)
        model._setup_learn(model.n_steps * model.n_envs, callback=None)
        assert model.collect_rollouts(model.env, model._init_callback(None), model.rollout_buffer, model.n_steps)
        model.close_sampler()
        models[n_workers] = model
    one, two = models[1], models[2]
    assert one.num_timesteps == two.num_timesteps == 240
    assert one.n_episodes == two.n_episodes > 0
    assert [(e["r"], e["l"]) for e in one.ep_info_buffer] == [(e["r"], e["l"]) for e in two.ep_info_buffer]
    one_norm, two_norm = one.get_vec_normalize_env(), two.get_vec_normalize_env()
    assert one_norm.obs_rms.count == two_norm.obs_rms.count == pytest.approx(240 + 4)  # the resets' too
    np.testing.assert_allclose(one_norm.obs_rms.mean, two_norm.obs_rms.mean, rtol=1e-12)
    np.testing.assert_allclose(one_norm.obs_rms.var, two_norm.obs_rms.var, rtol=1e-12)
    np.testing.assert_array_equal(one_norm.ret_rms.var, two_norm.ret_rms.var)  # replayed step by step
    for name in ("rewards", "episode_starts", "values", "returns", "advantages"):
        np.testing.assert_allclose(getattr(one.rollout_buffer, name), getattr(two.rollout_buffer, name), rtol=1e-6)
    # the timeouts (episodes of 12 steps cut at 10) are bootstrapped with V = 2, as in one process
    truncated = [e for e in one.ep_info_buffer if e["l"] == sampling_helpers.TIME_LIMIT]
    assert truncated
    # the workers' episodes are in the training env's Monitors (files and episode lists)
    for index in range(4):
        rewards = [model.env.unwrapped.envs[index].get_episode_rewards() for model in (one, two)]
        np.testing.assert_allclose(*rewards, rtol=1e-6)  # the episode info's return is rounded to 6 digits


class CountSteps(BaseCallback):
    def __init__(self) -> None:
        super().__init__()
        self.steps, self.rollouts, self.episodes = 0, 0, 0

    def _on_step(self) -> bool:
        self.steps += 1
        self.episodes += int(np.sum(self.locals["dones"]))
        return True

    def _on_rollout_end(self) -> None:
        self.rollouts += 1


@pytest.mark.slow
def test_callbacks_count_env_steps(tmp_path):
    model = pendulum_model(n_workers=2)
    counter = CountSteps()
    stop = StopTrainingOnRewardThreshold(reward_threshold=-1e9)  # stops at the first evaluation
    eval_env = VecNormalize(make_vec_env(PENDULUM, n_envs=1, seed=5), training=False, norm_reward=False)
    evaluation = EvalCallback(
        eval_env, eval_freq=150, n_eval_episodes=1, callback_on_new_best=stop, log_path=str(tmp_path / "eval")
    )
    checkpoints = CheckpointCallback(save_freq=100, save_path=str(tmp_path), save_vecnormalize=True)
    model.learn(10_000, callback=[counter, checkpoints, evaluation], progress_bar=True)
    assert model.num_timesteps == 150 * 4  # stopped at the first evaluation (step 150 of 4 envs)
    assert counter.steps == 150 and counter.rollouts == 1
    assert counter.episodes == 0 and evaluation.evaluations_timesteps == [600]
    assert sorted(path.name for path in tmp_path.glob("rl_model_[0-9]*_steps.zip")) == ["rl_model_400_steps.zip"]
    assert (tmp_path / "rl_model_vecnormalize_400_steps.pkl").is_file()


@pytest.mark.slow
def test_save_and_load_keep_the_worker_count_without_starting_workers(tmp_path):
    model = pendulum_model(n_workers=2, sampler_kwargs={"timeout": 120})
    model.learn(400)
    model.save(tmp_path / "model.zip")
    loaded = NPG.load(tmp_path / "model.zip")
    assert loaded.n_workers == 2 and loaded.sampler_kwargs == {"timeout": 120} and loaded._workers.sampler is None
    assert loaded.n_sampler_starts == 1  # the continuation's workers draw new seeds
    loaded.set_env(model.get_env())
    loaded.learn(400, reset_num_timesteps=False)
    assert loaded.num_timesteps == 800


# -- the Ray path on a local head --------------------------------------------------------------------------------


@pytest.mark.slow
def test_ray_workers_give_the_parameters_of_local_workers(ray_head, monkeypatch):
    import ray

    address, env = ray_head
    monkeypatch.setenv("RAY_AUTH_TOKEN", env["RAY_AUTH_TOKEN"])
    local, local_statistics, _ = trained(n_workers=2)
    try:
        remote, remote_statistics, model = trained(n_workers=2, sampler_kwargs={"ray_address": address})
        assert not ray.is_initialized()  # the sampler connected, and disconnected at the end of learn
        one_actor, _, _ = trained(n_workers=1, sampler_kwargs={"ray_address": address})
    finally:
        if ray.is_initialized():
            ray.shutdown()
    assert_same_parameters(local, remote)
    np.testing.assert_array_equal(local_statistics, remote_statistics)
    assert model.num_timesteps == 1200
    assert not th.equal(one_actor["actor.action_net.weight"], local["actor.action_net.weight"])


@pytest.mark.slow
def test_a_killed_ray_worker_stops_the_training_with_an_error(ray_head, monkeypatch):
    import ray

    address, env = ray_head
    monkeypatch.setenv("RAY_AUTH_TOKEN", env["RAY_AUTH_TOKEN"])
    model = pendulum_model(n_workers=2, sampler_kwargs={"ray_address": address, "timeout": 120})
    model._setup_learn(400, callback=None)
    try:
        sampler = model.start_sampler()
        victim = sampler.actors[1]
        ray.kill(victim, no_restart=True)
        # The kill is asynchronous: wait until a call to the actor reports its death, so that the batch below is
        # sampled by a dead actor for certain.
        for _ in range(600):
            try:
                ray.get(victim.ready.remote(), timeout=60)
            except ray.exceptions.RayActorError:
                break
        else:
            pytest.fail("the killed Ray actor kept answering")
        with pytest.raises(SamplingError, match=r"Ray sampling worker 1 died during its batch; the batch is discarded"):
            model.learn(400, reset_num_timesteps=False)
        assert model._workers.sampler is None and not ray.is_initialized()  # the other actor stopped, Ray disconnected
        assert model.num_timesteps == 0 and model.rollout_buffer.pos == 0
    finally:
        if ray.is_initialized():
            ray.shutdown()


# -- faults ------------------------------------------------------------------------------------------------------


def fault_model(**env_kwargs) -> NPG:
    env = make_vec_env("SamplingFault-v0", n_envs=2, seed=0, env_kwargs=env_kwargs)
    return NPG("LinearPolicy", env, n_steps=50, seed=0, n_workers=2, sampler_kwargs={"timeout": 60})


@pytest.mark.slow
def test_a_killed_worker_stops_the_training_with_an_error():
    model = fault_model()
    model._setup_learn(100, callback=None)
    sampler = model.start_sampler()
    victim = sampler.processes[1]
    os.kill(victim.pid, signal.SIGKILL)
    victim.join()
    with pytest.raises(SamplingError, match=rf"worker 1 \(pid {victim.pid}\) died .* exit code -9"):
        model.learn(100, reset_num_timesteps=False)
    assert model._workers.sampler is None and not any(process.is_alive() for process in sampler.processes)


@pytest.mark.slow
def test_a_worker_that_exits_during_a_batch_is_an_error_not_a_partial_batch():
    model = fault_model(exit_at=30)
    with pytest.raises(SamplingError, match=r"worker \d \(pid \d+\) died .* exit code 3; the batch is discarded"):
        model.learn(1000)
    assert model.num_timesteps == 0 and model.rollout_buffer.pos == 0


@pytest.mark.slow
def test_a_hung_worker_is_an_error_after_the_timeout():
    model = fault_model(hang_at=30)
    model.sampler_kwargs = {"timeout": 5}
    with pytest.raises(SamplingError, match=r"worker\(s\) 0, 1 sent no batch within 5 s \(hung\?\)"):
        model.learn(1000)


@pytest.mark.slow
def test_an_exception_in_a_worker_is_reported_with_its_traceback():
    with pytest.raises(SamplingError, match=r"(?s)worker \d raised during its batch.*ValueError: FaultEnv"):
        fault_model(raise_at=10).learn(1000)


# -- what workers can rebuild, and argument checks ----------------------------------------------------------------


def test_recipes_rebuild_the_wrappers_in_order():
    env = make_vec_env(PENDULUM, n_envs=2, wrapper_class=gym.wrappers.ClipAction, monitor_kwargs={"info_keywords": ()})
    rebuilt = env_recipes(env)[1].make()
    assert isinstance(rebuilt, gym.wrappers.ClipAction) and isinstance(rebuilt.env, Monitor)
    assert rebuilt.spec.id == PENDULUM


class Unrecorded(gym.Wrapper):
    pass


@pytest.mark.parametrize(
    ("make_env", "match"),
    [
        (lambda: DummyVecEnv([lambda: Monitor(sampling_helpers.ClockEnv())] * 2), "has no gymnasium spec"),
        (lambda: make_vec_env(PENDULUM, n_envs=2, wrapper_class=Unrecorded), "wrapped in Unrecorded"),
        (lambda: make_vec_env(PENDULUM, n_envs=1), "at least as many env copies, got n_envs=1"),
    ],
)
def test_envs_workers_cannot_use_are_refused_at_construction(make_env, match):
    with pytest.raises(ValueError, match=match):
        NPG("LinearPolicy", make_env(), n_workers=2)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"n_workers": 0}, "n_workers must be an integer >= 1"),
        ({"n_workers": True}, "n_workers must be an integer >= 1"),
        ({"sampler_kwargs": {"adress": "auto"}}, "sampler_kwargs must be"),
        ({"sampler_kwargs": {"timeout": 0}}, "sampler_kwargs must be"),
    ],
)
def test_bad_sampler_arguments_are_refused(kwargs, match):
    with pytest.raises(ValueError, match=match):
        NPG("LinearPolicy", make_vec_env(PENDULUM, n_envs=2), **kwargs)


@pytest.mark.slow
def test_mlp_policies_sample_in_workers_reproducibly():
    def train() -> dict[str, th.Tensor]:
        model = NPG("MlpPolicy", make_vec_env(PENDULUM, n_envs=2, seed=0), n_steps=64, n_workers=2, seed=0)
        model.learn(256)
        return parameters(model)

    assert_same_parameters(train(), train())


@pytest.mark.slow
def test_workers_give_the_policy_statistics_of_one_process_on_the_same_transitions():
    models = {}
    for n_workers in (1, 2):
        env = make_vec_env("SamplingClock-v0", n_envs=4, seed=0)
        model = NPG("LinearPolicy", env, n_steps=60, seed=0, n_workers=n_workers)
        assert model.policy.observation_normalizer is not None  # the default without VecNormalize
        model.learn(480)
        models[n_workers] = model.policy.observation_normalizer
    one, two = models[1], models[2]
    assert float(one.count) == float(two.count) == pytest.approx(480 + 1e-4)
    th.testing.assert_close(one.mean, two.mean, rtol=1e-12, atol=0)
    th.testing.assert_close(one.var, two.var, rtol=1e-12, atol=0)


def test_worker_seeds_follow_sb3s_env_seeding_then_the_start_count():
    recipes = env_recipes(make_vec_env(PENDULUM, n_envs=5))
    setups = worker_setups(recipes, 2, seed=10, start=0)
    assert [len(setup.recipes) for setup in setups] == [3, 2]
    assert [setup.env_seed for setup in setups] == [10, 13]  # copy i starts with seed + i, as VecEnv.seed gives
    later = worker_setups(recipes, 2, seed=10, start=1)
    assert later[0].env_seed not in (10, 13) and later[0].env_seed == worker_setups(recipes, 2, 10, 1)[0].env_seed
    assert [setup.env_seed for setup in worker_setups(recipes, 2, seed=None, start=0)] == [None, None]


def acts_with_the_mean(model: NPG) -> None:
    """Check that the training process's batch and a worker's segment (what each process or Ray actor runs) were
    sampled with the mean action, no exploration noise."""
    _, callback = model._setup_learn(100)
    assert model.collect_rollouts(model.env, callback, model.rollout_buffer, 50)
    buffer = model.rollout_buffer
    observations = th.as_tensor(buffer.observations.reshape(100, -1))
    mean = model.policy.get_distribution(observations).distribution.mean.detach().numpy()
    np.testing.assert_allclose(buffer.actions.reshape(100, -1), mean, rtol=1e-5, atol=1e-6)

    worker = SegmentWorker(env_recipes(model.env), env_seed=0, noise_seed=np.random.SeedSequence(0))
    mean_action = model.policy.numpy_mean_action()
    segment = worker.sample(SampleRequest(mean_action=mean_action, std=np.ones(1), normalizer=None, n_steps=20))
    acted_on = segment.observations[:-1].astype(np.float32).reshape(40, -1)
    np.testing.assert_allclose(segment.actions.reshape(40, -1), mean_action(acted_on), rtol=1e-5, atol=1e-6)
    worker.close()


def test_a_changed_rollout_loop_samples_the_training_processs_batch_and_every_workers(monkeypatch):
    """
    CONTRIBUTING's "how a batch is sampled": ``rollout_segment`` is the one loop and ``draw_noise`` the one place
    the exploration noise is drawn. Changed (here: no exploration noise), either samples both the training process's
    batch and a worker's segment.
    """
    original_loop, original_noise, calls = rollout.rollout_segment, rollout.draw_noise, []

    def noiseless_loop(env, first_observations, mean_action, std, n_steps, *args, **kwargs):
        calls.append(("loop", n_steps, std.shape))
        return original_loop(env, first_observations, mean_action, np.zeros_like(std), n_steps, *args, **kwargs)

    def noiseless_draw(n_steps, n_envs, std, generator=None):
        calls.append(("noise", (n_steps, n_envs, *std.shape), generator is None))
        return np.zeros_like(original_noise(n_steps, n_envs, std, generator))

    for name, changed in (("rollout_segment", noiseless_loop), ("draw_noise", noiseless_draw)):
        with monkeypatch.context() as patch:
            patch.setattr(rollout, name, changed)
            acts_with_the_mean(NPG("LinearPolicy", make_vec_env(PENDULUM, n_envs=2, seed=0), n_steps=50, seed=0))
    # The training process draws from PyTorch's global generator, a worker from its own.
    assert calls == [("loop", 50, (1,)), ("loop", 20, (1,)), ("noise", (50, 2, 1), True), ("noise", (20, 2, 1), False)]


def test_the_noise_is_drawn_from_pytorchs_generator_in_the_training_process_and_a_workers_own_in_each_worker():
    std = np.full(2, 0.5, dtype=np.float32)
    th.manual_seed(3)
    expected = th.randn(4, 3, 2).numpy() * std
    th.manual_seed(3)
    np.testing.assert_array_equal(rollout.draw_noise(4, 3, std), expected)
    recipes = env_recipes(make_vec_env(PENDULUM, n_envs=1))
    workers = [SegmentWorker(recipes, 0, np.random.SeedSequence(entropy)) for entropy in (5, 5, 6)]
    draws = [rollout.draw_noise(4, 3, std, worker.generator) for worker in workers]
    for worker in workers:
        worker.close()
    np.testing.assert_array_equal(draws[0], draws[1])
    assert not np.array_equal(draws[0], draws[2]) and not np.array_equal(draws[0], expected)


def test_a_ray_address_where_no_cluster_listens_is_named_instead_of_ray_tokens():
    # A bound socket that does not listen: connections to it are refused at once.
    with socket.socket() as closed:
        closed.bind(("127.0.0.1", 0))
        address = f"127.0.0.1:{closed.getsockname()[1]}"
        model = NPG("LinearPolicy", "Pendulum-v1", n_steps=8, seed=0, sampler_kwargs={"ray_address": address})
        with pytest.raises(SamplingError, match=rf"No Ray cluster answers at {re.escape(address)} \(nothing accepts"):
            model.learn(8)
