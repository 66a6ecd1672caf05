"""
The rollout loop, the one NPG has (:func:`rollout_segment`): in the training process (with a per-step hook for the
callbacks) and in every sampling worker alike; the :class:`Segment` it returns and :class:`SegmentVecEnv`, the
``DummyVecEnv`` it steps without per-step copies.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv

from sb3_npg.normalization import ObservationNormalizer
from sb3_npg.sanitize import zero_non_finite


@dataclass(eq=False)
class Segment:
    """
    One worker's part of a batch: ``k`` env copies for ``n`` steps.

    :param observations: raw observations, shape (n + 1, k, *obs_shape): the one acted on at each step, then the last
    :param actions: sampled actions before clipping, shape (n, k, action_dim), float32 (what SB3 stores)
    :param rewards: raw rewards, shape (n, k), float32
    :param dones: episode ends, shape (n, k)
    :param done_infos: ``(step, copy, info)`` of every step that ended an episode (``episode``,
        ``terminal_observation`` raw, ``TimeLimit.truncated``, the env's keys); other steps' infos are not sent
    :param observation_moments: ``(mean, var, count)`` of the raw observations the envs returned (reset ones
        included), or None
    :param discounted_returns: VecNormalize's running discounted return of every copy after each step, or None
    """

    observations: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    dones: np.ndarray
    done_infos: list[tuple[int, int, dict[str, Any]]]
    observation_moments: tuple[np.ndarray, np.ndarray, int] | None = None
    discounted_returns: np.ndarray | None = None


def concatenate(segments: Sequence[Segment]) -> Segment:
    """:return: the workers' segments side by side (env copies in worker order), copy indices made global"""
    done_infos, offset = [], 0
    for segment in segments:
        done_infos += [(step, offset + copy, info) for step, copy, info in segment.done_infos]
        offset += segment.dones.shape[1]
    returns = [segment.discounted_returns for segment in segments]
    return Segment(
        observations=np.concatenate([segment.observations for segment in segments], axis=1),
        actions=np.concatenate([segment.actions for segment in segments], axis=1),
        rewards=np.concatenate([segment.rewards for segment in segments], axis=1),
        dones=np.concatenate([segment.dones for segment in segments], axis=1),
        done_infos=sorted(done_infos, key=lambda item: item[:2]),
        discounted_returns=None if returns[0] is None else np.concatenate(returns, axis=1),
    )


class SegmentVecEnv(DummyVecEnv):
    """
    SB3's ``DummyVecEnv`` without its per-step copies, for :func:`rollout_segment` (Box observations): a worker's env
    copies, and the training process's own ``DummyVecEnv`` through :meth:`sharing`.

    ``DummyVecEnv.step_wait`` returns a deep copy of its observation buffer and of every step's infos, so that a caller
    that keeps them is safe from the next step. The rollout loop copies each step's observations into its segment at
    once and keeps only (a shallow copy of) the infos of steps that end an episode; the copies cost more than a tenth
    of a Hopper-v5 step (measured with cProfile) and buy nothing here. The infos it returns, and that callbacks see,
    are the envs' own dicts (gymnasium's envs make them afresh every step). Stepping, auto-reset,
    ``terminal_observation`` and ``TimeLimit.truncated`` are ``DummyVecEnv``'s own.
    """

    @classmethod
    def sharing(cls, venv: DummyVecEnv) -> SegmentVecEnv:
        """
        A view of ``venv`` that steps it without the copies: the same envs, buffers, seeds and reset infos (the same
        objects), so stepping the view steps ``venv``, whose later ``step``, ``reset`` or ``seed`` go on from there.

        :param venv: a ``DummyVecEnv``, exactly (a subclass may step otherwise)
        :return: the view
        """
        if type(venv) is not DummyVecEnv:
            raise TypeError(f"SegmentVecEnv.sharing needs a DummyVecEnv itself, got {type(venv).__name__}")
        view = cls.__new__(cls)
        # The same attribute dict, not a copy of it: what either assigns (step_async's actions, the seeds and options
        # of the next reset) is the other's too, without knowing DummyVecEnv's attributes.
        view.__dict__ = venv.__dict__
        return view

    def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict[str, Any]]]:
        observations = self.buf_obs[None]  # a Box space's one buffer (what _save_obs writes, without its loop)
        for env_idx, env in enumerate(self.envs):
            obs, self.buf_rews[env_idx], terminated, truncated, info = env.step(self.actions[env_idx])
            done = terminated or truncated
            self.buf_dones[env_idx] = done
            info["TimeLimit.truncated"] = truncated and not terminated
            if done:
                info["terminal_observation"] = np.array(obs)  # a copy: it outlives the step
                obs, self.reset_infos[env_idx] = env.reset()
            observations[env_idx] = obs
            self.buf_infos[env_idx] = info
        # The buffers themselves: the caller copies what it keeps before the next step.
        return observations, self.buf_rews, self.buf_dones, list(self.buf_infos)


