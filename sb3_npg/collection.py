"""
How NPG collects its batch (:class:`SegmentOnPolicyAlgorithm`): SB3's ``OnPolicyAlgorithm`` whose rollout is one
whole segment of the one rollout loop (:func:`sb3_npg.rollout.rollout_segment`), sampled in this process or by the
workers (:mod:`sb3_npg.sampling`), and built into the ``RolloutBuffer`` one way (:mod:`sb3_npg.batch`). The update
and the learn lifecycle are the algorithm's (:class:`sb3_npg.npg.NPG`).
"""

import functools
from typing import Any

import numpy as np
import torch as th
from stable_baselines3.common.buffers import RolloutBuffer
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.on_policy_algorithm import OnPolicyAlgorithm
from stable_baselines3.common.type_aliases import MaybeCallback
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv

from sb3_npg import rollout
from sb3_npg.batch import evaluate_batch, fill_buffer
from sb3_npg.policies import NPGPolicy
from sb3_npg.rollout import Segment, SegmentVecEnv
from sb3_npg.sampling import Sampler, WorkerCollector, check_worker_envs
from sb3_npg.sanitize import NonFiniteGuard


class SegmentOnPolicyAlgorithm(OnPolicyAlgorithm):
    """
    An ``OnPolicyAlgorithm`` of an :class:`~sb3_npg.policies.NPGPolicy` that samples each batch as one segment: the
    actions come from a NumPy copy of the policy, the exploration noise is drawn for the whole rollout at once, and
    values, log-likelihoods and the timeout bootstrap are computed in one batch after it.

    Parallel sampling (``n_workers > 1`` or a ``ray_address``): each worker owns a contiguous share of the training
    env's ``n_envs`` copies (so ``n_envs >= n_workers``; rebuilt from their gymnasium specs, see
    :mod:`sb3_npg.sampling`) and a NumPy copy of the actor; per iteration it steps its copies ``n_steps`` times and
    returns the segment at once. The policy acts on observations normalized with the ``VecNormalize`` statistics of
    the iteration's start (frozen during it; the workers' raw-observation moments are merged after it, in worker
    order). The main process fills the ``RolloutBuffer`` (one column per env copy), bootstraps timeouts and computes
    GAE as the one-process path does, then replays the batch step by step: ``num_timesteps`` grows by ``n_envs`` and
    ``callback.on_step()`` is called once per step, in order, after the whole batch arrived, with ``dones``,
    ``rewards``, ``new_obs`` and ``infos`` of that step in ``locals`` (``infos`` are those of the steps that ended an
    episode; others are empty). Step-counting callbacks (progress bar, ``CheckpointCallback``, ``EvalCallback``,
    ``StopTrainingOnMaxEpisodes``) so keep their frequencies in env steps; they see the VecNormalize statistics of
    the whole batch. A seed and a worker count fix the result (locally and on Ray); another worker count gives
    other numbers. Every policy samples in workers (an MLP head runs its torch form there). The workers live
    for one ``learn()`` call and start new episodes in the next. The next batch is requested right after the policy
    step, so that the workers sample it while the value function is fitted (before ``on_rollout_start``).

    :param args: SB3's ``OnPolicyAlgorithm`` arguments
    :param n_workers: sampling workers; 1: the rollout runs in this process
    :param sampler_kwargs: the workers' ``ray_address`` and ``timeout`` (see ``NPG``)
    :param kwargs: SB3's ``OnPolicyAlgorithm`` keyword arguments
    """

    policy: NPGPolicy

    def __init__(
        self, *args: Any, n_workers: int = 1, sampler_kwargs: dict[str, Any] | None = None, **kwargs: Any
    ) -> None:
        super().__init__(*args, **kwargs)
        self.n_workers = n_workers
        self.sampler_kwargs = dict(sampler_kwargs or {})
        self._workers = WorkerCollector()
        self.n_sampler_starts = 0  # saved: a continued training's workers draw new seeds
        self.n_episodes = 0
        self._batch_in_statistics = True  # whether the last batch is already in the observation statistics
        self.non_finite = NonFiniteGuard()

    def finish_value_fit(self) -> None:
        """Wait for the value function being fitted, if any (the batch's values need it); nothing here."""

    @property
    def parallel_sampling(self) -> bool:
        """Whether rollouts are sampled by workers (``n_workers > 1`` or a ``ray_address``)."""
        return self.n_workers > 1 or self.sampler_kwargs.get("ray_address") is not None

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "_workers"]

    def start_sampler(self) -> Sampler:
        """
        Start the sampling workers now (``learn`` starts them when it needs them; a benchmark starts them first to
        keep their start-up out of its timing).

        :return: the sampler
        """
        if self._workers.sampler is None:
            assert self.env is not None
            recipes = check_worker_envs(self.env, self.n_workers)
            self._workers.start(recipes, self.n_workers, self.seed, self.n_sampler_starts, **self.sampler_kwargs)
            self.n_sampler_starts += 1
            self._last_episode_starts = np.ones(self.env.num_envs, dtype=bool)  # the workers' copies start anew
        assert self._workers.sampler is not None
        return self._workers.sampler

    def close_sampler(self) -> None:
        """Stop the sampling workers, if any (``learn`` does it when it returns or raises)."""
        self._workers.close()

    def _submit_rollout(self, n_rollout_steps: int) -> None:
        """Send the current policy and VecNormalize statistics to the workers, which start sampling at once."""
        mean_action = self.policy.numpy_mean_action()
        std = np.exp(self.policy.actor.log_std.detach().cpu().numpy())
        ignores = self.policy.mean_ignores_observations()
        self._workers.submit(mean_action, std, ignores, self._vec_normalize_env, n_rollout_steps)

    # -- rollouts ---------------------------------------------------------------------------------------------

    def collect_rollouts(
        self,
        env: VecEnv,
        callback: BaseCallback,
        rollout_buffer: RolloutBuffer,
        n_rollout_steps: int,
    ) -> bool:
        """
        Fill ``rollout_buffer`` with ``n_rollout_steps`` steps of every env.

        The actions come from a NumPy copy of the policy (:meth:`NPGPolicy.numpy_mean_action`) and the exploration
        noise is drawn for the whole rollout at once, in :func:`~sb3_npg.rollout.rollout_segment`, the loop that the
        sampling workers run too; values, log-likelihoods and the timeout bootstrap ``r += gamma V(s_terminal)`` are
        computed in one batch after the rollout (the policy does not change during a rollout), so no PyTorch call
        happens per step for linear-head policies. A ``DummyVecEnv`` itself (what ``make_vec_env`` and
        ``NPG(policy, "env-id")`` build) is stepped without its per-step copies of observations and infos
        (:meth:`~sb3_npg.rollout.SegmentVecEnv.sharing`): the same batch, and the same values in the callbacks'
        ``locals``, whose ``new_obs`` is the rollout's own copy and whose ``infos`` are the envs' dicts.

        :param env: the training environment
        :param callback: called at every step, and at the rollout's start and end
        :param rollout_buffer: buffer to fill
        :param n_rollout_steps: steps per environment
        :return: False if a callback stopped the training
        """
        assert self._last_obs is not None, "No previous observation was provided"
        self._last_obs = self.non_finite.start_rollout(env, self._last_obs)  # see sb3_npg.sanitize
        on_step = functools.partial(self._after_step, env, callback, rollout_buffer)
        if self.parallel_sampling:  # see the class docstring
            self.start_sampler()
            self.policy.set_training_mode(False)
            rollout_buffer.reset()
            callback.on_rollout_start()
            if not self._workers.pending_for(n_rollout_steps):
                self._submit_rollout(n_rollout_steps)
            arrived = self._workers.receive(self._vec_normalize_env, self.non_finite.repair)
            if not arrived.replay(env, on_step):
                return False
            return self._store_batch(callback, rollout_buffer, arrived.segment, arrived.observations, arrived.rewards)
        mean_action = self.policy.numpy_mean_action()
        self.policy.set_training_mode(False)
        rollout_buffer.reset()
        callback.on_rollout_start()

        std = np.exp(self.policy.actor.log_std.detach().cpu().numpy())
        # A DummyVecEnv itself (make_vec_env's, the default) is stepped without its per-step copies, which the loop
        # does not need (see SegmentVecEnv); any other VecEnv (VecNormalize, a subclass, SubprocVecEnv) as it steps.
        stepped = SegmentVecEnv.sharing(env) if type(env) is DummyVecEnv else env
        # Looked up on its module, as the workers do: a changed loop reaches both.
        batch = rollout.rollout_segment(
            stepped, self._last_obs, mean_action, std, n_rollout_steps, on_step=on_step, repair=self.non_finite.repair
        )
        if batch is None:
            return False
        return self._store_batch(callback, rollout_buffer, batch, batch.observations, batch.rewards)

    def _after_step(
        self,
        env: VecEnv,
        callback: BaseCallback,
        rollout_buffer: RolloutBuffer,
        step: int,
        actions: np.ndarray,
        new_obs: np.ndarray,
        rewards: np.ndarray,
        dones: np.ndarray,
        infos: list[dict[str, Any]],
    ) -> bool:
        """
        What follows every env step, in one process or replayed from the workers' batch: the step count, the
        callback's ``on_step`` (with SB3's ``locals``) and the episode statistics.

        :return: False if the callback stops the training
        """
        self.num_timesteps += env.num_envs
        callback.update_locals(
            {
                "env": env,
                "callback": callback,
                "rollout_buffer": rollout_buffer,
                "n_rollout_steps": rollout_buffer.buffer_size,
                "n_steps": step,
                "actions": actions,
                "new_obs": new_obs,
                "rewards": rewards,
                "dones": dones,
                "infos": infos,
            }
        )
        if not callback.on_step():
            return False
        if np.count_nonzero(dones):  # np.ndarray.any goes through a Python function, once per step
            self._update_info_buffer(infos, dones)
        return True

    def _store_batch(
        self,
        callback: BaseCallback,
        rollout_buffer: RolloutBuffer,
        batch: Segment,
        observations: np.ndarray,
        rewards: np.ndarray,
    ) -> bool:
        """
        Build the batch, the one way it is built (:mod:`sb3_npg.batch`): the segment into ``rollout_buffer``, the
        values and log-likelihoods, the timeout bootstrap, GAE; then the callback's ``on_rollout_end``.

        :param callback: the training's callback
        :param rollout_buffer: the buffer to fill
        :param batch: the segment of every env copy (observations as the env returned them)
        :param observations: the observations to store, shape (n + 1, k, *obs_shape): the acted-on ones, then the last
        :param rewards: the rewards to store (normalized where ``VecNormalize`` normalizes them)
        :return: True
        """
        terminal_steps = fill_buffer(rollout_buffer, batch, observations, rewards, self._last_episode_starts)
        self._last_obs = observations[-1]
        self._last_episode_starts = batch.dones[-1]
        self.finish_value_fit()  # the values need the value function fitted on the previous batch
        self._fit_policy_inputs(rollout_buffer)
        evaluate_batch(self.policy, rollout_buffer, terminal_steps, self._last_obs, batch.dones[-1], self.gamma)
        self.logger.record("time/episodes", self.n_episodes)
        callback.update_locals({"rollout_buffer": rollout_buffer, "dones": batch.dones[-1]})
        callback.on_rollout_end()
        return True

    def _fit_policy_inputs(self, rollout_buffer: RolloutBuffer) -> None:
        """
        A policy that ignored the observations (W = 0: the first batch) gets its normalization statistics from this
        batch before anything is computed on it, so that its feature map is fitted on what it will see; the others
        after their step (see train), so that the step uses the statistics they acted with.
        """
        observations = rollout_buffer.observations.reshape(rollout_buffer.rewards.size, -1)
        self._batch_in_statistics = self.policy.mean_ignores_observations()
        if self._batch_in_statistics:
            self.policy.update_observation_statistics(observations)
        if self.policy.needs_feature_fit:
            self.policy.fit_actor_features(th.as_tensor(observations))
            if self.verbose >= 1:
                print(f"{type(self.policy.actor_features).__name__} fitted on the first rollout")

    def _update_info_buffer(self, infos: list[dict[str, Any]], dones: np.ndarray | None = None) -> None:
        """Also count finished episodes (``time/episodes``, the x-axis of the paper's Table 2)."""
        super()._update_info_buffer(infos, dones)
        if dones is not None:
            self.n_episodes += int(np.sum(dones))

    def _setup_learn(
        self,
        total_timesteps: int,
        callback: MaybeCallback = None,
        reset_num_timesteps: bool = True,
        tb_log_name: str = "run",
        progress_bar: bool = False,
    ) -> tuple[int, BaseCallback]:
        """
        SB3's set-up, with the step target rounded up to whole iterations (what the training runs, so that the
        progress bar and the schedules' progress end where it does); with workers, the training env's reset leaves
        the VecNormalize statistics alone.
        """
        vec_normalize = self._vec_normalize_env if self.parallel_sampling else None
        frozen = vec_normalize is not None and vec_normalize.training
        if frozen:
            vec_normalize.training = False  # the workers' own reset observations are merged instead
        try:
            target, callback = super()._setup_learn(
                total_timesteps, callback, reset_num_timesteps, tb_log_name, progress_bar
            )
        except (TypeError, ValueError) as error:  # the env's reset observation may not fit its space
            explained = rollout.env_error(self.env, error, "reset") if self.env is not None else None
            if explained is None:
                raise
            raise explained from error
        finally:
            if frozen:
                vec_normalize.training = True
        iteration = self.n_steps * self.n_envs
        iterations = -(-(target - self.num_timesteps) // iteration)
        self._total_timesteps = self.num_timesteps + iterations * iteration
        if self.verbose >= 1 and self._total_timesteps != target:
            print(
                f"total_timesteps {target - self.num_timesteps} is not a multiple of n_steps * n_envs = "
                f"{self.n_steps} * {self.n_envs} = {iteration}: {type(self).__name__} trains whole iterations, "
                f"{iterations * iteration} steps ({iterations} iterations)"
            )
        return self._total_timesteps, callback
