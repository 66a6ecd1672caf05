"""SimpleHopper: Table 3 reward from the simulator state, termination rules, prone starts."""

import gymnasium as gym
import mujoco
import numpy as np
import pytest

import simplepol_envs  # noqa: F401  (registers the ids)
from simplepol_envs._utils import lowest_point


def test_reward_matches_table_3():
    env = gym.make("SimpleHopperDiverse-v0")
    sim = env.unwrapped
    env.reset(seed=1)
    rng = np.random.default_rng(0)
    for _ in range(200):
        action = rng.uniform(-1, 1, size=3).astype(np.float32)
        mujoco.mj_kinematics(sim.model, sim.data)  # body positions of the current qpos
        x_before = sim.data.body("torso").xpos[0]
        _, reward, _, _, info = env.step(action)
        mujoco.mj_kinematics(sim.model, sim.data)
        torso = sim.data.body("torso").xpos
        v_x = (torso[0] - x_before) / sim.dt
        expected = v_x - 3.0 * (torso[2] - 1.25) ** 2 - 0.1 * np.sum(np.square(action))
        assert reward == pytest.approx(expected, rel=1e-9, abs=1e-9)
        terms = info["reward_forward"] + info["reward_height"] + info["reward_ctrl"]
        assert terms == pytest.approx(reward)
        assert info["x_position"] == pytest.approx(torso[0])
        assert info["y_position"] == 0.0


@pytest.mark.parametrize("env_id", ["SimpleHopperDiverse-v0", "SimpleHopperPeaked-v0"])
def test_no_termination_for_1000_random_steps(env_id):
    env = gym.make(env_id)
    env.reset(seed=0)
    env.action_space.seed(0)
    for step in range(1000):
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        assert not terminated
        assert truncated == (step == 999)


def test_terminate_configuration_terminates():
    env = gym.make("SimpleHopperTerminate-v0")
    env.action_space.seed(0)
    for episode in range(3):
        env.reset(seed=episode)
        length, terminated, truncated = 0, False, False
        while not (terminated or truncated):
            _, _, terminated, truncated, _ = env.step(env.action_space.sample())
            length += 1
        assert terminated and length < 1000
        assert not env.unwrapped.is_healthy


def _starts(env_id, n):
    env = gym.make(env_id).unwrapped
    poses = []
    for seed in range(n):
        env.reset(seed=seed)
        poses.append((env.data.qpos.copy(), lowest_point(env.model, env.data)))
    return np.array([p for p, _ in poses]), np.array([low for _, low in poses])


def test_diverse_starts_include_a_share_lying_on_the_ground():
    qpos, lowest = _starts("SimpleHopperDiverse-v0", 300)
    prone = (np.abs(qpos[:, 2]) > 1.0) & (qpos[:, 1] < 0.9)
    standing = (np.abs(qpos[:, 2]) < 0.01) & (np.abs(qpos[:, 1] - 1.25) < 0.01)
    assert np.all(prone | standing)
    assert 0.4 < prone.mean() < 0.6  # prone_fraction = 0.5
    # Both ways round, resting just above the floor.
    assert (qpos[prone, 2] > 0).mean() == pytest.approx(0.5, abs=0.15)
    np.testing.assert_allclose(lowest[prone], 0.01, atol=1e-9)
    assert np.all(np.abs(qpos[prone, 2]) >= 1.3) and np.all(np.abs(qpos[prone, 2]) <= 1.6)


def test_peaked_starts_are_narrow():
    qpos, _ = _starts("SimpleHopperPeaked-v0", 100)
    stock = gym.make("Hopper-v5").unwrapped.init_qpos
    assert np.max(np.abs(qpos - stock)) <= 5e-3 + 1e-12


def test_lying_start_stays_down_without_actions():
    env = gym.make("SimpleHopperDiverse-v0", prone_fraction=1.0)
    env.reset(seed=3)
    for _ in range(100):
        _, reward, *_ = env.step(np.zeros(3))
    assert env.unwrapped.data.qpos[1] < 0.5
    assert reward < -2.0  # the height term: get up to stop paying