def env_error(env: VecEnv, error: Exception, call: str) -> ValueError | None:
    """
    Blame the env for what it returned that its spaces do not hold (NumPy and SB3 only say that an array did not fit).

    :param env: the env
    :param error: what storing its ``reset`` or ``step`` result raised
    :param call: ``"reset"`` or ``"step"``
    :return: the error naming the env, its observation space and what it returned; ``None`` when ``error`` is of
        another kind
    """
    text = str(error)
    if isinstance(error, ValueError) and "could not broadcast" in text:
        what = (
            f"an observation whose shape is not its observation_space's {env.observation_space.shape} "
            f"({env.observation_space}): {text}"
        )
    elif call == "step" and "float" in text:
        what = f"a reward that is not a number (a float is required): {text}"
    else:
        return None
    return ValueError(f"NPG: the env {env_name(env)} returned, from {call}(), {what}; fix the env")


def env_name(env: VecEnv) -> str:
    """:return: the registered id of ``env``'s first copy, else the class of its innermost env, else the VecEnv's"""
    try:
        spec, inner = env.get_attr("spec", indices=[0])[0], env.get_attr("unwrapped", indices=[0])[0]
    except Exception:  # a VecEnv whose copies cannot tell (in other processes)
        return type(env).__name__
    return getattr(spec, "id", None) or type(inner).__name__


def draw_noise(n_steps: int, n_envs: int, std: np.ndarray, generator: th.Generator | None = None) -> np.ndarray:
    """
    The exploration noise of a whole segment in one draw, the one place it is drawn: in the training process from
    PyTorch's global (seeded) generator, in a worker from the worker's own generator.

    :param n_steps: steps per env copy
    :param n_envs: env copies
    :param std: the Gaussian's standard deviation per action dimension
    :param generator: the generator to draw from; None: PyTorch's global one
    :return: the noise, scaled by ``std``, shape (n_steps, n_envs, action_dim)
    """
    return th.randn(n_steps, n_envs, std.shape[0], generator=generator).numpy() * std


#: Called after every step of :func:`rollout_segment` with ``(step, actions, new_obs, rewards, dones, infos)``;
#: returning False stops the rollout (a callback's early stop).
StepHook = Callable[[int, np.ndarray, np.ndarray, np.ndarray, np.ndarray, list[dict[str, Any]]], bool]


