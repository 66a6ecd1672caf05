"""
Running a grid: each run is a zoo training subprocess then an evaluation subprocess, in its own folder, finished
by a completion marker; runs go to a local thread pool (default) or to Ray tasks (``--ray-address``). What a run
folder holds and how an interrupted run goes on: :mod:`~sb3_npg.experiments.resume`.

SIGINT, SIGTERM and SIGHUP stop the runner and the trainings it started. A runner that ends otherwise (SIGKILL, a
crash) takes its trainings and evaluations with it: each watches a pipe from the runner
(:mod:`sb3_npg.lifeline`).
"""

from __future__ import annotations

import json
import os
import platform
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ThreadPoolExecutor, as_completed
from contextlib import contextmanager
from dataclasses import dataclass
from datetime import UTC, datetime
from importlib import metadata
from pathlib import Path
from typing import Any

from sb3_npg import lifeline
from sb3_npg.experiments.evaluations import get_evaluation
from sb3_npg.experiments.layout import (
    EVALUATE_LOG,
    EVALUATION_FILE,
    MARKER_FILE,
    SPEC_FILE,
    read_continuations,
    training_log,
    write_json,
)
from sb3_npg.experiments.resume import (
    checkpoint_freq,
    keep_previous_evaluation,
    newest_checkpoint,
    pending_evaluations,
    prepare_continuation,
    run_state,
    same_training,
    trained,
    training_differences,
)
from sb3_npg.experiments.spec import RunSpec

#: Default checkpoint frequency of the runner, in environment steps (a few minutes of one core's training).
SAVE_FREQ = 500_000
#: The signals that stop the runner (SIGINT too); its exit status is 128 + the signal's number.
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
PACKAGES = ("sb3-npg", "stable-baselines3", "sb3-contrib", "rl_zoo3", "gymnasium", "mujoco", "torch", "numpy")

# Local execution: the live subprocesses, so that an interrupt can stop them.
_live: set[subprocess.Popen] = set()
_live_lock = threading.Lock()
_stopping = threading.Event()


class Stopped(KeyboardInterrupt):
    """
    A stop signal reached the runner.

    :param signum: the signal
    """

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


class RayUnreachable(ConnectionError):
    """No Ray cluster answers at the address given."""


def check_ray_address(address: str, timeout: float = 10.0) -> None:
    """
    Check that something listens at a Ray address before ``ray.init``, which waits for minutes on an address where
    no cluster is (``"auto"`` is left to Ray, which reads the local cluster's address).

    :param address: ``"host:port"``, ``"ray://host:port"`` or ``"auto"``
    :param timeout: seconds to wait for the connection
    :raise RayUnreachable: when nothing accepts a connection there
    """
    if address == "auto":
        return
    host, separator, port = address.removeprefix("ray://").rpartition(":")
    if not separator or not host or not port.isdigit():
        raise RayUnreachable(f"--ray-address {address!r} is not 'host:port' (e.g. 10.0.0.1:6379) nor 'auto'")
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=timeout).close()
    except OSError as error:
        raise RayUnreachable(
            f"No Ray cluster answers at {address} ({error.strerror or error}): start one there (`ray start --head "
            f"--port {port}` on that machine) or pass the address of its head node"
        ) from None


@contextmanager
def stop_on_signals() -> Iterator[None]:
    """
    Turn the first of :data:`STOP_SIGNALS` into :class:`Stopped` (a ``KeyboardInterrupt``) in the main thread, so
    that the runner stops its trainings; later signals are ignored while it does.
    """

    def handler(signum: int, frame: Any) -> None:
        for number in STOP_SIGNALS:
            signal.signal(number, lambda *_: None)  # not SIG_IGN: children would inherit it
        raise Stopped(signum)

    previous = {number: signal.signal(number, handler) for number in STOP_SIGNALS}
    try:
        yield
    finally:
        for number, action in previous.items():
            signal.signal(number, action)


@dataclass
class RunResult:
    """
    The outcome of one run.

    :param run_id: the run's id
    :param status: ``"done"``, ``"skipped"``, ``"failed"`` or ``"interrupted"``
    :param wall_s: seconds spent (0 when skipped)
    :param message: what failed, with the log to read
    """

    run_id: str
    status: str
    wall_s: float = 0.0
    message: str = ""


def versions() -> dict[str, str]:
    """:return: Python and package versions"""
    found = {"python": platform.python_version()}
    for package in PACKAGES:
        try:
            found[package] = metadata.version(package)
        except metadata.PackageNotFoundError:
            found[package] = "not installed"
    return found


