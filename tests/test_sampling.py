"""
Tests of sb3_npg.sampling, sb3_npg.rollout and NPG(n_workers=...): reproducibility, the statistics one process gives
on the same transitions, callbacks, save/load, the Ray path on a local head, and faults (a killed, exiting, hung or
raising worker); the one-process loop: a DummyVecEnv stepped without its copies, observations repaired once.
"""

import copy
import os
import re
import signal
import socket

import gymnasium as gym
import numpy as np
import pytest
import sampling_helpers
import torch as th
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
from sb3_npg.rollout import SegmentVecEnv, rollout_segment
from sb3_npg.sampling import SampleRequest, SamplingError, SegmentWorker, env_recipes, worker_setups

PENDULUM = "Pendulum-v1"


def parameters(model: NPG) -> dict[str, th.Tensor]:
    return {name: tensor.clone() for name, tensor in model.policy.state_dict().items()}


def assert_same_parameters(first: dict[str, th.Tensor], second: dict[str, th.Tensor]) -> None:
    assert first.keys() == second.keys()
    for name, tensor in first.items():
        assert th.equal(tensor, second[name]), name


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


def test_the_workers_vec_env_steps_as_dummy_vec_env_does():
    dummy, segment = make_clocks(DummyVecEnv), make_clocks(SegmentVecEnv)
    np.testing.assert_array_equal(dummy.reset(), segment.reset())
    kept = []  # what a worker keeps of each step: copies of the arrays, the infos themselves
    actions = np.zeros((3, 2), dtype=np.float32)
    ends = 0
    for _ in range(30):
        expected = dummy.step(actions)
        observations, rewards, dones, infos = segment.step(actions)
        kept.append((observations.copy(), rewards.copy(), dones.copy(), infos))
        np.testing.assert_array_equal(expected[0], observations)
        np.testing.assert_array_equal(expected[1], rewards)
        np.testing.assert_array_equal(expected[2], dones)
        for expected_info, info in zip(expected[3], infos, strict=True):
            assert expected_info.keys() == info.keys()
            assert expected_info["TimeLimit.truncated"] == info["TimeLimit.truncated"]
            if "terminal_observation" in info:
                np.testing.assert_array_equal(expected_info["terminal_observation"], info["terminal_observation"])
                ends += 1
    assert ends > 3 and any(info["TimeLimit.truncated"] for step in kept for info in step[3])
    # the infos of earlier steps are not overwritten by later ones
    assert [info["clock"] for info in kept[0][3]] == [1, 1, 1]


def make_clocks(vec_env_class: type[DummyVecEnv] = DummyVecEnv, n_envs: int = 3) -> DummyVecEnv:
    clocks = [
        lambda k=k: gym.wrappers.TimeLimit(sampling_helpers.ClockEnv(k), sampling_helpers.TIME_LIMIT)
        for k in range(n_envs)
    ]
    return vec_env_class(clocks)


class SteppedDummyVecEnv(DummyVecEnv):
    """A DummyVecEnv subclass: NPG steps it as it steps itself, with DummyVecEnv's per-step copies."""


def test_a_sharing_view_steps_the_dummy_vec_env_itself():
    dummy, reference = make_clocks(), make_clocks()
    dummy.seed(3)
    reference.seed(3)
    view = SegmentVecEnv.sharing(dummy)
    np.testing.assert_array_equal(view.reset(), reference.reset())  # the seeds set on the DummyVecEnv
    actions = np.zeros((3, 2), dtype=np.float32)
    for _ in range(12):  # through episode ends
        observations, rewards, dones, _ = view.step(actions)
        expected = reference.step(actions)
        np.testing.assert_array_equal(observations, expected[0])
        np.testing.assert_array_equal(rewards, expected[1])
        np.testing.assert_array_equal(dones, expected[2])
    np.testing.assert_array_equal(dummy.step(actions)[0], reference.step(actions)[0])  # it goes on from the view's
    assert dummy.reset_infos is view.reset_infos and dummy.envs is view.envs
    with pytest.raises(TypeError, match="needs a DummyVecEnv itself, got SteppedDummyVecEnv"):
        SegmentVecEnv.sharing(make_clocks(SteppedDummyVecEnv))


