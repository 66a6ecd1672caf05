"""
The sampling workers seen from the training process (:class:`WorkerCollector`): started on demand, sent the policy
after each step, their segments turned into the batch the training process stores and replays to its callbacks,
its ``VecNormalize`` (:func:`merge_statistics`) and its ``Monitor`` files (:func:`record_episodes`).
"""

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from stable_baselines3.common.env_util import unwrap_wrapper
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv, VecNormalize

from sb3_npg.normalization import ObservationNormalizer
from sb3_npg.rollout import Segment, StepHook, concatenate
from sb3_npg.sampling.processes import ProcessSampler
from sb3_npg.sampling.ray_actors import RaySampler
from sb3_npg.sampling.recipes import EnvRecipe
from sb3_npg.sampling.transport import DEFAULT_TIMEOUT, Sampler, SampleRequest
from sb3_npg.sampling.workers import worker_setups


def make_sampler(
    recipes: Sequence[EnvRecipe],
    n_workers: int,
    seed: int | None,
    start: int,
    ray_address: str | None = None,
    timeout: float | None = DEFAULT_TIMEOUT,
) -> Sampler:
    """
    Start ``n_workers`` workers on the env copies of ``recipes``: local processes, or Ray actors with ``ray_address``.

    :param recipes: the training env's copies (:func:`env_recipes`)
    :param n_workers: number of workers, at most ``len(recipes)``
    :param seed: the model's seed
    :param start: how many times the model started workers before (see :func:`worker_setups`)
    :param ray_address: a Ray cluster's address, or None for local processes
    :param timeout: seconds a worker may take to start or to return a batch
    :return: the started sampler
    """
    setups = worker_setups(recipes, n_workers, seed, start)
    if ray_address is not None:
        return RaySampler(setups, ray_address, timeout)
    return ProcessSampler(setups, timeout)


def merge_statistics(vec_normalize: VecNormalize, segments: Sequence[Segment], batch: Segment) -> np.ndarray:
    """
    Merge the workers' statistics into ``vec_normalize`` (observation moments in worker order; reward statistics step
    by step, as ``VecNormalize.step_wait`` updates them) and normalize the rewards as it does.

    :param vec_normalize: the training env's normalization
    :param segments: the workers' segments, in worker order
    :param batch: the same, concatenated
    :return: the rewards to store
    """
    if not vec_normalize.training:
        return vec_normalize.normalize_reward(batch.rewards)
    if vec_normalize.norm_obs:
        for segment in segments:
            assert segment.observation_moments is not None
            vec_normalize.obs_rms.update_from_moments(*segment.observation_moments)
    assert batch.discounted_returns is not None
    vec_normalize.returns = batch.discounted_returns[-1] * ~batch.dones[-1]
    if not vec_normalize.norm_reward:
        vec_normalize.ret_rms.update(batch.discounted_returns.reshape(-1))  # kept (saved), not used
        return batch.rewards
    rewards = np.empty_like(batch.rewards)
    for step, returns in enumerate(batch.discounted_returns):
        vec_normalize.ret_rms.update(returns)
        rewards[step] = vec_normalize.normalize_reward(batch.rewards[step])
    return rewards


def record_episodes(env: VecEnv, episodes: Sequence[tuple[int, dict[str, Any]]]) -> None:
    """
    Record the workers' episodes in the training env's ``Monitor`` s (their files and episode lists), which never
    step with workers. SB3 has no call for adding a finished episode to a Monitor; only ``DummyVecEnv`` copies are
    reachable from the main process.

    :param env: the training env
    :param episodes: ``(env copy, info)`` of the episodes that ended at one step
    """
    base = env.unwrapped
    if not isinstance(base, DummyVecEnv):
        return
    for index, info in episodes:
        monitor = unwrap_wrapper(base.envs[index], Monitor)
        episode = info.get("episode")
        if not isinstance(monitor, Monitor) or episode is None:
            continue
        elapsed = time.time() - monitor.t_start
        monitor.episode_returns.append(episode["r"])
        monitor.episode_lengths.append(episode["l"])
        monitor.episode_times.append(elapsed)
        if monitor.results_writer is not None:
            monitor.results_writer.write_row({**episode, "t": round(elapsed, 6)})


@dataclass(eq=False)
class WorkerBatch:
    """
    The workers' segments of one batch, as the training process stores and replays them.

    :param segment: the segments side by side (observations raw, as the envs returned them)
    :param observations: the observations to store: the ones the policy acted on (normalized, repaired), then the last
    :param rewards: the rewards to store (normalized where ``VecNormalize`` normalizes them)
    :param infos_by_step: ``(env copy, info)`` of the episodes that ended at each step
    """

    segment: Segment
    observations: np.ndarray
    rewards: np.ndarray
    infos_by_step: dict[int, list[tuple[int, dict[str, Any]]]]

    def replay(self, env: VecEnv, after_step: StepHook) -> bool:
        """
        Show the batch to the training process step by step, as one process would have sampled it.

        :param env: the training env (its ``Monitor`` s record the episodes)
        :param after_step: what follows every step (the step count, the callbacks)
        :return: False if ``after_step`` stopped the training
        """
        n_steps, n_envs = self.segment.dones.shape
        for step in range(n_steps):
            infos: list[dict[str, Any]] = [{} for _ in range(n_envs)]
            for index, info in self.infos_by_step.get(step, ()):
                infos[index] = info
            new_obs, dones = self.observations[step + 1], self.segment.dones[step]
            if not after_step(step, self.segment.actions[step], new_obs, self.rewards[step], dones, infos):
                return False
            if step in self.infos_by_step:
                record_episodes(env, self.infos_by_step[step])
        return True


