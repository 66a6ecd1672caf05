"""Sampling workers as Ray actors (:class:`RaySampler`) on an existing cluster; Ray is imported only here, on use."""

import socket
from collections.abc import Sequence
from typing import Any

from sb3_npg.rollout import Segment
from sb3_npg.sampling.transport import DEFAULT_TIMEOUT, Sampler, SampleRequest, SamplingError
from sb3_npg.sampling.workers import SegmentWorker, WorkerSetup


def answers(address: str, timeout: float = 5.0) -> bool:
    """
    :param address: a Ray address, ``"host:port"`` (or ``"ray://host:port"``)
    :param timeout: seconds to wait for the connection
    :return: whether something accepts TCP connections there (``True`` when the address names no port, such as
        ``"auto"``: nothing to tell)
    """
    host, _, port = address.removeprefix("ray://").rpartition(":")
    if not host or not port.isdigit():
        return True
    try:
        with socket.create_connection((host, int(port)), timeout=timeout):
            return True
    except OSError:
        return False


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
            # Asked first: where no cluster listens, ray.init retries for minutes and then blames its tokens.
            if not answers(address):
                raise SamplingError(
                    f"No Ray cluster answers at {address} (nothing accepts connections there): start one there "
                    "(`ray start --head`) or give the address of one as sampler_kwargs['ray_address']"
                )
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