def rollout_segment(
    env: VecEnv,
    first_observations: np.ndarray,
    mean_action: Callable[[np.ndarray], np.ndarray],
    std: np.ndarray,
    n_steps: int,
    generator: th.Generator | None = None,
    normalizer: ObservationNormalizer | None = None,
    running_returns: tuple[np.ndarray, float] | None = None,
    on_step: StepHook | None = None,
    repair: Callable[[np.ndarray], np.ndarray] | None = None,
) -> Segment | None:
    """
    The rollout loop, the one NPG has: in the training process (with ``on_step`` for the callbacks) and in every
    sampling worker. Acts with ``mean_action + noise``, clipped to the action space, for ``n_steps`` steps; the
    Gaussian noise is drawn here (:func:`draw_noise`), so a change to it reaches the training process and every worker.

    :param env: the env copies to step (they auto-reset, as every ``VecEnv`` does); it may return its own buffers
        (:class:`SegmentVecEnv`): each step's observations are copied into the segment at once
    :param first_observations: the observations the segment starts from, shape (k, *obs_shape)
    :param mean_action: the policy's NumPy mean action (:meth:`NPGPolicy.numpy_mean_action`)
    :param std: the policy's standard deviation per action dimension
    :param n_steps: steps per env copy
    :param generator: the generator of the noise: None (PyTorch's global one) in the training process, a worker's own
        in a worker
    :param normalizer: frozen ``VecNormalize`` statistics to apply before acting (a worker's raw copies), or None
    :param running_returns: ``(returns, gamma)``: VecNormalize's running discounted return per copy, updated in
        place, and its discount; the segment then carries the returns after each step
    :param on_step: called after every step with the segment's copy of the new observations; returning False stops
        the rollout
    :param repair: what replaces the non-finite entries of the env's observations (and of their
        ``terminal_observation``) before they are stored, acted on or given to ``on_step``
        (:meth:`~sb3_npg.sanitize.NonFiniteGuard.repair`, which counts them); None: they are stored as the env
        returned them (a worker's: the main process repairs them) and acted on as zeros. Only without a normalizer
    :return: the segment, or None if ``on_step`` stopped it
    """
    n_envs, action_dim = first_observations.shape[0], std.shape[0]
    noise = draw_noise(n_steps, n_envs, std, generator)
    assert isinstance(env.action_space, gym.spaces.Box)
    assert repair is None or normalizer is None, "repair the env's observations before they are normalized"
    low, high = env.action_space.low, env.action_space.high
    observations = np.empty((n_steps + 1, *first_observations.shape), dtype=first_observations.dtype)
    observations[0] = first_observations
    actions = np.empty((n_steps, n_envs, action_dim), dtype=np.float32)
    rewards = np.empty((n_steps, n_envs), dtype=np.float32)
    dones = np.empty((n_steps, n_envs), dtype=bool)
    returns = None if running_returns is None else np.empty((n_steps, n_envs))
    done_infos: list[tuple[int, int, dict[str, Any]]] = []

    def acting_form(raw: np.ndarray) -> np.ndarray:
        # float32, as the rollout buffer stores them and the update sees them: acting on float64 would differ from
        # the update in the last bits, and make NumPy convert the weights on every step (for RFF on Humanoid, most
        # of the step's cost).
        return raw.astype(np.float32) if normalizer is None else normalizer(raw)

    acting = zero_non_finite(acting_form(observations[0]))  # as sanitize repairs
    for step in range(n_steps):
        action, raw, done = actions[step], observations[step + 1], dones[step]
        np.add(mean_action(acting), noise[step], out=action)
        clipped = np.minimum(np.maximum(action, low), high)  # np.clip costs more per call
        try:
            raw[...], rewards[step], done[...], infos = env.step(clipped)
        except (TypeError, ValueError) as error:
            explained = env_error(env, error, "step")
            if explained is None:
                raise
            raise explained from error
        acting = acting_form(raw)
        # One finiteness test per step, on what the policy acts on: without a normalizer it is non-finite exactly
        # where the observation is (or overflows float32, which is acted on as zeros but not repaired, as before).
        if not np.isfinite(acting).all():
            if repair is not None:
                raw[...] = repair(raw)
                acting = acting_form(raw)
            acting = zero_non_finite(acting)
        if running_returns is not None and returns is not None:
            # VecNormalize._update_reward's running return, then its reset at episode ends.
            running, gamma = running_returns
            running *= gamma
            running += rewards[step]
            returns[step] = running
            running[done] = 0.0
        if np.count_nonzero(done):  # np.ndarray.any goes through a Python function, once per step
            for index in np.flatnonzero(done):
                info = infos[index]
                if repair is not None and info.get("terminal_observation") is not None:
                    terminal = np.asarray(info["terminal_observation"])  # an env may return a list
                    info["terminal_observation"] = repair(terminal[None])[0]
                done_infos.append((step, int(index), dict(info)))  # a copy: an env may hand out one dict each step
        if on_step is not None and not on_step(step, action, raw, rewards[step], done, infos):
            return None
    return Segment(observations, actions, rewards, dones, done_infos, None, returns)
