"""
Tests of sb3_npg.rollout, the one-process loop: a DummyVecEnv stepped without its copies (the same batch and callback
locals as SB3 steps it), the episode ends' infos kept, observations repaired once before acting, storing and the
callbacks.
"""

import copy

import gymnasium as gym
import numpy as np
import pytest
import sampling_helpers
from sampling_helpers import assert_same_parameters, parameters
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv

from sb3_npg import NPG
from sb3_npg.rollout import SegmentVecEnv, rollout_segment

PENDULUM = "Pendulum-v1"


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