def _run_logged(command: Sequence[str], log: Path, env: dict[str, str]) -> int:
    """Run ``command`` with its output in ``log``; an exception here (interrupt, Ray cancel) stops it."""
    with open(log, "w") as file:
        file.write("$ " + " ".join(command) + "\n")
        file.flush()
        # The child stops itself when this process ends, even by SIGKILL (see sb3_npg.lifeline).
        process, lifeline_end = lifeline.spawn(command, env, file)
        with _live_lock:
            _live.add(process)
        try:
            if _stopping.is_set():  # the runner began stopping while this one started: stopped below
                return -signal.SIGTERM
            return process.wait()
        finally:
            if process.poll() is None:
                process.terminate()
                try:
                    process.wait(timeout=lifeline.GRACE_S)
                except subprocess.TimeoutExpired:
                    process.kill()
                    process.wait()
            os.close(lifeline_end)
            with _live_lock:
                _live.discard(process)


def _training_command(spec: RunSpec, out: str, run_dir: Path, save_freq: int) -> tuple[list[str], Path] | None:
    """
    How to (go on) training an unfinished run of this spec (:func:`~sb3_npg.experiments.resume.run_state` not
    ``"different"``), after clearing what cannot be continued.

    :return: the command and its log, or ``None`` when a model of the full budget is saved (only to evaluate; see
        :func:`~sb3_npg.experiments.resume.trained`)
    """
    save_freq = checkpoint_freq(spec, save_freq)
    if run_dir.exists() and same_training(spec, run_dir):
        write_json(run_dir / SPEC_FILE, spec.to_dict())  # the evaluation reads its settings there
        if trained(spec, run_dir):
            return None
        checkpoint = newest_checkpoint(spec, run_dir)
        if checkpoint is not None:
            agent = prepare_continuation(spec, run_dir, checkpoint)
            log = training_log(run_dir, checkpoint[2])
            return spec.command(out, save_freq=save_freq, continue_from=(agent, checkpoint[2])), log
    if run_dir.exists():
        shutil.rmtree(run_dir)
    run_dir.mkdir(parents=True)
    write_json(run_dir / SPEC_FILE, spec.to_dict())
    return spec.command(out, save_freq=save_freq), training_log(run_dir)


def execute_run(spec_data: dict[str, Any], out: str, save_freq: int = SAVE_FREQ) -> dict[str, Any]:
    """
    Train and evaluate one run unless it is done, continuing an interrupted one from its newest checkpoint; the
    unit of work of both executors (a Ray task too).

    :param spec_data: :meth:`RunSpec.to_dict` of the run
    :param out: the results folder (absolute, shared by all Ray nodes)
    :param save_freq: a checkpoint every this many steps (rounded up to whole iterations; not positive: none)
    :return: :class:`RunResult` as a dict
    """
    spec = RunSpec.from_dict(spec_data)
    state = run_state(spec, out)
    if state == "done":
        return vars(RunResult(spec.run_id, "skipped"))
    if state == "different":  # never overwritten
        differences = training_differences(spec, spec.folder(out))
        message = f"{spec.folder(out)} holds a run with other settings ({differences}); it is kept"
        return vars(RunResult(spec.run_id, "failed", message=message))
    if state == "damaged":
        return vars(RunResult(spec.run_id, "failed", message=f"{spec.folder(out)} holds a damaged finished run"))
    if _stopping.is_set():
        return vars(RunResult(spec.run_id, "interrupted"))
    run_dir = spec.folder(out)
    pending = spec.evaluations
    if state == "unevaluated":
        pending = pending_evaluations(spec, run_dir)
        kept = keep_previous_evaluation(run_dir)
        if pending == spec.evaluations:
            print(f"{spec.run_id}: evaluated again, its model kept; the previous evaluation is kept in {kept}")
        else:  # the same settings: the other evaluations and their files are kept
            what = f"evaluating {', '.join(pending)}, the others kept" if pending else "nothing to evaluate"
            print(f"{spec.run_id}: {what}; the previous evaluation is kept in {kept}")
    training = _training_command(spec, out, run_dir, save_freq)
    evaluate = [sys.executable, "-m", "sb3_npg.experiments", "evaluate", str(run_dir.resolve())]
    if training is not None:  # a new model: every evaluation
        pending = spec.evaluations
    elif pending != spec.evaluations:
        evaluate += ["--evaluations", *pending]
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "HF_HUB_OFFLINE": "1"}
    env.setdefault("MUJOCO_GL", "egl")
    start = time.time()
    started_at = datetime.now(UTC).isoformat(timespec="seconds")
    steps = [training] if training is not None else []
    if training is not None or pending or not (run_dir / EVALUATION_FILE).is_file():
        steps.append((evaluate, run_dir / EVALUATE_LOG))
    for command, log in steps:
        if _stopping.is_set():
            return vars(RunResult(spec.run_id, "interrupted", time.time() - start))
        code = _run_logged(command, log, env)
        if _stopping.is_set():
            return vars(RunResult(spec.run_id, "interrupted", time.time() - start))
        if code != 0:
            return vars(RunResult(spec.run_id, "failed", time.time() - start, f"exit code {code}, see {log}"))
    with open(run_dir / EVALUATION_FILE) as file:
        evaluation = json.load(file)
    marker: dict[str, Any] = {
        "spec": spec.to_dict(),
        "command": spec.shell_command(out),
        "started": started_at,
        "finished": datetime.now(UTC).isoformat(timespec="seconds"),
        "wall_s": round(time.time() - start, 1),
        "host": platform.node(),
        "versions": versions(),
        "num_timesteps": evaluation["num_timesteps"],
    }
    for name in spec.evaluations:
        summary = get_evaluation(name).marker
        marker |= summary(evaluation) if summary is not None else {}
    marker["continued_from"] = [entry["from_step"] for entry in read_continuations(run_dir)]
    write_json(run_dir / MARKER_FILE, marker)
    return vars(RunResult(spec.run_id, "done", time.time() - start))


