"""
SimpleSwimmer: Table 3 reward (with the wrapped heading term), random headings. Its no-termination
check is in test_simplepol_envs.py, with the other tasks'.
"""

import gymnasium as gym
import numpy as np
import pytest

import simplepol_envs  # noqa: F401  (registers the ids)


def test_reward_matches_table_3():
    env = gym.make("SimpleSwimmerDiverse-v0")
    sim = env.unwrapped
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(200):
        action = rng.uniform(-1, 1, size=2).astype(np.float32)
        xy_before = sim.data.qpos[:2].copy()
        _, reward, _, _, info = env.step(action)
        v_x = (sim.data.qpos[0] - xy_before[0]) / sim.dt  # desired direction: +x
        theta = sim.data.qpos[2]  # angle of the front link about the vertical
        error = abs(np.arctan2(np.sin(theta), np.cos(theta)))  # |theta - 0| wrapped to [0, pi]
        expected = v_x - 0.1 * error - 1e-4 * np.sum(np.square(action))
        assert reward == pytest.approx(expected, rel=1e-9, abs=1e-9)
        assert info["reward_forward"] + info["reward_heading"] + info["reward_ctrl"] == pytest.approx(reward)
        assert -0.1 * np.pi <= info["reward_heading"] <= 0.0
        assert info["x_position"] == pytest.approx(sim.data.qpos[0])
        assert info["y_position"] == pytest.approx(sim.data.qpos[1])


def test_desired_heading_rotates_the_task():
    env = gym.make("SimpleSwimmerPeaked-v0", desired_heading=np.pi / 2)
    sim = env.unwrapped
    np.testing.assert_allclose(sim.desired_direction, [0.0, 1.0], atol=1e-12)
    env.reset(seed=0)
    y_before = sim.data.qpos[1]
    *_, info = env.step(np.zeros(2, dtype=np.float32))
    assert info["reward_forward"] == pytest.approx((sim.data.qpos[1] - y_before) / sim.dt)
    assert info["reward_heading"] == pytest.approx(-0.1 * np.pi / 2, abs=0.02)


def test_diverse_headings_cover_the_circle():
    env = gym.make("SimpleSwimmerDiverse-v0")
    headings = np.array([env.reset(seed=seed)[1]["heading"] for seed in range(400)])
    counts, _ = np.histogram(headings, bins=8, range=(-np.pi, np.pi))
    assert counts.min() > 25  # about 50 expected per octant
    assert abs(np.mean(np.exp(1j * headings))) < 0.15  # no preferred direction


def test_peaked_headings_are_narrow():
    env = gym.make("SimpleSwimmerPeaked-v0")
    headings = np.array([env.reset(seed=seed)[1]["heading"] for seed in range(100)])
    assert np.max(np.abs(headings)) <= 0.1 + 1e-9  # reset_noise_scale
