"""Sampling workers in local processes (:class:`ProcessSampler`), one ``Pipe`` each."""

import contextlib
import multiprocessing as mp
import signal
import time
import traceback
from collections.abc import Sequence
from multiprocessing.connection import Connection, wait
from typing import Any

import torch as th

from sb3_npg.rollout import Segment
from sb3_npg.sampling.transport import DEFAULT_TIMEOUT, Sampler, SampleRequest, SamplingError
from sb3_npg.sampling.workers import SegmentWorker, WorkerSetup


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