Reporter = Callable[[RunResult, int, int], None]


def _print_result(result: RunResult, index: int, total: int) -> None:
    detail = f" ({result.wall_s:.0f} s)" if result.wall_s else ""
    message = f": {result.message}" if result.message else ""
    print(f"[{index}/{total}] {result.status} {result.run_id}{detail}{message}", flush=True)


def _stop_live() -> None:
    _stopping.set()
    with _live_lock:
        processes = list(_live)
    for process in processes:
        if process.poll() is None:
            process.terminate()


def run_local(
    specs: Sequence[RunSpec],
    out: str | Path,
    workers: int,
    report: Reporter = _print_result,
    save_freq: int = SAVE_FREQ,
) -> list[RunResult]:
    """
    Run the grid on this machine, ``workers`` runs at a time (each run uses one thread).

    :param specs: the runs
    :param out: the results folder
    :param workers: runs in parallel
    :param report: called with each finished run's result
    :param save_freq: checkpoint every this many steps, to continue from after an interruption (0: none)
    :return: the results, in order of completion
    """
    out = str(Path(out).resolve())
    _stopping.clear()
    results: list[RunResult] = []
    executor = ThreadPoolExecutor(max_workers=max(1, workers))
    try:
        futures = [executor.submit(execute_run, spec.to_dict(), out, save_freq) for spec in specs]
        for future in as_completed(futures):
            result = RunResult(**future.result())
            results.append(result)
            report(result, len(results), len(specs))
    except KeyboardInterrupt:
        _stop_live()
        executor.shutdown(wait=True, cancel_futures=True)
        raise
    executor.shutdown()
    return results


def run_ray(
    specs: Sequence[RunSpec],
    out: str | Path,
    address: str,
    report: Reporter = _print_result,
    save_freq: int = SAVE_FREQ,
) -> list[RunResult]:
    """
    Run the grid as Ray tasks (one CPU each) on the cluster at ``address``. Every node needs this package installed
    and ``out`` on a filesystem they share.

    :param specs: the runs
    :param out: the results folder
    :param address: the cluster's address (``ray.init(address=...)``: ``"host:port"`` or ``"auto"``)
    :param report: called with each finished run's result
    :param save_freq: checkpoint every this many steps, to continue from after an interruption (0: none)
    :return: the results, in order of completion
    """
    check_ray_address(address)
    import ray

    out = str(Path(out).resolve())
    try:
        ray.init(address=address, include_dashboard=False, log_to_driver=False)
    except ConnectionError as error:  # Ray's own errors (ray.exceptions.RayError) are ConnectionErrors here
        raise RayUnreachable(f"Could not join the Ray cluster at {address}: {error}") from None
    task = ray.remote(num_cpus=1, max_retries=0)(execute_run)
    results: list[RunResult] = []
    try:
        pending = [task.remote(spec.to_dict(), out, save_freq) for spec in specs]
        try:
            while pending:
                done, pending = ray.wait(pending, num_returns=1)
                result = RunResult(**ray.get(done[0]))
                results.append(result)
                report(result, len(results), len(specs))
        except KeyboardInterrupt:
            for reference in pending:
                ray.cancel(reference)
            raise
    finally:
        ray.shutdown()
    return results