class RecordLocals(BaseCallback):
    """Copies of what each on_step finds in ``locals``."""

    KEYS = ("n_steps", "actions", "new_obs", "rewards", "dones", "infos")

    def __init__(self) -> None:
        super().__init__()
        self.seen: list[dict] = []

    def _on_step(self) -> bool:
        self.seen.append({key: copy.deepcopy(self.locals[key]) for key in self.KEYS})
        return True


def assert_same_locals(first: list[dict], second: list[dict]) -> None:
    assert len(first) == len(second)
    for one, two in zip(first, second, strict=True):
        assert one["n_steps"] == two["n_steps"]
        for key in ("actions", "new_obs", "rewards", "dones"):
            assert one[key].dtype == two[key].dtype, key
            np.testing.assert_array_equal(one[key], two[key])
        for info_one, info_two in zip(one["infos"], two["infos"], strict=True):
            assert info_one.keys() == info_two.keys()
            for name, value in info_one.items():
                if name == "episode":  # its "t" is the wall time
                    assert (value["r"], value["l"]) == (info_two[name]["r"], info_two[name]["l"])
                else:
                    np.testing.assert_array_equal(value, info_two[name])


@pytest.mark.parametrize(("env_id", "n_steps"), [("SamplingClock-v0", 40), (PENDULUM, 250)])
def test_a_dummy_vec_env_is_stepped_without_its_copies_and_gives_the_same_batch_and_callback_locals(
    env_id, n_steps, monkeypatch
):
    stepped_with_copies = []
    step_wait = DummyVecEnv.step_wait

    def spied(self):
        stepped_with_copies.append(type(self))
        return step_wait(self)

    monkeypatch.setattr(DummyVecEnv, "step_wait", spied)
    runs = {}
    for vec_env_class in (DummyVecEnv, SteppedDummyVecEnv):
        env = make_vec_env(env_id, n_envs=3, seed=0, vec_env_cls=vec_env_class)
        model = NPG("LinearPolicy", env, n_steps=n_steps, seed=0)
        recorder = RecordLocals()
        model.learn(2 * 3 * n_steps, callback=recorder)
        runs[vec_env_class] = (model, recorder)
    assert set(stepped_with_copies) == {SteppedDummyVecEnv}  # the DummyVecEnv itself never made its copies
    (fast, fast_locals), (plain, plain_locals) = runs[DummyVecEnv], runs[SteppedDummyVecEnv]
    assert_same_parameters(parameters(fast), parameters(plain))
    for name in ("observations", "actions", "rewards", "episode_starts", "values", "log_probs", "advantages"):
        np.testing.assert_array_equal(getattr(fast.rollout_buffer, name), getattr(plain.rollout_buffer, name))
    assert_same_locals(fast_locals.seen, plain_locals.seen)
    assert any(np.any(seen["dones"]) for seen in fast_locals.seen)  # episode ends (and their infos) were compared
    assert [(e["r"], e["l"]) for e in fast.ep_info_buffer] == [(e["r"], e["l"]) for e in plain.ep_info_buffer]
    assert fast.n_episodes == plain.n_episodes > 0
    np.testing.assert_array_equal(fast._last_obs, fast.env.buf_obs[None])  # the view stepped the env itself


class OneInfoClock(sampling_helpers.ClockEnv):
    """The clock handing out the same info dict at every step."""

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        observation, reward, terminated, truncated, info = super().step(action)
        self.info = getattr(self, "info", {})
        self.info.update(info)
        return observation, reward, terminated, truncated, self.info


