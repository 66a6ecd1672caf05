"""Tests of sb3_npg.batch: returns and GAE advantages bit for bit as SB3's RolloutBuffer computes them."""

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from stable_baselines3.common.buffers import RolloutBuffer

from sb3_npg.batch import compute_returns_and_advantage


def filled_buffer(n_envs: int, gamma: float, gae_lambda: float) -> tuple[RolloutBuffer, th.Tensor, np.ndarray]:
    """A buffer of random rewards, values and episode starts (with signed zeros), its last values and dones."""
    rng = np.random.default_rng(n_envs)
    space = gym.spaces.Box(-1, 1, (2,))
    buffer = RolloutBuffer(500, space, space, n_envs=n_envs, gamma=gamma, gae_lambda=gae_lambda)
    buffer.rewards[:] = rng.normal(size=buffer.rewards.shape) * rng.choice([1e-3, 1.0, 300.0], buffer.rewards.shape)
    buffer.values[:] = rng.normal(size=buffer.values.shape) * 50
    buffer.episode_starts[:] = rng.random(buffer.episode_starts.shape) < 0.05
    buffer.rewards[:20:2], buffer.values[:20:3] = -0.0, 0.0
    last_values = th.as_tensor(rng.normal(size=(n_envs, 1)), dtype=th.float32)
    return buffer, last_values, np.arange(n_envs) % 2 == 0


@pytest.mark.parametrize("n_envs", [1, 3])
@pytest.mark.parametrize(("gamma", "gae_lambda"), [(0.99, 0.95), (0.995, 0.97), (1, 1), (np.float64(0.99), 0.95)])
def test_advantages_and_returns_are_sb3s_bit_for_bit(n_envs, gamma, gae_lambda):
    ours, last_values, dones = filled_buffer(n_envs, gamma, gae_lambda)
    theirs, _, _ = filled_buffer(n_envs, gamma, gae_lambda)
    compute_returns_and_advantage(ours, last_values, dones)
    theirs.compute_returns_and_advantage(last_values, dones)
    for name in ("advantages", "returns"):
        mine, sb3 = getattr(ours, name), getattr(theirs, name)
        assert mine.dtype == sb3.dtype
        np.testing.assert_array_equal(mine.view(np.uint8), sb3.view(np.uint8))  # the bits, signed zeros included
