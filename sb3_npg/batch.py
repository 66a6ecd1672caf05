"""
The batch, built one way: a rollout's segment into SB3's ``RolloutBuffer`` (:func:`fill_buffer`), its values,
log-likelihoods and timeout bootstrap (:func:`evaluate_batch`), and GAE (:func:`compute_returns_and_advantage`).
"""

from typing import Protocol

import numpy as np
import torch as th
from stable_baselines3.common.buffers import RolloutBuffer
from stable_baselines3.common.type_aliases import PyTorchObs

from sb3_npg.rollout import Segment

#: ``(step, env copy, terminal observation)`` of an episode the time limit truncated.
TerminalStep = tuple[int, int, np.ndarray]


class EvaluatingPolicy(Protocol):
    """What :func:`evaluate_batch` asks of the policy (SB3's policy interface)."""

    def evaluate_actions(self, obs: PyTorchObs, actions: th.Tensor) -> tuple[th.Tensor, th.Tensor, th.Tensor]: ...

    def predict_values(self, obs: PyTorchObs) -> th.Tensor: ...

    def obs_to_tensor(self, observation: np.ndarray | dict[str, np.ndarray]) -> tuple[PyTorchObs, bool]: ...


def fill_buffer(
    rollout_buffer: RolloutBuffer,
    segment: Segment,
    observations: np.ndarray,
    rewards: np.ndarray,
    episode_starts: np.ndarray,
) -> list[TerminalStep]:
    """
    Put a segment of every env copy into ``rollout_buffer``, whole arrays at once (not step by step through ``add``).

    :param rollout_buffer: the buffer to fill
    :param segment: the segment of every env copy (its actions, dones and infos)
    :param observations: the observations to store, shape (n + 1, k, *obs_shape): the acted-on ones, then the last
    :param rewards: the rewards to store (normalized where ``VecNormalize`` normalizes them)
    :param episode_starts: whether each copy's first step starts an episode
    :return: the truncated episodes' terminal observations, to bootstrap (:func:`evaluate_batch`)
    """
    n_rollout_steps = segment.actions.shape[0]
    rollout_buffer.observations[:] = observations[:-1].reshape(rollout_buffer.observations.shape)
    rollout_buffer.actions[:] = segment.actions
    rollout_buffer.rewards[:] = rewards
    rollout_buffer.episode_starts[0] = episode_starts
    rollout_buffer.episode_starts[1:] = segment.dones[:-1]
    rollout_buffer.pos, rollout_buffer.full = n_rollout_steps, True
    return [
        (step, index, info["terminal_observation"])
        for step, index, info in segment.done_infos
        if info.get("terminal_observation") is not None and info.get("TimeLimit.truncated", False)
    ]


def evaluate_batch(
    policy: EvaluatingPolicy,
    rollout_buffer: RolloutBuffer,
    terminal_steps: list[TerminalStep],
    last_observations: np.ndarray,
    last_dones: np.ndarray,
    gamma: float,
) -> None:
    """
    Batch-compute the values and log-likelihoods of a filled buffer (the policy did not change during the rollout),
    bootstrap the truncated episodes (``r += gamma V(s_terminal)``), then GAE.

    :param policy: the policy the rollout acted with
    :param rollout_buffer: the filled buffer (:func:`fill_buffer`)
    :param terminal_steps: the truncated episodes' terminal observations
    :param last_observations: the observations after the last step, one per env copy
    :param last_dones: whether the last step ended an episode, one per env copy
    :param gamma: the discount of the bootstrap
    """
    n_rollout_steps, n_envs = rollout_buffer.rewards.shape
    observations = th.as_tensor(rollout_buffer.observations.reshape(n_rollout_steps * n_envs, -1))
    actions = th.as_tensor(rollout_buffer.actions.reshape(n_rollout_steps * n_envs, -1))
    with th.no_grad():
        values, log_probs, _ = policy.evaluate_actions(observations, actions)
        rollout_buffer.values[:] = values.reshape(n_rollout_steps, n_envs).numpy()
        rollout_buffer.log_probs[:] = log_probs.reshape(n_rollout_steps, n_envs).numpy()
        if terminal_steps:
            terminal_obs = th.as_tensor(np.stack([obs for _, _, obs in terminal_steps]), dtype=th.float32)
            terminal_values = policy.predict_values(terminal_obs).flatten().numpy()
            for (step, idx, _), value in zip(terminal_steps, terminal_values, strict=True):
                rollout_buffer.rewards[step, idx] += gamma * value
        last_values = policy.predict_values(policy.obs_to_tensor(last_observations)[0])
    compute_returns_and_advantage(rollout_buffer, last_values, last_dones)


def compute_returns_and_advantage(rollout_buffer: RolloutBuffer, last_values: th.Tensor, dones: np.ndarray) -> None:
    """
    ``RolloutBuffer.compute_returns_and_advantage`` (GAE, then ``returns = advantages + values``), with the same
    float32 numbers, bit for bit (tested), about ten times faster.

    Why by hand: SB3's loop runs about eight NumPy operations per step on arrays of ``n_envs`` values, a few percent
    of a Hopper-v5 rollout. Here everything but the recursion is computed for the whole batch at once (elementwise:
    the same roundings as step by step), and the recursion ``A_t = delta_t + gamma lambda (1 - done_t) A_{t+1}`` runs
    on float32 scalars, the arithmetic of SB3's float32 arrays. A ``gamma`` or ``gae_lambda`` that is not a Python
    number (a NumPy float64 makes SB3 compute in float64), and a buffer class with its own
    ``compute_returns_and_advantage``, are left to the buffer's.

    :param rollout_buffer: the full buffer (``rewards``, ``values``, ``episode_starts``; its ``gamma``, ``gae_lambda``)
    :param last_values: the values of the observations after the last step, one per env copy
    :param dones: whether the last step ended an episode, one per env copy
    """
    gamma, gae_lambda = rollout_buffer.gamma, rollout_buffer.gae_lambda
    overridden = type(rollout_buffer).compute_returns_and_advantage is not RolloutBuffer.compute_returns_and_advantage
    if overridden or not (type(gamma) in (int, float) and type(gae_lambda) in (int, float)):
        rollout_buffer.compute_returns_and_advantage(last_values=last_values, dones=dones)
        return
    values, rewards = rollout_buffer.values, rollout_buffer.rewards
    # SB3's expressions, in its order (NumPy casts the Python floats to float32 first, as there).
    next_values = np.concatenate([values[1:], last_values.clone().cpu().numpy().reshape(1, -1)])
    next_non_terminal = 1.0 - np.concatenate([rollout_buffer.episode_starts[1:], dones.astype(np.float32)[None]])
    deltas = rewards + gamma * next_values * next_non_terminal - values
    coefficients = gamma * gae_lambda * next_non_terminal
    advantages = rollout_buffer.advantages
    for env in range(rewards.shape[1]):
        advantage, column = np.float32(0.0), []
        for delta, coefficient in zip(deltas[::-1, env], coefficients[::-1, env], strict=True):
            advantage = delta + coefficient * advantage
            column.append(advantage)
        advantages[::-1, env] = column
    rollout_buffer.returns = advantages + values
