"""
The state of a run folder, and resuming it: the lock of a runs folder, the checks of what a run folder holds
(finished, intact, damaged, made with other settings) and the continuation of an interrupted training from its
newest checkpoint.

``run.json``, the marker, is written atomically after the model, the TensorBoard events and the evaluation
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
``--redo-damaged`` moves it to ``<runs folder>/damaged/`` and trains the run again. A folder whose run, finished or
interrupted, was made with another training (budget, params, ...: its ``run.json`` or ``spec.json``) is
"different": never deleted, the runner refuses it and names the settings that differ. Any other existing run folder
(interrupted or crashed before its evaluation with no checkpoint to continue from, or without a readable
``spec.json``) is deleted and the run starts again.

One runner at a time per runs folder (``<out>/<experiment>/.lock``, a ``filelock`` lock).
"""

from __future__ import annotations

import dataclasses
import json
import pickle
import shutil
from collections.abc import Iterator
from contextlib import contextmanager
from datetime import UTC, datetime
from pathlib import Path

from filelock import FileLock, Timeout

from sb3_npg.experiments.clock import clock_spent
from sb3_npg.experiments.evaluations import get_evaluation
from sb3_npg.experiments.layout import (
    CONTINUATIONS_FILE,
    DAMAGED_FOLDER,
    EVALUATION_FILE,
    LOCK_FILE,
    MARKER_FILE,
    PREVIOUS_EVALUATIONS_FOLDER,
    RESUME_FOLDER,
    SPEC_FILE,
    TENSORBOARD_FOLDER,
    checkpoints,
    event_files,
    event_folder,
    events_damage,
    model_damage,
    model_path,
    next_zoo_folder,
    read_continuations,
    read_marker,
    saved_num_timesteps,
    write_json,
)
from sb3_npg.experiments.spec import RunSpec


class RunnerBusy(RuntimeError):
    """Another runner holds the runs folder's lock."""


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
        if not 0 < steps < spec.n_timesteps or saved_num_timesteps(path) != steps:
            continue
        if not spec.normalized():
            return path, None, steps
        if _loadable_pickle(statistics):
            return path, statistics, steps
    return None


def trained(spec: RunSpec, run_dir: Path) -> bool:
    """
    :param spec: the run
    :param run_dir: its folder
    :return: whether its saved model finished the training: ``n_timesteps`` steps, or, for a clocked run, its clock
        past ``clock_s`` (:func:`~sb3_npg.experiments.clock.clock_spent`)
    """
    steps = saved_num_timesteps(model_path(run_dir, spec))
    if steps is None:
        return False
    return steps >= spec.n_timesteps or (spec.clock_s is not None and clock_spent(run_dir, spec.clock_s, steps))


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


def started_spec(run_dir: Path) -> RunSpec | None:
    """
    :param run_dir: a run's folder
    :return: the spec its ``spec.json`` holds (written when the run started), or ``None`` when missing or unreadable
    """
    try:
        with open(run_dir / SPEC_FILE) as file:
            return RunSpec.from_dict(json.load(file))
    except (OSError, ValueError, TypeError):
        return None


def same_training(spec: RunSpec, run_dir: Path) -> bool:
    """:return: whether the run folder's ``spec.json`` trains the same model as ``spec`` (:meth:`RunSpec.training`)"""
    started = started_spec(run_dir)
    return started is not None and started.training() == spec.training()


def _setting(spec: RunSpec, name: str) -> str:
    value = getattr(spec, name)
    if name == "params":
        return " ".join(f"{key}:{expression}" for key, expression in value) or "none"
    return str(value)


def training_differences(spec: RunSpec, run_dir: Path) -> str:
    """
    :param spec: the run this command makes
    :param run_dir: its folder, holding a run (finished or not) made with another training
    :return: the training settings that differ, e.g. ``"n_timesteps 200000 in the folder, 300000 here"``
    """
    made = finished_spec(run_dir) or started_spec(run_dir)
    if made is None:
        return "its spec is unreadable"
    theirs, ours = made.training(), spec.training()
    names = [
        field.name for field in dataclasses.fields(RunSpec) if getattr(theirs, field.name) != getattr(ours, field.name)
    ]
    return "; ".join(f"{name} {_setting(theirs, name)} in the folder, {_setting(ours, name)} here" for name in names)


def finished_spec(run_dir: Path) -> RunSpec | None:
    """
    :param run_dir: a run's folder
    :return: the spec of the finished run its marker ``run.json`` names, or ``None`` when the marker is missing or
        unreadable
    """
    try:
        return RunSpec.from_dict(read_marker(run_dir)["spec"])  # type: ignore[index]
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
    finished = finished_spec(run_dir)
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
    finished = finished_spec(run_dir)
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
    for events in event_files(run_dir):
        damage = events_damage(events)
        if damage is not None:
            return f"its TensorBoard events {events} are {damage}"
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
        never deleted) or ``"different"`` (finished, or started and interrupted, with another training, e.g.
        another budget or other params: never deleted, see :func:`training_differences`)
    """
    run_dir = spec.folder(out)
    if not run_dir.exists():
        return "missing"
    if run_damage(run_dir) is not None:
        return "damaged"
    finished = finished_spec(run_dir)
    if finished is None:  # interrupted or failed: to continue, unless another training started there
        started = started_spec(run_dir)
        return "different" if started is not None and started.training() != spec.training() else "incomplete"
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
