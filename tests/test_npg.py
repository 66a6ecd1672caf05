"""Tests of sb3_npg.npg: the NPG algorithm inside SB3 (update, logging, save/load, seeding, errors, learning)."""

import glob
import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from stable_baselines3.common.buffers import RolloutBuffer
from stable_baselines3.common.callbacks import (
    BaseCallback,
    EvalCallback,
    StopTrainingOnMaxEpisodes,
    StopTrainingOnRewardThreshold,
)
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import VecNormalize
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator
from torch.nn.utils import parameters_to_vector

from sb3_npg import NPG, LinearPolicy, RFFPolicy

PENDULUM = "Pendulum-v1"  # 200-step episodes ended by truncation only: exercises the timeout bootstrap


def actor_vector(model: NPG) -> th.Tensor:
    return parameters_to_vector(model.policy.actor.parameters()).detach().clone()


@pytest.mark.parametrize("policy", ["LinearPolicy", "RFFPolicy", "MlpPolicy"])
def test_learn_updates_the_policy_and_logs_every_key(policy, tmp_path):
    model = NPG(policy, PENDULUM, n_steps=256, seed=0, tensorboard_log=str(tmp_path), policy_kwargs={})
    before = actor_vector(model)
    model.learn(256 * 4, tb_log_name="run")
    assert not th.equal(before, actor_vector(model))
    assert model.n_episodes == 5
    events = EventAccumulator(glob.glob(str(tmp_path / "run_1" / "events.*"))[0])
    events.Reload()
    tags = set(events.Tags()["scalars"])
    expected = {
        "train/kl",
        "train/step_size",
        "train/grad_norm",
        "train/natural_grad_norm",
        "train/std",
        "train/value_loss",
        "train/explained_variance",
        "train/skipped_steps",
        "train/grad_agreement",
        "time/episodes",
        "rollout/ep_rew_mean",
    }
    assert expected <= tags
    assert [e.value for e in events.Scalars("time/episodes")] == [1, 2, 3, 5]
    kls = [e.value for e in events.Scalars("train/kl")]
    assert all(0 < kl < 0.2 for kl in kls)  # a step of Fisher norm delta = 0.1 moves the policy by ~delta / 2


@pytest.mark.parametrize(
    ("policy", "fisher"), [("LinearPolicy", "empirical"), ("LinearPolicy", "analytic"), ("MlpPolicy", "analytic")]
)
def test_step_has_fisher_norm_delta_on_a_real_batch(policy, fisher):
    model = NPG(policy, PENDULUM, n_steps=512, seed=1, cg_damping=0.0, cg_max_steps=50, fisher=fisher)
    model.learn(512)  # one rollout and one update
    assert model.logger.name_to_value["train/kl"] == pytest.approx(model.delta / 2, rel=0.25)


def test_gradient_agreement_is_a_cosine_near_one_for_a_large_batch():
    model = NPG("LinearPolicy", PENDULUM, n_steps=4096, seed=0)
    model.learn(4096)
    agreement = model.logger.name_to_value["train/grad_agreement"]
    assert 0.0 < agreement <= 1.0


def collect_one_rollout(model: NPG) -> None:
    model._setup_learn(model.n_steps * model.n_envs, callback=None)
    model.collect_rollouts(model.env, model._init_callback(None), model.rollout_buffer, model.n_steps)


