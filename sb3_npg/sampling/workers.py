"""
What a worker is and runs, whatever the transport: its set-up (env copies and seeds, :func:`worker_setups`) and
the :class:`SegmentWorker` that samples segments with the one rollout loop.
"""

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch as th

from sb3_npg import rollout
from sb3_npg.rollout import Segment, SegmentVecEnv
from sb3_npg.sampling.recipes import EnvRecipe
from sb3_npg.sampling.transport import SampleRequest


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


class SegmentWorker:
    """
    Owns ``len(recipes)`` env copies and samples segments on them; run in a process or as a Ray actor.

    :param recipes: the env copies to build
    :param env_seed: seed of the first copy's first reset (the others get the next integers, as ``VecEnv.seed``
        gives them), or None
    :param noise_seed: seed of the exploration noise (of the worker's own PyTorch generator, which
        :func:`~sb3_npg.rollout.draw_noise` draws from)
    """

    def __init__(self, recipes: Sequence[EnvRecipe], env_seed: int | None, noise_seed: np.random.SeedSequence) -> None:
        self.env = SegmentVecEnv([recipe.make for recipe in recipes])
        if env_seed is not None:
            self.env.seed(env_seed)
        self.generator = th.Generator().manual_seed(int(noise_seed.generate_state(1, dtype=np.uint64)[0]))
        self.observations: np.ndarray | None = None
        self.returns = np.zeros(self.env.num_envs)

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
        returns = None if request.return_gamma is None else (self.returns, request.return_gamma)
        # Looked up on its module, as the training process does: a changed loop reaches both.
        segment = rollout.rollout_segment(
            self.env,
            self.observations,
            request.mean_action,
            request.std,
            request.n_steps,
            self.generator,
            request.normalizer,
            returns,
        )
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
