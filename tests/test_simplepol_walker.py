"""SimpleWalker: Table 3 reward from the simulator state, termination rules, prone starts."""

import gymnasium as gym
import mujoco
import numpy as np
import pytest

import simplepol_envs  # noqa: F401  (registers the ids)
from simplepol_envs._utils import lowest_point


def test_reward_matches_table_3():
    env = gym.make("SimpleWalkerDiverse-v0")
    sim = env.unwrapped
    env.reset(seed=2)
    rng = np.random.default_rng(0)
    for _ in range(200):
        action = rng.uniform(-1, 1, size=6).astype(np.float32)
        mujoco.mj_kinematics(sim.model, sim.data)  # body positions of the current qpos
        x_before = sim.data.body("torso").xpos[0]
        _, reward, _, _, info = env.step(action)
        mujoco.mj_kinematics(sim.model, sim.data)
        torso = sim.data.body("torso").xpos
        v_x = (torso[0] - x_before) / sim.dt
        expected = v_x - 3.0 * (torso[2] - 1.25) ** 2 - 0.1 * np.sum(np.square(action))
        assert reward == pytest.approx(expected, rel=1e-9, abs=1e-9)
        assert info["reward_forward"] + info["reward_height"] + info["reward_ctrl"] == pytest.approx(reward)
        assert info["x_position"] == pytest.approx(torso[0])


@pytest.mark.parametrize("env_id", ["SimpleWalkerDiverse-v0", "SimpleWalkerPeaked-v0"])
def test_no_termination_for_1000_random_steps(env_id):
    env = gym.make(env_id)
    env.reset(seed=0)
    env.action_space.seed(0)
    for step in range(1000):
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        assert not terminated
        assert truncated == (step == 999)


def test_terminate_configuration_terminates():
    env = gym.make("SimpleWalkerTerminate-v0")
    env.action_space.seed(0)
    for episode in range(3):
        env.reset(seed=episode)
        length, terminated, truncated = 0, False, False
        while not (terminated or truncated):
            _, _, terminated, truncated, _ = env.step(env.action_space.sample())
            length += 1
        assert terminated and length < 1000
        assert not env.unwrapped.is_healthy


def test_diverse_starts_include_a_share_lying_on_the_ground():
    env = gym.make("SimpleWalkerDiverse-v0").unwrapped
    prone, lowest = [], []
    for seed in range(300):
        env.reset(seed=seed)
        pitch, height = env.data.qpos[2], env.data.qpos[1]
        is_prone = abs(pitch) > 1.0 and height < 0.9
        assert is_prone or (abs(pitch) < 0.01 and abs(height - 1.25) < 0.01)
        prone.append(is_prone)
        if is_prone:
            lowest.append(lowest_point(env.model, env.data))
    assert 0.4 < np.mean(prone) < 0.6
    np.testing.assert_allclose(lowest, 0.01, atol=1e-9)


def test_peaked_starts_are_narrow():
    env = gym.make("SimpleWalkerPeaked-v0").unwrapped
    stock = gym.make("Walker2d-v5").unwrapped.init_qpos
    for seed in range(100):
        env.reset(seed=seed)
        assert np.max(np.abs(env.data.qpos - stock)) <= 5e-3 + 1e-12
