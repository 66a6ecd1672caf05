"""
Whole-rollout sampling in worker processes or Ray actors, for ``NPG(n_workers=...)``.

Each worker owns some of the training env's copies (rebuilt from their gymnasium specs) and receives, once per
iteration, a NumPy copy of the actor (:meth:`NPGPolicy.numpy_mean_action`, a few kilobytes for a linear policy) and
the frozen ``VecNormalize`` observation statistics; it steps its copies for ``n_steps`` and returns the finished
:class:`Segment`. Communication is paid once per batch, not once per step as with ``SubprocVecEnv``; Augmented
Random Search (Mania et al. 2018) and the paper's authors' code sample this way. The main process turns the
segments into SB3's ``RolloutBuffer`` (``NPG.collect_rollouts``), its ``VecNormalize`` (:func:`merge_statistics`)
and its ``Monitor`` files (:func:`record_episodes`).

Why a constructor argument and not a ``VecEnv`` that steps whole segments: a ``VecEnv`` is stepped by its caller,
one step at a time, with actions the caller computed; here the worker must compute the actions itself, so the
policy (and ``VecNormalize``, which sits above the ``VecEnv``) have to cross the process boundary. That is the
algorithm's business, so the algorithm owns the sampler; the training env stays an ordinary ``VecEnv`` (for
spaces, ``VecNormalize`` statistics, saving, callbacks), and the workers rebuild its copies.

What a worker can rebuild (:func:`env_recipes`): env copies made by ``gym.make`` (a registered id, also through
``make_vec_env`` or the zoo), with gymnasium wrappers that record their constructor arguments
(``gymnasium.utils.RecordConstructorArgs``, the case of gymnasium's own wrappers) and SB3's ``Monitor`` (rebuilt
without a file: the main process writes the episodes to the training env's ``Monitor`` files). The spec is
pickled, so its entry point must be importable in the worker.
"""

from __future__ import annotations

import contextlib
import dataclasses
import multiprocessing as mp
import signal
import time
import traceback
from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from multiprocessing.connection import Connection, wait
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from gymnasium.envs.registration import EnvSpec, load_env_creator
from stable_baselines3.common.env_util import unwrap_wrapper
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv, VecNormalize

from sb3_npg.normalization import ObservationNormalizer
from sb3_npg.sanitize import zero_non_finite

#: How SB3's Monitor appears among a spec's wrappers (it records no constructor arguments).
MONITOR_ENTRY_POINT = f"{Monitor.__module__}:{Monitor.__name__}"
#: Seconds a worker may take to start or to return one batch before it counts as hung.
DEFAULT_TIMEOUT = 600.0
SAMPLER_KWARGS = ("ray_address", "timeout")


class SamplingError(RuntimeError):
    """A sampling worker died, hung or raised: no batch (not even a partial one) is used."""


# -- what a worker builds ---------------------------------------------------------------------------------------


@dataclass(frozen=True)
class EnvRecipe:
    """
    How a worker rebuilds one env copy.

    :param spec: gymnasium's spec of the copy (id, kwargs, time limit, wrappers in order, SB3's ``Monitor`` included)
    :param monitor_kwargs: keyword arguments of the ``Monitor`` (``info_keywords``)
    """

    spec: EnvSpec
    monitor_kwargs: dict[str, Any] = field(default_factory=dict)

    def make(self) -> gym.Env:
        """:return: a new copy of the env, wrapped as the original was"""
        env = gym.make(dataclasses.replace(self.spec, additional_wrappers=()))
        for wrapper in self.spec.additional_wrappers:
            if wrapper.entry_point == MONITOR_ENTRY_POINT:
                env = Monitor(env, **self.monitor_kwargs)
            else:
                env = load_env_creator(wrapper.entry_point)(env=env, **(wrapper.kwargs or {}))
        return env


