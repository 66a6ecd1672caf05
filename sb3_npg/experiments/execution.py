"""
Running a grid: each run is a zoo training subprocess then an evaluation subprocess, in its own folder, finished
by a completion marker; runs go to a local thread pool (default) or to Ray tasks (``--ray-address``).

Resume: ``run.json``, the marker, is written atomically after the model, the TensorBoard events and the evaluation
are saved. A run whose marker is present, readable, made by the same spec and whose files are intact is skipped.
An unfinished run of the same spec (``spec.json``) goes on where it stopped: a trained model of the full budget is
only evaluated, and otherwise the training continues from its newest intact checkpoint (the zoo's ``--save-freq``
checkpoints, every ``save_freq`` steps, rounded to whole iterations so that the TensorBoard steps of the parts
line up; see :func:`newest_checkpoint`) with ``-i`` for the steps left, in a new zoo folder of the run (listed in
``continuations.json``); the step count and the TensorBoard curve go on from the checkpoint and the first part's
files are kept. A continued run has made one update fewer per continuation than an uninterrupted one (a
checkpoint is written at the end of a rollout, before the update on it) and reseeds its envs, so its numbers are
not bit-identical to an uninterrupted run's.
A finished run whose spec differs only in its evaluations (another ``--eval-episodes``, an evaluation added to its
experiment), or that lacks files of its evaluations (``evaluation.json``, ``race.csv``, ...: derived, rewritten), is
"unevaluated": it is evaluated again, with its model kept; only the evaluations it lacks when its evaluation
settings are the same (see :func:`pending_evaluations`), every one otherwise.
A folder that got as far as its evaluation (``evaluation.json`` or ``run.json`` present) whose marker, model or
TensorBoard events are not intact is "damaged": it is never deleted; the runner refuses it, or with
``--redo-damaged`` moves it to ``<runs folder>/damaged/`` and trains the run again. Any other existing run folder
(interrupted or crashed before its evaluation with no checkpoint to continue from, or made by another spec) is
deleted and the run starts again.

One runner at a time per runs folder (``<out>/<experiment>/.lock``, a ``filelock`` lock); SIGINT, SIGTERM and
SIGHUP stop the runner and the trainings it started. A runner that ends otherwise (SIGKILL, a crash) takes its
trainings and evaluations with it: each watches a pipe from the runner (:mod:`sb3_npg.experiments.lifeline`).
"""

from __future__ import annotations

import dataclasses
import json
import os
import pickle
import platform
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
import zipfile
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ThreadPoolExecutor, as_completed
from contextlib import contextmanager
from dataclasses import dataclass
from datetime import UTC, datetime
from importlib import metadata
from pathlib import Path
from typing import Any

from filelock import FileLock, Timeout

from sb3_npg.experiments import lifeline
from sb3_npg.experiments.evaluations import get_evaluation
from sb3_npg.experiments.grid import RunSpec
from sb3_npg.experiments.layout import (
    CONTINUATIONS_FILE,
    DAMAGED_FOLDER,
    EVALUATE_LOG,
    EVALUATION_FILE,
    LOCK_FILE,
    MARKER_FILE,
    PREVIOUS_EVALUATIONS_FOLDER,
    RESUME_FOLDER,
    SPEC_FILE,
    TENSORBOARD_FOLDER,
    checkpoints,
    event_folder,
    model_path,
    next_zoo_folder,
    read_continuations,
    read_marker,
    training_log,
    write_json,
)

#: Default checkpoint frequency of the runner, in environment steps (a few minutes of one core's training).
SAVE_FREQ = 500_000
#: The signals that stop the runner (SIGINT too); its exit status is 128 + the signal's number.
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
PACKAGES = ("sb3-npg", "stable-baselines3", "sb3-contrib", "rl_zoo3", "gymnasium", "mujoco", "torch", "numpy")

# Local execution: the live subprocesses, so that an interrupt can stop them.
_live: set[subprocess.Popen] = set()
_live_lock = threading.Lock()
_stopping = threading.Event()


class RunInterrupted(Exception):
    """The runner was interrupted while this run was in progress."""