class WorkerCollector:
    """
    A model's sampling workers: at most one :class:`Sampler` at a time, and the request it is sampling. The next
    batch is requested right after the policy step (:meth:`submit`), so that the workers sample it while the value
    function is fitted; :meth:`receive` waits for it.
    """

    def __init__(self) -> None:
        self.sampler: Sampler | None = None
        self.ignores_observations = False  # whether the pending request's policy ignored the observations

    def start(
        self, recipes: Sequence[EnvRecipe], n_workers: int, seed: int | None, start: int, **sampler_kwargs: Any
    ) -> Sampler:
        """
        Start the workers (see :func:`make_sampler` for the arguments).

        :return: the sampler
        """
        assert self.sampler is None, "the workers are already started"
        self.sampler = make_sampler(recipes, n_workers, seed, start, **sampler_kwargs)
        return self.sampler

    def close(self) -> None:
        """Stop the workers, if any; a pending batch is dropped."""
        if self.sampler is not None:
            sampler, self.sampler = self.sampler, None
            sampler.close()

    @property
    def idle(self) -> bool:
        """Whether the workers are started and sample nothing."""
        return self.sampler is not None and self.sampler.pending is None

    def pending_for(self, n_steps: int) -> bool:
        """
        :param n_steps: the rollout length wanted
        :return: whether a request of ``n_steps`` steps is being sampled (one of another length is received and
            dropped: not this batch)
        """
        assert self.sampler is not None
        pending = self.sampler.pending
        if pending is not None and pending.n_steps != n_steps:
            self.sampler.receive()
            return False
        return pending is not None

    def submit(
        self,
        mean_action: Callable[[np.ndarray], np.ndarray],
        std: np.ndarray,
        ignores_observations: bool,
        vec_normalize: VecNormalize | None,
        n_steps: int,
    ) -> None:
        """
        Send the policy and the ``VecNormalize`` statistics to the workers, which start sampling at once.

        :param mean_action: the policy's NumPy mean action
        :param std: its standard deviation per action dimension
        :param ignores_observations: whether its mean action is the same for every observation (``W = 0``)
        :param vec_normalize: the training env's normalization, or None
        :param n_steps: steps per env copy
        """
        assert self.sampler is not None
        updating = vec_normalize is not None and vec_normalize.training
        frozen = ObservationNormalizer.of(vec_normalize)
        self.ignores_observations = ignores_observations
        self.sampler.submit(
            SampleRequest(
                mean_action=mean_action,
                std=std,
                normalizer=frozen,
                n_steps=n_steps,
                observation_moments=updating and frozen is not None,
                return_gamma=vec_normalize.gamma if updating else None,
            )
        )

    def receive(self, vec_normalize: VecNormalize | None, repair: Callable[[np.ndarray], np.ndarray]) -> WorkerBatch:
        """
        Wait for the pending batch and turn it into what the training process stores: the ``VecNormalize``
        statistics merged, the observations normalized as the policy saw them and repaired.

        :param vec_normalize: the training env's normalization, or None
        :param repair: what replaces non-finite observation entries (:meth:`~sb3_npg.sanitize.NonFiniteGuard.repair`)
        :return: the batch
        :raises SamplingError: a worker died, hung or raised
        """
        assert self.sampler is not None and self.sampler.pending is not None
        request, ignores_observations = self.sampler.pending, self.ignores_observations
        segments = self.sampler.receive()
        batch = concatenate(segments)
        frozen = request.normalizer

        rewards = batch.rewards
        if vec_normalize is not None:
            rewards = merge_statistics(vec_normalize, segments, batch)
        # The observations the policy acted on; where it ignored them (W = 0: the first batch), normalized with the
        # merged statistics instead, so that a fresh VecNormalize does not leave the first batch unnormalized (the RFF
        # bandwidth is estimated on it). Same log-likelihoods either way.
        normalize = frozen
        if ignores_observations and frozen is not None:
            normalize = ObservationNormalizer.of(vec_normalize)

        def observations_of(raw: np.ndarray) -> np.ndarray:
            flat = raw.reshape(-1, *raw.shape[2:]) if raw.ndim > 1 else raw[None]
            return repair(flat if normalize is None else normalize(flat)).reshape(raw.shape)

        observations = observations_of(batch.observations)
        infos_by_step: dict[int, list[tuple[int, dict[str, Any]]]] = {}
        for step, index, info in batch.done_infos:
            if info.get("terminal_observation") is not None:
                info["terminal_observation"] = observations_of(info["terminal_observation"])
            infos_by_step.setdefault(step, []).append((index, info))
        return WorkerBatch(batch, observations, rewards, infos_by_step)