def env_recipes(venv: VecEnv) -> list[EnvRecipe]:
    """
    :param venv: the training env (``VecNormalize`` and other ``VecEnvWrapper`` s are looked through)
    :return: one recipe per env copy, in the env's order
    :raises ValueError: naming the copy that a worker cannot rebuild, and why
    """
    specs = venv.get_attr("spec")
    monitored = venv.env_is_wrapped(Monitor)
    recipes = []
    for index, (spec, has_monitor) in enumerate(zip(specs, monitored, strict=True)):
        if spec is None:
            raise ValueError(
                f"NPG(n_workers>1): env copy {index} has no gymnasium spec, so a worker cannot rebuild it; make the "
                "env with gym.make from a registered id (or make_vec_env(id), or the zoo)"
            )
        for wrapper in spec.additional_wrappers:
            if wrapper.kwargs is None and wrapper.entry_point != MONITOR_ENTRY_POINT:
                raise ValueError(
                    f"NPG(n_workers>1): env copy {index} is wrapped in {wrapper.name}, which does not record its "
                    "constructor arguments (gymnasium.utils.RecordConstructorArgs), so a worker cannot rebuild it; "
                    "register the wrapped env as an id of its own"
                )
        monitor_kwargs = {}
        if has_monitor:
            monitor_kwargs["info_keywords"] = tuple(venv.get_attr("info_keywords", indices=[index])[0])
        recipes.append(EnvRecipe(spec, monitor_kwargs))
    return recipes


# -- what goes to a worker and what comes back ------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class SampleRequest:
    """
    One iteration's instructions, the same for every worker.

    :param mean_action: the actor's mean action on (normalized) observations, in NumPy
    :param std: the Gaussian's standard deviation per action dimension
    :param normalizer: the observation normalization the actor sees, or None
    :param n_steps: steps per env copy
    :param observation_moments: return the moments of the raw observations (VecNormalize is training)
    :param return_gamma: ``VecNormalize.gamma`` if it keeps reward statistics (return the discounted returns)
    """

    mean_action: Callable[[np.ndarray], np.ndarray]
    std: np.ndarray
    normalizer: ObservationNormalizer | None
    n_steps: int
    observation_moments: bool = False
    return_gamma: float | None = None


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


#: Called after every step of :func:`rollout_segment` with ``(step, actions, new_obs, rewards, dones, infos)``;
#: returning False stops the rollout (a callback's early stop).
StepHook = Callable[[int, np.ndarray, np.ndarray, np.ndarray, np.ndarray, list[dict[str, Any]]], bool]