class Stopped(KeyboardInterrupt):
    """
    A stop signal reached the runner.

    :param signum: the signal
    """

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


class RunnerBusy(RuntimeError):
    """Another runner holds the runs folder's lock."""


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


@contextmanager
def lock_runs(folder: str | Path) -> Iterator[None]:
    """
    Hold the lock of a runs folder (created if missing) for the block.

    :param folder: the runs folder, ``<out>/<experiment>``
    :raise RunnerBusy: if another runner holds it
    """
    Path(folder).mkdir(parents=True, exist_ok=True)
    lock = FileLock(Path(folder) / LOCK_FILE)
    try:
        lock.acquire(timeout=0)
    except Timeout:
        raise RunnerBusy(f"Another runner is using {folder} (it holds {lock.lock_file}); wait for it to end") from None
    try:
        yield
    finally:
        lock.release()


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


def model_damage(path: Path) -> str | None:
    """
    Check an SB3 model file: its zip opens, every member passes its CRC check and its ``data`` member (the model's
    attributes) is readable JSON. The last check matters: SB3 stores ``policy.pth`` and the other torch files
    uncompressed, and they are zip archives too, so a model cut short often still opens, as the archive it was cut in.

    :param path: the model's ``.zip``
    :return: what is wrong with it, or ``None`` when it is intact
    """
    if not path.is_file():
        return "missing"
    try:
        with zipfile.ZipFile(path) as archive:
            bad = archive.testzip()
            if bad is not None:
                return f"damaged (its member {bad} fails its CRC check)"
            if "data" not in archive.namelist():
                return "damaged (no 'data' member: cut short, or not an SB3 model)"
            data = json.loads(archive.read("data"))
    except Exception as error:  # a damaged zip raises many kinds of errors (BadZipFile, EOFError, zlib.error, ...)
        return f"damaged ({type(error).__name__}: {error})"
    if not isinstance(data, dict):
        return "damaged (its 'data' member is not an SB3 model's attributes)"
    return None


def _saved_num_timesteps(path: Path) -> int | None:
    """:return: the step count saved in an SB3 model file, or ``None`` when the file is missing or damaged"""
    if model_damage(path) is not None:
        return None
    try:
        with zipfile.ZipFile(path) as archive:
            return int(json.loads(archive.read("data"))["num_timesteps"])
    except (KeyError, ValueError, TypeError):
        return None


def _loadable_pickle(path: Path) -> bool:
    try:
        with open(path, "rb") as file:
            pickle.load(file)
    except Exception:  # a truncated or damaged pickle raises many kinds of errors
        return False
    return True