def test_the_segment_keeps_the_episode_ends_infos_of_an_env_that_hands_out_one_dict():
    def one_info_clocks(vec_env_class: type[DummyVecEnv]) -> DummyVecEnv:
        return vec_env_class([lambda: gym.wrappers.TimeLimit(OneInfoClock(), sampling_helpers.TIME_LIMIT)])

    segments = []
    for vec_env_class in (DummyVecEnv, SegmentVecEnv):  # DummyVecEnv deep-copies every step's infos
        env = one_info_clocks(vec_env_class)
        no_noise = np.zeros(2, dtype=np.float32)
        segment = rollout_segment(env, env.reset(), lambda obs: np.zeros((len(obs), 2), np.float32), no_noise, 40)
        segments.append(segment)
    expected, kept = segments
    assert [(step, index) for step, index, _ in kept.done_infos] == [(s, i) for s, i, _ in expected.done_infos]
    assert any(info["TimeLimit.truncated"] for _, _, info in expected.done_infos)
    for (_, _, info), (_, _, expected_info) in zip(kept.done_infos, expected.done_infos, strict=True):
        assert info["TimeLimit.truncated"] == expected_info["TimeLimit.truncated"]
        np.testing.assert_array_equal(info["terminal_observation"], expected_info["terminal_observation"])


class BrokenClock(sampling_helpers.ClockEnv):
    """The clock with NaN in its observations at steps 2 and 5 of every episode (episodes of 5 end on one)."""

    def _observation(self) -> np.ndarray:
        observation = super()._observation()
        if self.t in (2, 5):
            observation[1] = np.nan
        return observation


def broken_clocks(vec_env_class: type[DummyVecEnv]) -> DummyVecEnv:
    return vec_env_class(
        [lambda k=k: Monitor(gym.wrappers.TimeLimit(BrokenClock(k), sampling_helpers.TIME_LIMIT)) for k in range(2)]
    )


@pytest.mark.parametrize("vec_env_class", [DummyVecEnv, SteppedDummyVecEnv])
def test_observations_are_repaired_once_before_acting_storing_and_the_callbacks(vec_env_class):
    n_steps = 30
    reference = broken_clocks(DummyVecEnv)  # what the env returns, counted here
    bad = int((~np.isfinite(reference.reset())).any(axis=1).sum())
    steps_to_repair = episode_ends = 0
    for _ in range(n_steps):
        observations, _, dones, infos = reference.step(np.zeros((2, 2), dtype=np.float32))
        terminals = [info["terminal_observation"] for info in infos if "terminal_observation" in info]
        bad += int((~np.isfinite(observations)).any(axis=1).sum())
        bad += sum(not np.isfinite(terminal).all() for terminal in terminals)
        steps_to_repair += int(not np.isfinite(observations).all())
        episode_ends += int(dones.sum())
    assert bad > n_steps // 2 and steps_to_repair < n_steps
    model = NPG("LinearPolicy", broken_clocks(vec_env_class), n_steps=n_steps, seed=0)
    repairs = []
    repair = model.non_finite.repair

    def counted(observations: np.ndarray) -> np.ndarray:
        repairs.append(int((~np.isfinite(np.asarray(observations))).any(axis=-1).sum()))
        return repair(observations)

    model.non_finite.repair = counted
    recorder = RecordLocals()
    with pytest.warns(RuntimeWarning, match="dropped a batch with non-finite data in observations"):
        model.learn(n_steps * 2, callback=recorder)  # one rollout
    assert model.non_finite.repaired_observations == bad
    assert sum(repairs) == bad
    # Called at the rollout's start, at the steps that return a non-finite observation, and on every terminal one.
    assert len(repairs) == 1 + steps_to_repair + episode_ends
    assert np.isfinite(model.rollout_buffer.observations).all()
    for seen in recorder.seen:
        terminals = [info["terminal_observation"] for info in seen["infos"] if "terminal_observation" in info]
        assert np.isfinite(seen["new_obs"]).all() and all(np.isfinite(terminal).all() for terminal in terminals)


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