def rollout_segment(
    env: VecEnv,
    first_observations: np.ndarray,
    mean_action: Callable[[np.ndarray], np.ndarray],
    noise: np.ndarray,
    normalizer: ObservationNormalizer | None = None,
    running_returns: tuple[np.ndarray, float] | None = None,
    on_step: StepHook | None = None,
    repair: Callable[[np.ndarray], np.ndarray] | None = None,
) -> Segment | None:
    """
    The rollout loop, the one NPG has: in the training process (with ``on_step`` for the callbacks) and in every
    sampling worker. Acts with ``mean_action + noise``, clipped to the action space, for ``len(noise)`` steps.

    :param env: the env copies to step (they auto-reset, as every ``VecEnv`` does); it may return its own buffers
        (:class:`SegmentVecEnv`): each step's observations are copied into the segment at once
    :param first_observations: the observations the segment starts from, shape (k, *obs_shape)
    :param mean_action: the policy's NumPy mean action (:meth:`NPGPolicy.numpy_mean_action`)
    :param noise: the exploration noise, already scaled by the policy's std, shape (n, k, action_dim)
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
    n_steps, n_envs, action_dim = noise.shape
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
        raw[...], rewards[step], done[...], infos = env.step(clipped)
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


class SegmentWorker:
    """
    Owns ``len(recipes)`` env copies and samples segments on them; run in a process or as a Ray actor.

    :param recipes: the env copies to build
    :param env_seed: seed of the first copy's first reset (the others get the next integers, as ``VecEnv.seed``
        gives them), or None
    :param noise_seed: seed of the exploration noise
    """

    def __init__(self, recipes: Sequence[EnvRecipe], env_seed: int | None, noise_seed: np.random.SeedSequence) -> None:
        self.env = SegmentVecEnv([recipe.make for recipe in recipes])
        if env_seed is not None:
            self.env.seed(env_seed)
        self.rng = np.random.default_rng(noise_seed)
        self.observations: np.ndarray | None = None
        self.returns = np.zeros(self.env.num_envs)
        assert isinstance(self.env.action_space, gym.spaces.Box)
        self.low, self.high = self.env.action_space.low, self.env.action_space.high

    def ready(self) -> int:
        """:return: the number of env copies (a Ray actor's start-up check)"""
        return self.env.num_envs

    def sample(self, request: SampleRequest) -> Segment:
        """
        Step every copy ``request.n_steps`` times with the requested policy; the first call resets the copies.

        :param request: the policy and normalization to use
        :return: the segment
        """
        reset = self.observations is None
        if self.observations is None:
            self.observations = self.env.reset()
            self.returns[:] = 0.0
        # The whole segment's noise in one draw, as the one-process rollout does.
        shape = (request.n_steps, self.env.num_envs, self.low.shape[0])
        noise = self.rng.standard_normal(shape, dtype=np.float32) * request.std
        returns = None if request.return_gamma is None else (self.returns, request.return_gamma)
        segment = rollout_segment(self.env, self.observations, request.mean_action, noise, request.normalizer, returns)
        assert segment is not None  # no step hook: never stopped
        observations = segment.observations
        self.observations = observations[-1].copy()
        if request.observation_moments:
            seen = observations[0 if reset else 1 :].reshape(-1, *observations.shape[2:])
            moments = (seen.mean(axis=0, dtype=np.float64), seen.var(axis=0, dtype=np.float64), seen.shape[0])
            segment.observation_moments = moments
        return segment

    def close(self) -> None:
        self.env.close()


# -- what the main process does with the segments --------------------------------------------------------------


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


# -- seeds ------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class WorkerSetup:
    """
    What one worker is started with.

    :param recipes: its env copies
    :param env_seed: seed of its copies' first reset, or None
    :param noise_seed: seed of its exploration noise
    """

    recipes: tuple[EnvRecipe, ...]
    env_seed: int | None
    noise_seed: np.random.SeedSequence


def worker_setups(recipes: Sequence[EnvRecipe], n_workers: int, seed: int | None, start: int) -> list[WorkerSetup]:
    """
    Split the env copies into ``n_workers`` contiguous groups (as even as possible) and derive the seeds.

    With a seed, a model's first workers (``start == 0``) reset copy ``i`` with ``seed + i``, as SB3 seeds a
    ``VecEnv``; workers of its later ``learn`` calls draw new env seeds. The noise of worker ``w`` comes from
    ``SeedSequence(seed, spawn_key=(start, w))``. So a seed and a worker count fix the result.

    :param recipes: the env copies, in the training env's order
    :param n_workers: number of workers
    :param seed: the model's seed, or None (fresh entropy)
    :param start: how many times the model started workers before
    :return: one set-up per worker
    """
    groups = np.array_split(np.arange(len(recipes)), n_workers)
    root = np.random.SeedSequence(seed, spawn_key=(start,))
    setups = []
    for group, child in zip(groups, root.spawn(n_workers), strict=True):
        noise_seed, env_seeds = child.spawn(2)
        env_seed = None
        if seed is not None:
            env_seed = seed + int(group[0]) if start == 0 else int(env_seeds.generate_state(1)[0])
        setups.append(WorkerSetup(tuple(recipes[index] for index in group), env_seed, noise_seed))
    return setups


# -- where the workers run --------------------------------------------------------------------------------------


class Sampler(ABC):
    """
    A set of started workers. :meth:`submit` sends a request to all of them and returns at once; :meth:`receive`
    waits for their segments (in worker order) or raises; :meth:`sample` does both.
    """

    def __init__(self, n_workers: int, timeout: float | None) -> None:
        self.n_workers = n_workers
        self.timeout = timeout
        self.pending: SampleRequest | None = None

    def sample(self, request: SampleRequest) -> list[Segment]:
        """
        :param request: the iteration's policy and normalization
        :return: every worker's segment, in worker order
        :raises SamplingError: a worker died, hung (no answer within ``timeout``) or raised
        """
        self.submit(request)
        return self.receive()

    def submit(self, request: SampleRequest) -> None:
        """
        Start the workers on ``request`` (one request at a time); ``pending`` holds it until :meth:`receive`.

        :param request: the iteration's policy and normalization
        """
        assert self.pending is None, "a request is already being sampled"
        self._submit(request)
        self.pending = request

    def receive(self) -> list[Segment]:
        """
        :return: every worker's segment for the pending request, in worker order
        :raises SamplingError: a worker died, hung (no answer within ``timeout``) or raised
        """
        assert self.pending is not None, "no request was submitted"
        try:
            return self._receive()
        finally:
            self.pending = None

    @abstractmethod
    def _submit(self, request: SampleRequest) -> None: ...

    @abstractmethod
    def _receive(self) -> list[Segment]: ...

    @abstractmethod
    def close(self) -> None:
        """Stop the workers (idempotent); a pending batch is dropped."""


def _serve(connection: Connection, setup: WorkerSetup) -> None:
    """A worker process: build the worker, then answer ``("sample", request)`` until ``("close", None)``."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the main process's to handle; it stops the workers
    th.set_num_threads(1)  # an MLP head acts with torch: one thread per worker, the workers fill the cores
    worker = None
    try:
        worker = SegmentWorker(setup.recipes, setup.env_seed, setup.noise_seed)
        connection.send(("ready", worker.ready()))
        while True:
            command, request = connection.recv()
            if command == "close":
                break
            connection.send(("segment", worker.sample(request)))
    except EOFError:
        pass  # the main process is gone
    except Exception:
        connection.send(("error", traceback.format_exc()))
    finally:
        if worker is not None:
            worker.close()
        connection.close()


class ProcessSampler(Sampler):
    """
    Workers in local processes (forkserver, else spawn), one ``Pipe`` each.

    :param setups: one per worker
    :param timeout: seconds a worker may take to start or to return a batch (None: no limit; deaths are still seen)
    """

    def __init__(self, setups: Sequence[WorkerSetup], timeout: float | None = DEFAULT_TIMEOUT) -> None:
        super().__init__(len(setups), timeout)
        methods = mp.get_all_start_methods()
        context = mp.get_context("forkserver" if "forkserver" in methods else "spawn")
        if context.get_start_method() == "forkserver":
            # The fork server imports this module (torch, SB3, gymnasium) once; the workers fork from it, already
            # loaded, instead of each importing it for seconds. Effective when this process starts its fork server.
            context.set_forkserver_preload(["__main__", __name__])
        self.connections: list[Connection] = []
        self.processes: list[mp.process.BaseProcess] = []
        for index, setup in enumerate(setups):
            parent, child = context.Pipe()
            process = context.Process(target=_serve, args=(child, setup), daemon=True, name=f"npg-sampler-{index}")
            process.start()
            child.close()
            self.connections.append(parent)
            self.processes.append(process)
        try:
            self._gather("start")
        except SamplingError as error:
            raise SamplingError(
                f"{error}. Workers start with {context.get_start_method()}: a script that trains with workers needs "
                "`if __name__ == '__main__':` around its code (as with SubprocVecEnv), and the env's entry point "
                "must be importable"
            ) from error

    @property
    def pids(self) -> list[int | None]:
        """The workers' process ids."""
        return [process.pid for process in self.processes]

    def _submit(self, request: SampleRequest) -> None:
        for index, connection in enumerate(self.connections):
            try:
                connection.send(("sample", request))
            except (BrokenPipeError, ConnectionResetError, EOFError):
                self._raise_dead(index, "before its batch")

    def _receive(self) -> list[Segment]:
        return self._gather("batch")

    def _raise_dead(self, index: int, when: str) -> None:
        process = self.processes[index]
        process.join(timeout=5)  # its exit code
        self._stop(kill=True)
        raise SamplingError(
            f"NPG sampling worker {index} (pid {process.pid}) died {when} with exit code {process.exitcode}; "
            "the batch is discarded"
        )

    def _gather(self, what: str) -> list[Any]:
        """Receive one message from every worker; raise if one dies, hangs or reports an error."""
        results: dict[int, Any] = {}
        deadline = None if self.timeout is None else time.monotonic() + self.timeout
        waiting = set(range(self.n_workers))
        while waiting:
            remaining = None if deadline is None else max(deadline - time.monotonic(), 0.0)
            handles = [self.connections[i] for i in waiting] + [self.processes[i].sentinel for i in waiting]
            ready = wait(handles, timeout=remaining)
            if not ready:
                self._stop(kill=True)
                hung = ", ".join(str(i) for i in sorted(waiting))
                raise SamplingError(
                    f"NPG sampling worker(s) {hung} sent no {what} within {self.timeout} s (hung?); the workers are "
                    "stopped and the batch is discarded (sampler_kwargs={'timeout': ...} sets the limit)"
                )
            for index in sorted(waiting):
                connection = self.connections[index]
                if connection in ready or connection.poll():
                    try:
                        kind, payload = connection.recv()
                    except (EOFError, OSError):
                        self._raise_dead(index, f"while sending its {what}")
                    if kind == "error":
                        self._stop(kill=True)
                        raise SamplingError(f"NPG sampling worker {index} raised during its {what}:\n{payload}")
                    results[index] = payload
                    waiting.discard(index)
                elif self.processes[index].sentinel in ready:
                    self._raise_dead(index, f"before sending its {what}")
        return [results[index] for index in range(self.n_workers)]

    def close(self) -> None:
        self._stop(kill=self.pending is not None)  # nobody waits for a pending batch
        self.pending = None

    def _stop(self, kill: bool) -> None:
        """Stop every worker: asked to (``kill=False``, a few seconds of grace) or killed at once (after a fault)."""
        if not kill:
            for connection in self.connections:
                with contextlib.suppress(OSError, EOFError):  # a dead worker's pipe
                    connection.send(("close", None))
        for process in self.processes:
            if not kill:
                process.join(timeout=5)
            if process.is_alive():
                process.kill()
            process.join()
        for connection in self.connections:
            connection.close()
        self.connections, self.processes = [], []


class RaySampler(Sampler):
    """
    The same workers as Ray actors (one CPU each) on an existing cluster.

    :param setups: one per worker
    :param address: the cluster (``"host:port"`` or ``"auto"``); ignored when Ray is already initialized here
    :param timeout: seconds an actor may take to start or to return a batch (None: no limit)
    """

    def __init__(self, setups: Sequence[WorkerSetup], address: str, timeout: float | None = DEFAULT_TIMEOUT) -> None:
        import ray

        super().__init__(len(setups), timeout)
        self.owns_ray = not ray.is_initialized()
        if self.owns_ray:
            ray.init(address=address, include_dashboard=False, log_to_driver=False)
        actor_class = ray.remote(num_cpus=1, max_restarts=0)(SegmentWorker)
        self.references: list[Any] = []
        self.actors = [actor_class.remote(setup.recipes, setup.env_seed, setup.noise_seed) for setup in setups]
        self._gather([actor.ready.remote() for actor in self.actors], "start")

    def _submit(self, request: SampleRequest) -> None:
        import ray

        shared = ray.put(request)  # one copy in the object store, fetched once per node
        self.references = [actor.sample.remote(shared) for actor in self.actors]

    def _receive(self) -> list[Segment]:
        references, self.references = self.references, []
        return self._gather(references, "batch")

    def _gather(self, references: list[Any], what: str) -> list[Any]:
        import ray

        _, pending = ray.wait(references, num_returns=len(references), timeout=self.timeout)
        if pending:
            hung = ", ".join(str(references.index(reference)) for reference in pending)
            self.close()
            raise SamplingError(
                f"NPG Ray sampling worker(s) {hung} sent no {what} within {self.timeout} s (hung?); the actors are "
                "stopped and the batch is discarded"
            )
        results = []
        for index, reference in enumerate(references):
            try:
                results.append(ray.get(reference))
            except ray.exceptions.RayActorError as error:
                self.close()
                raise SamplingError(
                    f"NPG Ray sampling worker {index} died during its {what}; the batch is discarded: {error}"
                ) from error
            except ray.exceptions.RayTaskError as error:
                self.close()
                raise SamplingError(f"NPG Ray sampling worker {index} raised during its {what}:\n{error}") from error
        return results

    def close(self) -> None:
        import ray

        if not ray.is_initialized():
            return
        for actor in self.actors:
            ray.kill(actor)
        self.actors, self.references, self.pending = [], [], None
        if self.owns_ray:
            ray.shutdown()
            self.owns_ray = False


def check_sampler_kwargs(sampler_kwargs: Any) -> bool:
    """:return: whether ``sampler_kwargs`` is None or a dict of known keys with valid values"""
    if sampler_kwargs is None:
        return True
    if not isinstance(sampler_kwargs, dict) or not set(sampler_kwargs) <= set(SAMPLER_KWARGS):
        return False
    address, timeout = sampler_kwargs.get("ray_address"), sampler_kwargs.get("timeout", DEFAULT_TIMEOUT)
    valid_timeout = timeout is None or (
        isinstance(timeout, int | float) and not isinstance(timeout, bool) and np.isfinite(timeout) and timeout > 0
    )
    return (address is None or (isinstance(address, str) and address != "")) and valid_timeout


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