def checkpoint_freq(spec: RunSpec, save_freq: int) -> int:
    """
    :param spec: the run
    :param save_freq: the wanted checkpoint frequency in steps (not positive: no checkpoints)
    :return: it rounded up to whole training iterations (``n_steps * n_envs``), so that a checkpoint's step count
        is one at which the training logs; ``-1`` for none
    """
    if save_freq <= 0:
        return -1
    rollout = spec.rollout_steps() or 1
    return -(-save_freq // rollout) * rollout


def newest_checkpoint(spec: RunSpec, run_dir: Path) -> tuple[Path, Path | None, int] | None:
    """
    The checkpoint a run continues from: the zoo's newest ``rl_model_<steps>_steps.zip`` in any of the run's zoo
    folders, below the budget, whose zip is intact and, for a normalized run, whose
    ``rl_model_vecnormalize_<steps>_steps.pkl`` loads; a damaged newest one falls back to the one before.

    :param spec: the run
    :param run_dir: the run's folder
    :return: ``(model, VecNormalize statistics or None, steps)``, or ``None`` when there is none
    """
    for steps, path, statistics in checkpoints(run_dir, spec):
        if not 0 < steps < spec.n_timesteps or _saved_num_timesteps(path) != steps:
            continue
        if not spec.normalized():
            return path, None, steps
        if _loadable_pickle(statistics):
            return path, statistics, steps
    return None


def prepare_continuation(spec: RunSpec, run_dir: Path, checkpoint: tuple[Path, Path | None, int]) -> Path:
    """
    Lay out a checkpoint the way ``-i/--trained-agent`` reads it: the model in ``<run>/resume/`` and its
    VecNormalize statistics as ``<run>/resume/<env>/vecnormalize.pkl`` (where the zoo looks, beside the model);
    record the coming zoo folder and its first step in ``continuations.json``.

    :param spec: the run
    :param run_dir: the run's folder
    :param checkpoint: :func:`newest_checkpoint`'s answer
    :return: the model file to pass to ``-i``
    """
    model, statistics, steps = checkpoint
    staging = run_dir / RESUME_FOLDER
    if staging.exists():
        shutil.rmtree(staging)
    (staging / spec.env_id).mkdir(parents=True)
    shutil.copyfile(model, staging / model.name)
    if statistics is not None:
        shutil.copyfile(statistics, staging / spec.env_id / "vecnormalize.pkl")
    folder = next_zoo_folder(run_dir, spec)
    # A continuation that failed before the zoo made its folder is replaced by this one.
    entries = [entry for entry in read_continuations(run_dir) if entry["folder"] != folder]
    entries.append({"folder": folder, "from_step": steps, "checkpoint": str(model.relative_to(run_dir))})
    write_json(run_dir / CONTINUATIONS_FILE, entries)
    return staging / model.name


def _same_training(spec: RunSpec, run_dir: Path) -> bool:
    """:return: whether the run folder's ``spec.json`` trains the same model as ``spec`` (:meth:`RunSpec.training`)"""
    try:
        with open(run_dir / SPEC_FILE) as file:
            return RunSpec.from_dict(json.load(file)).training() == spec.training()
    except (OSError, ValueError, TypeError):
        return False


def _marker_spec(marker: dict[str, Any] | None) -> RunSpec | None:
    try:
        return RunSpec.from_dict(marker["spec"])  # type: ignore[index]
    except (TypeError, ValueError, KeyError, AttributeError):
        return None


def _evaluation_settings(spec: RunSpec) -> RunSpec:
    """:return: ``spec`` without the evaluations it names (``robustness_env`` follows from them)"""
    return dataclasses.replace(spec, evaluations=(), robustness_env=None)


def pending_evaluations(spec: RunSpec, run_dir: Path) -> tuple[str, ...]:
    """
    The evaluations of ``spec`` that a run folder still needs once its model is trained.

    :param spec: the run
    :param run_dir: its folder
    :return: every evaluation of ``spec``, unless the folder holds a finished run (``run.json``) with the same
        training and evaluation settings (``--eval-episodes``, ...) and an ``evaluation.json``: then those that
        ``evaluation.json`` does not list as ``evaluated`` (one written before it listed them: those of the marker's
        spec) or whose files are missing
    """
    finished = _marker_spec(read_marker(run_dir))
    if finished is None or _evaluation_settings(finished) != _evaluation_settings(spec):
        return spec.evaluations
    try:
        with open(run_dir / EVALUATION_FILE) as file:
            evaluation = json.load(file)
        done = set(evaluation.get("evaluated", finished.evaluations))
    except (OSError, ValueError, TypeError, AttributeError):  # missing or unreadable: derived, evaluated again
        return spec.evaluations
    return tuple(
        name
        for name in spec.evaluations
        if name not in done or not all((run_dir / file).is_file() for file in get_evaluation(name).files)
    )


def run_damage(run_dir: Path) -> str | None:
    """
    What is damaged in a run folder that got as far as its evaluation. Missing evaluation files are not damage:
    they are derived from the model, and the run is evaluated again (:func:`pending_evaluations`).

    :param run_dir: the run's folder
    :return: what is wrong (``"its model ... is damaged (...)"``, ...), or ``None`` when the run is intact or did
        not get that far (no ``run.json`` nor ``evaluation.json``)
    """
    finished = _marker_spec(read_marker(run_dir))
    if finished is None:
        if (run_dir / MARKER_FILE).exists():
            return f"its marker {run_dir / MARKER_FILE} is damaged (not a readable run marker)"
        if (run_dir / EVALUATION_FILE).exists():
            return f"it has an {EVALUATION_FILE} but no {MARKER_FILE}"
        return None
    model = model_path(run_dir, finished)
    damage = model_damage(model)
    if damage is not None:
        return f"its model {model} is {damage}"
    if event_folder(run_dir) is None:
        return f"it has no TensorBoard events under {run_dir / TENSORBOARD_FOLDER}"
    try:
        for name in finished.evaluations:
            get_evaluation(name)
    except ValueError as error:  # an evaluation this version does not have
        return f"its marker names an evaluation this version does not have ({error})"
    return None


def run_state(spec: RunSpec, out: str | Path) -> str:
    """
    Where a run stands.

    :param spec: the run
    :param out: the results folder
    :return: ``"done"`` (finished, intact), ``"missing"`` (no folder), ``"incomplete"`` (interrupted or failed
        before its evaluation: to redo), ``"unevaluated"`` (finished, intact, with other evaluation settings or
        without some of its evaluation files: to evaluate again, see :func:`pending_evaluations`), ``"damaged"``
        (it got to its evaluation, but the marker, the model or the events are damaged, see :func:`run_damage`:
        never deleted) or ``"different"`` (finished with another spec, e.g. another budget)
    """
    run_dir = spec.folder(out)
    if not run_dir.exists():
        return "missing"
    if run_damage(run_dir) is not None:
        return "damaged"
    finished = _marker_spec(read_marker(run_dir))
    if finished is None:
        return "incomplete"
    if finished.training() != spec.training():
        return "different"
    return "done" if finished == spec and not pending_evaluations(spec, run_dir) else "unevaluated"


def keep_previous_evaluation(run_dir: Path) -> Path:
    """
    Copy a finished run's evaluation (every file at the top of its folder: ``run.json``, ``evaluation.json``,
    ``spec.json``, the evaluations' tables, the logs) to ``<run>/previous_evaluations/<UTC time>/`` before it is
    evaluated again, so that a finished result is never overwritten. A copy, not a move: the run stays finished if
    the new evaluation is interrupted.

    :param run_dir: the run's folder
    :return: the folder the files were copied to
    """
    stamp = datetime.now(UTC).strftime("%Y%m%dT%H%M%S")
    target = run_dir / PREVIOUS_EVALUATIONS_FOLDER / stamp
    target.mkdir(parents=True, exist_ok=False)
    for path in run_dir.iterdir():
        if path.is_file():
            shutil.copy2(path, target / path.name)
    return target


def move_aside(spec: RunSpec, out: str | Path) -> Path:
    """
    Move a damaged run folder to ``<runs folder>/damaged/<run id>-<UTC time>`` (nothing is deleted).

    :param spec: the run
    :param out: the results folder
    :return: where it is now
    """
    run_dir = spec.folder(out)
    stamp = datetime.now(UTC).strftime("%Y%m%dT%H%M%S")
    target = run_dir.parent / DAMAGED_FOLDER / f"{spec.run_id}-{stamp}"
    index = 1
    while target.exists():
        index += 1
        target = run_dir.parent / DAMAGED_FOLDER / f"{spec.run_id}-{stamp}-{index}"
    target.parent.mkdir(parents=True, exist_ok=True)
    run_dir.rename(target)
    return target


def _run_logged(command: Sequence[str], log: Path, env: dict[str, str]) -> int:
    """Run ``command`` with its output in ``log``; an exception here (interrupt, Ray cancel) stops it."""
    with open(log, "w") as file:
        file.write("$ " + " ".join(command) + "\n")
        file.flush()
        # The child stops itself when this process ends, even by SIGKILL (see sb3_npg.experiments.lifeline).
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
    How to (go on) training an unfinished run, after clearing what cannot be continued.

    :return: the command and its log, or ``None`` when a model of the full budget is saved (only to evaluate)
    """
    save_freq = checkpoint_freq(spec, save_freq)
    if run_dir.exists() and _same_training(spec, run_dir):
        write_json(run_dir / SPEC_FILE, spec.to_dict())  # the evaluation reads its settings there
        trained = _saved_num_timesteps(model_path(run_dir, spec))
        if trained is not None and trained >= spec.n_timesteps:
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
    if state == "different":
        return vars(RunResult(spec.run_id, "failed", message=f"{spec.folder(out)} holds a run with another spec"))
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
