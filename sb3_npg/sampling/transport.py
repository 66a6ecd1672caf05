"""What every transport shares: the request sent to the workers, the :class:`Sampler` interface and its error."""

from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from sb3_npg.normalization import ObservationNormalizer
from sb3_npg.rollout import Segment

#: Seconds a worker may take to start or to return one batch before it counts as hung.
DEFAULT_TIMEOUT = 600.0


class SamplingError(RuntimeError):
    """A sampling worker died, hung or raised: no batch (not even a partial one) is used."""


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