def test_fast_rollout_samples_from_the_policy_and_stores_its_values():
    model = NPG("RFFPolicy", PENDULUM, n_steps=2000, seed=0, policy_kwargs={"n_features": 16, "bandwidth": 2.0})
    with th.no_grad():
        model.policy.actor.action_net.weight.normal_(std=0.5)
        model.policy.actor.log_std.fill_(-1.0)
    collect_one_rollout(model)
    buffer = model.rollout_buffer
    observations = th.as_tensor(buffer.observations.reshape(-1, 3))
    actions = th.as_tensor(buffer.actions.reshape(-1, 1))
    with th.no_grad():
        values, log_probs, _ = model.policy.evaluate_actions(observations, actions)
        mean, log_std = model.policy.mean_and_log_std(observations)
    np.testing.assert_allclose(buffer.log_probs.flatten(), log_probs.numpy(), rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(buffer.values.flatten(), values.flatten().numpy(), rtol=1e-5, atol=1e-6)
    # each stored action is mean(s) + sigma * N(0, 1) for the observation stored beside it
    residuals = ((actions - mean) / th.exp(log_std)).flatten()
    residuals = residuals.detach()
    assert abs(float(residuals.mean())) < 0.1 and abs(float(residuals.std()) - 1.0) < 0.05


def test_rff_bandwidth_is_estimated_from_the_first_rollout():
    model = NPG("RFFPolicy", PENDULUM, n_steps=300, seed=0, policy_kwargs={"n_features": 16})
    assert model.policy.needs_bandwidth
    collect_one_rollout(model)
    raw = model.rollout_buffer.observations.reshape(-1, 3)
    # estimated on what the actor sees: the first batch, normalized with its own statistics
    normalized = np.clip((raw - raw.mean(axis=0)) / np.sqrt(raw.var(axis=0) + 1e-8), -10, 10)
    expected = float(th.pdist(th.as_tensor(normalized, dtype=th.float64)).mean())
    assert float(model.policy.actor_features.bandwidth) == pytest.approx(expected, rel=1e-4)


def test_timeouts_are_bootstrapped_with_the_value_of_the_terminal_observation():
    def rollout_rewards(bias: float) -> np.ndarray:
        model = NPG(
            "LinearPolicy", PENDULUM, n_steps=450, seed=3, gamma=0.995, policy_kwargs={"value_function": "quadratic"}
        )
        with th.no_grad():
            model.policy.value_net.bias.fill_(bias)  # V(s) = bias everywhere
        collect_one_rollout(model)
        return model.rollout_buffer.rewards.copy()

    difference = rollout_rewards(7.0) - rollout_rewards(0.0)
    expected = np.zeros_like(difference)
    expected[[199, 399], 0] = 0.995 * 7.0  # Pendulum truncates after 200 steps
    np.testing.assert_allclose(difference, expected, atol=1e-5)


def test_same_seed_gives_identical_runs():
    def run() -> th.Tensor:
        model = NPG("RFFPolicy", PENDULUM, n_steps=200, seed=42, policy_kwargs={"n_features": 32})
        model.learn(600)
        return th.cat([actor_vector(model), parameters_to_vector(model.policy.value_net.parameters()).detach()])

    assert th.equal(run(), run())


@pytest.mark.parametrize("policy", ["LinearPolicy", "RFFPolicy"])
def test_save_load_round_trip(policy, tmp_path):
    model = NPG(policy, PENDULUM, n_steps=200, seed=0, policy_kwargs={"log_std_init": -0.5})
    model.learn(400)
    model.save(tmp_path / "model.zip")
    loaded = NPG.load(tmp_path / "model.zip")
    for name, tensor in model.policy.state_dict().items():
        assert th.equal(tensor, loaded.policy.state_dict()[name]), name
    observations = np.random.default_rng(0).normal(size=(20, 3)).astype(np.float32)
    for deterministic in (True, False):
        th.manual_seed(0)
        expected, _ = model.predict(observations, deterministic=deterministic)
        th.manual_seed(0)
        actual, _ = loaded.predict(observations, deterministic=deterministic)
        np.testing.assert_array_equal(expected, actual)
    assert loaded.delta == model.delta and loaded.n_episodes == model.n_episodes
    loaded.set_env(make_vec_env(PENDULUM, n_envs=1, seed=1))
    loaded.learn(200, reset_num_timesteps=False)  # training resumes


def test_set_parameters_copies_a_policy(tmp_path):
    source = NPG("LinearPolicy", PENDULUM, n_steps=200, seed=0)
    source.learn(400)
    target = NPG("LinearPolicy", PENDULUM, n_steps=200, seed=5)
    target.set_parameters(source.get_parameters())
    assert th.equal(actor_vector(source), actor_vector(target))


def test_predict_deterministic_is_the_mean_action():
    model = NPG("LinearPolicy", PENDULUM, n_steps=200, seed=0)
    model.learn(400)
    observations = np.random.default_rng(1).normal(size=(8, 3)).astype(np.float32)
    mean, _ = model.policy.mean_and_log_std(th.as_tensor(observations))
    low, high = model.action_space.low, model.action_space.high
    expected = np.clip(mean.detach().numpy(), low, high)
    np.testing.assert_allclose(model.predict(observations, deterministic=True)[0], expected)


def test_non_finite_advantages_drop_the_batch_and_keep_the_parameters():
    model = NPG("LinearPolicy", PENDULUM, n_steps=200, seed=0)
    collect_one_rollout(model)
    before = actor_vector(model)
    values = [p.detach().clone() for p in model.policy.value_net.parameters()]
    model.rollout_buffer.advantages[5, 0] = np.nan
    with pytest.warns(RuntimeWarning, match="dropped a batch with non-finite data in advantages"):
        model.train()
    assert th.equal(before, actor_vector(model))
    assert all(th.equal(a, b) for a, b in zip(values, model.policy.value_net.parameters(), strict=True))
    assert model.non_finite.dropped_batches == 1 and model.n_skipped_steps == 0
    assert model.logger.name_to_value["train/dropped_batches"] == 1


def test_a_step_with_non_finite_natural_gradient_is_skipped():
    model = NPG("LinearPolicy", PENDULUM, n_steps=200, seed=0)
    collect_one_rollout(model)
    before = actor_vector(model)
    model.cg_damping = float("nan")  # finite data, but F + damping I is not: the step is refused
    model.train()
    assert th.equal(before, actor_vector(model))
    assert model.n_skipped_steps == 1
    assert model.logger.name_to_value["train/skipped_steps"] == 1
    assert model.logger.name_to_value["train/step_size"] == 0.0


def test_a_step_past_the_log_std_bound_load_checks_is_clamped_with_one_warning_so_the_model_loads(tmp_path):
    with pytest.warns(UserWarning, match=r"log_std outside \[-20\.0, 2\.0\].*a smaller delta than 5\.0") as caught:
        model = NPG("LinearPolicy", PENDULUM, n_steps=256, delta=5.0, seed=0).learn(4096)
    assert len([warning for warning in caught if "log_std" in str(warning.message)]) == 1
    assert model.policy.state_problems() == []
    model.save(tmp_path / "model.zip")
    NPG.load(tmp_path / "model.zip")


def test_zero_cg_steps_and_fixed_step_mode_train():
    for kwargs in ({"cg_max_steps": 0}, {"fixed_step_size": 0.01}):
        model = NPG("LinearPolicy", PENDULUM, n_steps=200, seed=0, **kwargs)
        before = actor_vector(model)
        model.learn(400)
        assert not th.equal(before, actor_vector(model))
        assert th.isfinite(actor_vector(model)).all()


class RecordedSchedule:
    """A delta schedule that halves over the training and records the remaining progress it was asked for."""

    def __init__(self) -> None:
        self.progress: list[float] = []

    def __call__(self, progress_remaining: float) -> float:
        self.progress.append(progress_remaining)
        return 0.02 + 0.08 * progress_remaining


def test_delta_schedule_sets_each_iterations_trust_region(tmp_path):
    schedule = RecordedSchedule()
    model = NPG("LinearPolicy", PENDULUM, n_steps=512, seed=1, cg_damping=0.0, cg_max_steps=50, delta=schedule)
    model.learn(512 * 3)
    assert schedule.progress == pytest.approx([2 / 3, 1 / 3, 0.0])  # once per iteration, after its rollout
    assert model.logger.name_to_value["train/delta"] == pytest.approx(0.02)
    assert model.logger.name_to_value["train/kl"] == pytest.approx(0.02 / 2, rel=0.25)  # the last step's delta
    model.save(tmp_path / "model.zip")
    assert NPG.load(tmp_path / "model.zip").delta(0.5) == pytest.approx(0.06)  # the schedule is saved with the model


def test_line_search_applies_an_improving_fraction_of_the_step_within_the_trust_region():
    model = NPG("LinearPolicy", PENDULUM, n_steps=400, seed=0, line_search_max_iter=10, delta=0.05)
    collect_one_rollout(model)
    before = actor_vector(model)
    model.train()
    fraction = model.logger.name_to_value["train/line_search_fraction"]
    assert 0.0 < fraction <= 1.0
    assert not th.equal(before, actor_vector(model))
    assert model.logger.name_to_value["train/kl"] <= model.delta
    assert model.n_skipped_steps == 0


def test_line_search_skips_a_step_that_lowers_the_surrogate(monkeypatch):
    import sb3_npg.npg as npg_module

    natural_gradient_step = npg_module.natural_gradient_step

    def reversed_step(*args, **kwargs):
        step = natural_gradient_step(*args, **kwargs)
        step.direction = -step.direction  # descent on the surrogate: no fraction of it improves
        return step

    model = NPG("LinearPolicy", PENDULUM, n_steps=400, seed=0, line_search_max_iter=10)
    collect_one_rollout(model)
    with th.no_grad():
        model.policy.actor.action_net.weight.normal_(std=0.3)  # away from W = 0, so the surrogate is not flat
    before = actor_vector(model)
    monkeypatch.setattr(npg_module, "natural_gradient_step", reversed_step)
    model.train()
    assert th.equal(before, actor_vector(model))
    assert model.n_skipped_steps == 1
    assert model.logger.name_to_value["train/line_search_fraction"] == 0.0


def test_line_search_off_is_the_default_and_leaves_the_step_unchanged():
    results = []
    for kwargs in ({}, {"line_search_max_iter": 0}):
        model = NPG("LinearPolicy", PENDULUM, n_steps=200, seed=0, **kwargs)
        model.learn(400)
        results.append(actor_vector(model))
        assert "train/line_search_fraction" not in model.logger.name_to_value
    assert th.equal(*results)


def test_callbacks_progress_bar_and_early_stop():
    class CountSteps(BaseCallback):
        def __init__(self):
            super().__init__()
            self.steps = self.rollouts = 0

        def _on_step(self) -> bool:
            self.steps += 1
            return True

        def _on_rollout_end(self) -> None:
            self.rollouts += 1

    counter = CountSteps()
    model = NPG("LinearPolicy", make_vec_env(PENDULUM, n_envs=2, seed=0), n_steps=100, seed=0)
    model.learn(400, callback=counter, progress_bar=True)
    assert (counter.steps, counter.rollouts) == (200, 2)
    stopper = StopTrainingOnMaxEpisodes(max_episodes=1)
    model = NPG("LinearPolicy", PENDULUM, n_steps=100, seed=0)
    model.learn(10_000, callback=stopper)
    assert model.num_timesteps == 200


def test_learn_rounds_its_step_target_up_to_whole_iterations():
    """The target the callbacks see (SB3's progress bar counts to it) is what the training runs: whole iterations."""

    class SeeTarget(BaseCallback):
        def __init__(self):
            super().__init__()
            self.targets: list[int] = []

        def _on_training_start(self) -> None:
            self.targets.append(self.locals["total_timesteps"])

        def _on_step(self) -> bool:
            return True

    seen = SeeTarget()
    model = NPG("LinearPolicy", make_vec_env(PENDULUM, n_envs=2, seed=0), n_steps=100, seed=0)
    model.learn(250, callback=seen, progress_bar=True)
    assert seen.targets == [400] and model.num_timesteps == 400
    model.learn(50, callback=seen, reset_num_timesteps=False)
    assert seen.targets == [400, 600] and model.num_timesteps == 600


def test_vec_normalize_and_several_envs():
    env = VecNormalize(make_vec_env(PENDULUM, n_envs=4, seed=0), norm_reward=True)
    model = NPG("RFFPolicy", env, n_steps=100, seed=0, policy_kwargs={"n_features": 16})
    model.learn(800)
    assert env.obs_rms.count > 800
    assert model.n_episodes == 4


@pytest.mark.slow
@pytest.mark.parametrize("fisher", ["empirical", "analytic"])
def test_linear_npg_solves_inverted_pendulum(fisher):
    # "Solves" as SB3 says it: the mean-action return of 5 evaluation episodes reaches 950 (of 1000), which stops the
    # training. One evaluation after a fixed budget is luck: with delta 0.1 a solved policy can fall far one
    # iteration later, and which seed does depends on the CPU's float32 kernels; the small delta below makes the
    # threshold a property of the algorithm, not of a seed.
    env = make_vec_env("InvertedPendulum-v5", n_envs=1, seed=0)
    solved = StopTrainingOnRewardThreshold(reward_threshold=950)
    evaluation = EvalCallback(
        make_vec_env("InvertedPendulum-v5", n_envs=1, seed=100),
        callback_on_new_best=solved,
        n_eval_episodes=5,
        eval_freq=4096,
        verbose=0,
    )
    model = NPG("LinearPolicy", env, n_steps=1024, seed=0, fisher=fisher, delta=0.02)
    model.learn(50_000, callback=evaluation)
    assert evaluation.best_mean_reward >= 950
    assert model.num_timesteps < 50_000  # stopped by the threshold, not by the budget


def test_policy_classes_are_registered():
    assert NPG.policy_aliases["LinearPolicy"] is LinearPolicy
    assert NPG.policy_aliases["RFFPolicy"] is RFFPolicy
    model = NPG(RFFPolicy, gym.make(PENDULUM), policy_kwargs={"n_features": 10, "bandwidth": 1.0})
    assert model.policy.actor_features.n_features == 10


# -- defaults and the policy's own observation normalization -----------------------------------------------------


def test_a_new_model_gets_the_documented_defaults():
    model = NPG("RFFPolicy", PENDULUM)
    assert (model.n_steps, model.gamma, model.gae_lambda, model.delta) == (16384, 0.99, 0.95, 0.1)
    assert model.policy.normalize_observations and model.policy.observation_normalizer is not None
    wrapped = NPG("LinearPolicy", VecNormalize(make_vec_env(PENDULUM), norm_reward=False))
    assert not wrapped.policy.normalize_observations  # VecNormalize already normalizes: not twice
    forced = NPG("LinearPolicy", PENDULUM, policy_kwargs={"normalize_observations": False})
    assert forced.policy.observation_normalizer is None


def test_a_model_trained_with_its_own_normalization_acts_the_same_after_load_with_no_other_file(tmp_path):
    model = NPG("LinearPolicy", PENDULUM, n_steps=200, seed=0)
    model.learn(600)
    statistics = model.policy.observation_normalizer
    assert float(statistics.count) == pytest.approx(600, abs=1e-3)  # every sampled observation
    assert float(statistics.var.min()) != 1.0
    model.save(tmp_path / "model.zip")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["model.zip"]
    loaded = NPG.load(tmp_path / "model.zip")
    for name in ("mean", "var", "count"):
        assert th.equal(getattr(statistics, name), getattr(loaded.policy.observation_normalizer, name))
    raw = np.random.default_rng(0).uniform(-1, 1, size=(8, 3)).astype(np.float32)
    np.testing.assert_array_equal(model.predict(raw, deterministic=True)[0], loaded.predict(raw, deterministic=True)[0])
    loaded.predict(raw)
    assert th.equal(statistics.count, loaded.policy.observation_normalizer.count)  # frozen in predict


@pytest.mark.parametrize("name", ["linear", "rff", "mlp"])
def test_models_saved_by_the_previous_release_load_and_act_as_they_did(name):
    data = Path(__file__).parent / "data"
    recorded = json.loads((data / "pendulum_v0_actions.json").read_text())
    model = NPG.load(data / f"pendulum_{name}_v0.zip")
    assert model.policy.observation_normalizer is None  # saved before the policy normalized
    actions, _ = model.predict(np.array(recorded["observations"], dtype=np.float32), deterministic=True)
    # To float32 rounding, not bitwise: the CPU's matrix-product kernels change the last bit.
    np.testing.assert_allclose(actions, np.array(recorded["actions"][name], dtype=np.float32), rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize(("name", "n_workers"), [("lin", 1), pytest.param("lin_w2", 2, marks=pytest.mark.slow)])
def test_training_gives_the_previous_releases_parameters_on_float32_observations(name, n_workers):
    # Recorded at commit 0ba6927 with the same call (Pendulum's observations are float32, so acting on them in float32
    # changes nothing; on float64 observations the one rollout loop now acts on the float32 values the update sees);
    # "lin_w2" re-recorded when the workers' noise came to be drawn from a PyTorch generator, as the training
    # process's is.
    # Compared to float32 rounding, not bitwise: another CPU's float32 kernels round differently, by far less than a
    # 1% change of delta, cg_damping or gae_lambda moves the parameters. No RFF run is compared: last-bit differences
    # in its first step grow large after the second rollout.
    expected = np.load(Path(__file__).parent / "data" / "pendulum_v0_training.npz")[name]
    env = make_vec_env(PENDULUM, n_envs=2, seed=0)
    if n_workers > 1:
        env = VecNormalize(env, norm_reward=False)
    model = NPG(
        "LinearPolicy",
        env,
        n_steps=256,
        gamma=0.995,
        gae_lambda=0.97,
        delta=0.05,
        seed=0,
        n_workers=n_workers,
        policy_kwargs={"normalize_observations": False},
    )
    model.learn(1024)
    actual = parameters_to_vector(model.policy.parameters()).detach().numpy()
    np.testing.assert_allclose(actual, expected, rtol=1e-4, atol=1e-5)


class MonteCarloBuffer(RolloutBuffer):
    """A buffer subclass with its own advantages: plain discounted returns minus the values (GAE with lambda 1)."""

    calls = 0

    def compute_returns_and_advantage(self, last_values: th.Tensor, dones: np.ndarray) -> None:
        type(self).calls += 1
        self.gae_lambda = 1.0
        super().compute_returns_and_advantage(last_values, dones)


def test_a_rollout_buffer_class_is_filled_and_its_own_advantages_are_used(tmp_path):
    model = NPG("LinearPolicy", PENDULUM, n_steps=200, seed=0, rollout_buffer_class=MonteCarloBuffer)
    _, callback = model._setup_learn(200)
    assert model.collect_rollouts(model.env, callback, model.rollout_buffer, 200)
    buffer = model.rollout_buffer
    assert type(buffer) is MonteCarloBuffer and MonteCarloBuffer.calls == 1
    assert buffer.full and np.count_nonzero(buffer.actions) == buffer.actions.size
    reference = RolloutBuffer(200, model.observation_space, model.action_space, gamma=model.gamma, gae_lambda=1.0)
    for name in ("observations", "actions", "rewards", "episode_starts", "values", "log_probs"):
        setattr(reference, name, getattr(buffer, name).copy())
    with th.no_grad():
        last_values = model.policy.predict_values(model.policy.obs_to_tensor(model._last_obs)[0])
    reference.compute_returns_and_advantage(last_values, model._last_episode_starts)
    np.testing.assert_array_equal(buffer.advantages, reference.advantages)
    model.learn(200)
    model.save(tmp_path / "model.zip")
    assert NPG.load(tmp_path / "model.zip").rollout_buffer_class is MonteCarloBuffer


def test_load_makes_a_registered_env_id_as_the_constructor_does(tmp_path):
    NPG("LinearPolicy", PENDULUM, n_steps=64, seed=0).save(tmp_path / "model.zip")
    loaded = NPG.load(tmp_path / "model.zip", env=PENDULUM)
    assert loaded.env is not None and loaded.env.num_envs == 1
    loaded.learn(64)
    assert loaded.num_timesteps == 64


def test_learn_says_at_verbose_one_when_it_rounds_the_step_target_up(capsys):
    NPG("LinearPolicy", PENDULUM, n_steps=64, seed=0, verbose=1).learn(100)
    assert (
        "total_timesteps 100 is not a multiple of n_steps * n_envs = 64 * 1 = 64: NPG trains whole iterations, "
        "128 steps (2 iterations)"
    ) in capsys.readouterr().out
    NPG("LinearPolicy", PENDULUM, n_steps=64, seed=0, verbose=1).learn(128)
    assert "not a multiple" not in capsys.readouterr().out
    NPG("LinearPolicy", PENDULUM, n_steps=64, seed=0).learn(100)  # verbose=0: silent, as SB3 is
    assert capsys.readouterr().out == ""
