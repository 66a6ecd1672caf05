"""
Envs for the sampler tests, registered on import (the workers import this module through the ids' entry points).

``SamplingClock-v0`` ignores its actions: its observations, rewards and episode ends depend only on the step and the
episode count, so one process and several workers see the same transitions. Episodes of 5 and 9 steps terminate;
those of 12 are truncated at 10 by the time limit (a timeout to bootstrap). ``SamplingFault-v0`` is the same clock
that exits its process (``exit_at``) or blocks forever (``hang_at``) at a given step of its life.
"""

import os
import threading
from typing import TYPE_CHECKING, Any

import gymnasium as gym
import numpy as np
import torch as th

if TYPE_CHECKING:
    from sb3_npg import NPG

LENGTHS = (5, 9, 12)
TIME_LIMIT = 10


class ClockEnv(gym.Env):
    """
    Observation ``[t, k mod 3, sin(t + k)]`` at step ``t`` of episode ``k``; reward ``1 + 0.1 t - 0.5 (k mod 2)``.

    :param offset: added to the episode count, so that env copies differ (``env_kwargs``)
    """

    metadata = {"render_modes": ["rgb_array"]}  # make_vec_env asks for it; nothing is drawn
    observation_space = gym.spaces.Box(-np.inf, np.inf, shape=(3,), dtype=np.float64)
    action_space = gym.spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)

    def __init__(self, offset: int = 0, render_mode: str | None = None) -> None:
        self.render_mode = render_mode
        self.episode = offset - 1
        self.t = 0

    def _observation(self) -> np.ndarray:
        k = self.episode
        return np.array([self.t, k % 3, np.sin(self.t + k)], dtype=np.float64)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        if seed is not None:
            self.episode = seed % 3 - 1  # copies seeded differently start in different phases
        self.episode += 1
        self.t = 0
        return self._observation(), {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        self.t += 1
        reward = 1.0 + 0.1 * self.t - 0.5 * (self.episode % 2)
        terminated = self.t >= LENGTHS[self.episode % 3]
        return self._observation(), reward, terminated, False, {"clock": self.t}


class FaultEnv(ClockEnv):
    """
    The clock, with a fault at its ``at``-th step since creation.

    :param exit_at: step at which the process exits with code 3 (None: never)
    :param hang_at: step at which the call blocks forever (None: never)
    :param raise_at: step at which the step raises a ``ValueError`` (None: never)
    """

    def __init__(
        self,
        exit_at: int | None = None,
        hang_at: int | None = None,
        raise_at: int | None = None,
        render_mode: str | None = None,
    ) -> None:
        super().__init__(render_mode=render_mode)
        self.exit_at, self.hang_at, self.raise_at = exit_at, hang_at, raise_at
        self.steps = 0

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        self.steps += 1
        if self.steps == self.exit_at:
            os._exit(3)
        if self.steps == self.hang_at:
            threading.Event().wait()
        if self.steps == self.raise_at:
            raise ValueError("FaultEnv: the step failed")
        return super().step(action)


gym.register("SamplingClock-v0", entry_point=f"{__name__}:ClockEnv", max_episode_steps=TIME_LIMIT)
gym.register("SamplingFault-v0", entry_point=f"{__name__}:FaultEnv", max_episode_steps=TIME_LIMIT)


def parameters(model: "NPG") -> dict[str, th.Tensor]:
    return {name: tensor.clone() for name, tensor in model.policy.state_dict().items()}


def assert_same_parameters(first: dict[str, th.Tensor], second: dict[str, th.Tensor]) -> None:
    assert first.keys() == second.keys()
    for name, tensor in first.items():
        assert th.equal(tensor, second[name]), name
