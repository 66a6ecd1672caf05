"""SimpleAnt: Table 3 reward from the simulator state, termination rules, random headings."""

import gymnasium as gym
import numpy as np
import pytest

import simplepol_envs  # noqa: F401  (registers the ids)
from simplepol_envs.perturbations import PushPerturbation


def _yaw(quaternion):
    w, x, y, z = quaternion
    return np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def test_reward_matches_table_3():
    env = gym.make("SimpleAntDiverse-v0")
    sim = env.unwrapped
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(150):
        action = rng.uniform(-1, 1, size=8).astype(np.float32)
        x_before = sim.data.qpos[0]
        _, reward, _, _, info = env.step(action)
        v_x = (sim.data.qpos[0] - x_before) / sim.dt
        expected = v_x - 3.0 * (sim.data.qpos[2] - 0.55) ** 2 - 0.01 * np.sum(np.square(action))
        assert reward == pytest.approx(expected, rel=1e-9, abs=1e-9)
        assert info["reward_forward"] + info["reward_height"] + info["reward_ctrl"] == pytest.approx(reward)
        assert info["reward_survive"] == 0.0
        assert info["x_position"] == pytest.approx(sim.data.qpos[0])
        assert info["y_position"] == pytest.approx(sim.data.qpos[1])


def test_observation_excludes_contact_forces():
    env = gym.make("SimpleAntDiverse-v0")
    assert env.observation_space.shape == (27,)
    assert gym.make("SimpleAntDiverse-v0", include_cfrc_ext_in_observation=True).observation_space.shape == (105,)


@pytest.mark.parametrize("env_id", ["SimpleAntDiverse-v0", "SimpleAntTerminate-v0"])
def test_only_terminate_configuration_terminates_when_thrown_up(env_id):
    # The stock rule ends an episode when the torso leaves [0.2, 1.0] m; throw the ant upwards.
    env = PushPerturbation(gym.make(env_id), 100.0, start_time=0.5, duration=0.5, direction=(0, 0, 1))
    env.reset(seed=0)
    heights, terminated = [], False
    for _ in range(100):
        _, _, terminated, _, info = env.step(np.zeros(8, dtype=np.float32))
        heights.append(info["z_position"])
        if terminated:
            break
    assert max(heights) > 1.0
    assert terminated == (env_id == "SimpleAntTerminate-v0")


@pytest.mark.parametrize(
    ("env_id", "bonus"), [("SimpleAntDiverse-v0", 0.0), ("SimpleAntPeaked-v0", 0.0), ("SimpleAntTerminate-v0", 1.0)]
)
def test_survival_bonus_only_in_terminate_configuration(env_id, bonus):
    # Ant-v5's bonus, 1 per healthy step: paid while the torso is in [0.2, 1.0] m, not once thrown above.
    env = PushPerturbation(gym.make(env_id), 100.0, start_time=0.5, duration=0.5, direction=(0, 0, 1))
    env.reset(seed=0)
    survive, healthy = [], []
    for _ in range(100):
        _, reward, terminated, _, info = env.step(np.zeros(8, dtype=np.float32))
        table_3 = info["reward_forward"] + info["reward_height"] + info["reward_ctrl"]
        assert reward == pytest.approx(table_3 + info["reward_survive"], abs=1e-9)
        survive.append(info["reward_survive"])
        healthy.append(env.unwrapped.is_healthy)
        if terminated:
            break
    assert any(healthy) and not all(healthy)
    np.testing.assert_array_equal(survive, bonus * np.array(healthy, dtype=np.float64))


def test_diverse_headings_cover_the_circle():
    env = gym.make("SimpleAntDiverse-v0")
    headings = []
    for seed in range(400):
        _, info = env.reset(seed=seed)
        assert info["heading"] == pytest.approx(
            _yaw(env.unwrapped.data.qpos[3:7] / np.linalg.norm(env.unwrapped.data.qpos[3:7])), abs=0.05
        )
        headings.append(info["heading"])
    counts, _ = np.histogram(headings, bins=8, range=(-np.pi, np.pi))
    assert counts.min() > 25
    assert abs(np.mean(np.exp(1j * np.array(headings)))) < 0.15


def test_peaked_headings_are_narrow():
    env = gym.make("SimpleAntPeaked-v0")
    headings = np.array([env.reset(seed=seed)[1]["heading"] for seed in range(100)])
    assert np.max(np.abs(headings)) < 0.35
    assert np.std(headings) < 0.15


@pytest.mark.parametrize("main_body", ["nosuchbody", 99, 0, -1, True, 1.0])
def test_bad_main_body_fails_in_make_naming_it(main_body):
    with pytest.raises(ValueError, match=rf"main_body must be .* got {main_body!r} \(bodies: torso, "):
        gym.make("SimpleAntDiverse-v0", main_body=main_body)


@pytest.mark.parametrize("main_body", ["torso", 1, np.int64(2), "front_left_leg"])
def test_main_body_by_name_or_index(main_body):
    assert gym.make("SimpleAntDiverse-v0", main_body=main_body).unwrapped._main_body == main_body
