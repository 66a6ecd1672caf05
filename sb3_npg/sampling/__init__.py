"""
Whole-rollout sampling in worker processes or Ray actors, for ``NPG(n_workers=...)``: transports that only move
segments; the loop they run is :func:`sb3_npg.rollout.rollout_segment`, the training process's own.

Each worker owns some of the training env's copies (rebuilt from their gymnasium specs) and receives, once per
iteration, a NumPy copy of the actor (:meth:`NPGPolicy.numpy_mean_action`, a few kilobytes for a linear policy) and
the frozen ``VecNormalize`` observation statistics; it steps its copies for ``n_steps`` and returns the finished
:class:`~sb3_npg.rollout.Segment`. Communication is paid once per batch, not once per step as with
``SubprocVecEnv``; Augmented Random Search (Mania et al. 2018) and the paper's authors' code sample this way. The
main process (:class:`WorkerCollector`) turns the segments into the batch NPG stores, its ``VecNormalize``
(:func:`merge_statistics`) and its ``Monitor`` files (:func:`record_episodes`).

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

The modules: :mod:`~sb3_npg.sampling.recipes` (rebuilding the env copies), :mod:`~sb3_npg.sampling.transport`
(the request and the :class:`Sampler` interface), :mod:`~sb3_npg.sampling.workers` (what a worker runs),
:mod:`~sb3_npg.sampling.processes` (local processes), :mod:`~sb3_npg.sampling.ray_actors` (Ray actors),
:mod:`~sb3_npg.sampling.collector` (the training process's side).
"""

from sb3_npg.sampling.collector import WorkerBatch, WorkerCollector, make_sampler, merge_statistics, record_episodes
from sb3_npg.sampling.processes import ProcessSampler
from sb3_npg.sampling.ray_actors import RaySampler
from sb3_npg.sampling.recipes import EnvRecipe, check_worker_envs, env_recipes
from sb3_npg.sampling.transport import DEFAULT_TIMEOUT, Sampler, SampleRequest, SamplingError
from sb3_npg.sampling.workers import SegmentWorker, WorkerSetup, worker_setups

__all__ = [
    "DEFAULT_TIMEOUT",
    "EnvRecipe",
    "ProcessSampler",
    "RaySampler",
    "SampleRequest",
    "Sampler",
    "SamplingError",
    "SegmentWorker",
    "WorkerBatch",
    "WorkerCollector",
    "WorkerSetup",
    "check_worker_envs",
    "env_recipes",
    "make_sampler",
    "merge_statistics",
    "record_episodes",
    "worker_setups",
]
