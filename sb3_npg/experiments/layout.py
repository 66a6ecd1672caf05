"""
The layout of a results folder, the one place that knows it::

    <out>/<runs folder>/.lock                         one runner at a time (execution)
    <out>/<runs folder>/damaged/<run id>-<time>/      damaged runs moved aside by --redo-damaged
    <out>/<runs folder>/<run id>/                     one run (see RunSpec.run_id)
        spec.json                                     the spec, written when the run starts
        train.log, train.from<steps>.log, evaluate.log
        <algo>/<env>_1/                               the zoo's folder: <env>.zip, <env>/vecnormalize.pkl,
                                                      *.monitor.csv, rl_model_<steps>_steps.zip checkpoints
        <algo>/<env>_2/, ...                          continuations from a checkpoint (continuations.json)
        resume/                                       the checkpoint a continuation reads (-i)
        tb/<env>/<ALGO>_1/events.out.tfevents.*       TensorBoard events (final/* scalars added by the evaluation)
        evaluation.json                               the evaluation: each evaluation's entries
        robustness.csv, getup.csv, race.csv           the files of the evaluations that write some
        clock.csv, clock_checkpoints.json             a clocked run's evaluations during training, its clock at
                                                      each checkpoint (sb3_npg.experiments.clock)
        run.json                                      the completion marker, written last
    <out>/<runs folder>/env_steps.json                a clocked experiment's plain env.step loop, per task
    <out>/report/                                     the reports
"""

from __future__ import annotations

import json
import os
import re
import zipfile
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from sb3_npg.model_files import model_damage

SPEC_FILE = "spec.json"
EVALUATION_FILE = "evaluation.json"
ROBUSTNESS_FILE = "robustness.csv"
#: The race evaluation's learning curve: one row per checkpoint of the training and one for the final model.
RACE_FILE = "race.csv"
#: A clocked run's evaluations during training, one row each (:mod:`sb3_npg.experiments.clock`).
CLOCK_FILE = "clock.csv"
#: A clocked run's training clock at each of its checkpoints, to continue from.
CLOCK_CHECKPOINTS_FILE = "clock_checkpoints.json"
#: In a runs folder: the steps per second of a plain ``env.step`` loop on each task, measured by ``run``.
ENV_STEPS_FILE = "env_steps.json"
#: Written by the runner when it continues a run from a checkpoint (see :func:`training_parts`).
CONTINUATIONS_FILE = "continuations.json"
MARKER_FILE = "run.json"
TRAIN_LOG = "train.log"
EVALUATE_LOG = "evaluate.log"
TENSORBOARD_FOLDER = "tb"
RESUME_FOLDER = "resume"
LOCK_FILE = ".lock"
#: Where ``--redo-damaged`` moves damaged run folders, under the runs folder.
DAMAGED_FOLDER = "damaged"
#: In a run folder: earlier evaluations, kept when a finished run is evaluated again (``<UTC time>/``).
PREVIOUS_EVALUATIONS_FOLDER = "previous_evaluations"
REPORT_FOLDER = "report"
#: The zoo's ``--save-freq`` checkpoints (``CheckpointCallback``'s names).
CHECKPOINT = re.compile(r"rl_model_(\d+)_steps\.zip")


class ZooRun(Protocol):
    """What the layout reads of a run's spec (:class:`~sb3_npg.experiments.spec.RunSpec`): the zoo's folder names."""

    @property
    def algo(self) -> str:
        """:return: the zoo's ``--algo``"""
        ...

    @property
    def env_id(self) -> str:
        """:return: the env id"""
        ...


def run_folder(out: str | Path, runs_folder: str, run_id: str) -> Path:
    """
    :param out: the results folder
    :param runs_folder: the experiment's runs folder
    :param run_id: the run's id
    :return: the run's folder
    """
    return Path(out) / runs_folder / run_id


def training_log(run_dir: Path, from_step: int | None = None) -> Path:
    """
    :param run_dir: the run's folder
    :param from_step: the checkpoint a continuation starts from (``None``: the first training)
    :return: the log of that training
    """
    return run_dir / (TRAIN_LOG if from_step is None else f"train.from{from_step}.log")


def read_continuations(run_dir: Path) -> list[dict[str, Any]]:
    """
    :param run_dir: the run's folder
    :return: the continuations of its training, ``{"folder", "from_step", "checkpoint"}`` each, oldest first
        (none when the file is missing or unreadable)
    """
    try:
        with open(run_dir / CONTINUATIONS_FILE) as file:
            entries = json.load(file)
    except (OSError, ValueError):
        return []
    return entries if isinstance(entries, list) else []


def training_parts(run_dir: Path, spec: ZooRun) -> list[tuple[Path, int]]:
    """
    The zoo folders of a run's training: ``<run>/<algo>/<env>_1`` and, for a run continued from checkpoints, one
    more folder per continuation (``<env>_2``, ...; listed in ``continuations.json`` by the runner).

    :param run_dir: the run's folder
    :param spec: the run
    :return: ``(folder, step it started from)``, first to last
    """
    parts = [(run_dir / spec.algo / f"{spec.env_id}_1", 0)]
    for entry in read_continuations(run_dir):
        parts.append((run_dir / spec.algo / entry["folder"], int(entry["from_step"])))
    return parts


def next_zoo_folder(run_dir: Path, spec: ZooRun) -> str:
    """
    :param run_dir: the run's folder
    :param spec: the run
    :return: the folder the zoo creates for its next training in this run (as ``rl_zoo3.utils.get_latest_run_id``)
    """
    numbers = [0]
    for folder in (run_dir / spec.algo).glob(f"{spec.env_id}_*"):
        suffix = folder.name[len(spec.env_id) + 1 :]
        if folder.is_dir() and suffix.isdigit():
            numbers.append(int(suffix))
    return f"{spec.env_id}_{max(numbers) + 1}"


def model_path(run_dir: Path, spec: ZooRun) -> Path:
    """
    :param run_dir: the run's folder
    :param spec: the run
    :return: the saved model, ``<run>/<algo>/<env>_1/<env>.zip`` (the zoo's layout), or that of the last
        continuation's folder
    """
    return training_parts(run_dir, spec)[-1][0] / f"{spec.env_id}.zip"


def vecnormalize_path(run_dir: Path, spec: ZooRun) -> Path | None:
    """
    :param run_dir: the run's folder
    :param spec: the run
    :return: the VecNormalize statistics saved with the model (see
        :func:`simplepol_envs.vecnormalize.find_vecnormalize`), or ``None`` when the run has none
    """
    from simplepol_envs.vecnormalize import find_vecnormalize  # imports SB3: not for every reader of the layout

    path = find_vecnormalize(str(model_path(run_dir, spec)), spec.env_id)
    return None if path is None else Path(path)


def checkpoints(run_dir: Path, spec: ZooRun) -> list[tuple[int, Path, Path]]:
    """
    :param run_dir: the run's folder
    :param spec: the run
    :return: the zoo's checkpoints in all of the run's zoo folders, ``(steps, model, VecNormalize statistics)``
        each (the statistics file may be missing), newest first
    """
    found = []
    for path in (run_dir / spec.algo).glob(f"{spec.env_id}_*/rl_model_*_steps.zip"):
        match = CHECKPOINT.fullmatch(path.name)
        if match:
            steps = int(match.group(1))
            found.append((steps, path, path.with_name(f"rl_model_vecnormalize_{steps}_steps.pkl")))
    return sorted(found, key=lambda item: item[0], reverse=True)


def training_checkpoints(run_dir: Path, spec: ZooRun) -> list[tuple[int, Path, Path]]:
    """
    The checkpoints of the training that made the run's model: in each zoo folder of :func:`training_parts`, those
    after the step it started from and up to the step the next part started from (a continuation threw away what
    its checkpoint's part did after it).

    :param run_dir: the run's folder
    :param spec: the run
    :return: ``(steps, model, VecNormalize statistics)`` each (the statistics file may be missing), oldest first
    """
    parts = training_parts(run_dir, spec)
    found = []
    for index, (folder, start) in enumerate(parts):
        stop = parts[index + 1][1] if index + 1 < len(parts) else None
        for path in folder.glob("rl_model_*_steps.zip"):
            match = CHECKPOINT.fullmatch(path.name)
            if match and start < int(match.group(1)) and (stop is None or int(match.group(1)) <= stop):
                steps = int(match.group(1))
                found.append((steps, path, path.with_name(f"rl_model_vecnormalize_{steps}_steps.pkl")))
    return sorted(found, key=lambda item: item[0])


def event_folder(run_dir: Path) -> Path | None:
    """
    :param run_dir: the run's folder
    :return: the TensorBoard folder of the training (``<run>/tb/<env>/<ALGO>_1``), or ``None``
    """
    files = sorted((run_dir / TENSORBOARD_FOLDER).glob("*/*/events.out.tfevents.*"))
    return files[0].parent if files else None


def event_files(run_dir: Path) -> list[Path]:
    """
    :param run_dir: the run's folder
    :return: its TensorBoard event files (the training's, and those of its continuations)
    """
    return sorted((run_dir / TENSORBOARD_FOLDER).glob("*/*/events.out.tfevents.*"))


def events_damage(path: Path) -> str | None:
    """
    Check that a TensorBoard event file is whole: a sequence of TFRecords (an 8-byte length, its 4-byte checksum,
    the record, its 4-byte checksum), at least one, that ends where the file ends. An emptied file, or one cut
    short inside a record, is damaged (the checksums themselves are not checked).

    :param path: an ``events.out.tfevents.*`` file
    :return: what is wrong with it, or ``None`` when it is whole
    """
    try:
        size = path.stat().st_size
        records, offset = 0, 0
        with path.open("rb") as file:
            while offset < size:
                header = file.read(12)
                if len(header) < 12:
                    return f"cut short (a record header at byte {offset} of {size})"
                offset += 12 + int.from_bytes(header[:8], "little") + 4
                if offset > size:
                    return f"cut short (a record runs to byte {offset} of {size})"
                file.seek(offset)
                records += 1
    except OSError as error:
        return f"unreadable ({error})"
    return None if records else "empty"


def monitor_files(zoo_folder: Path) -> list[Path]:
    """
    :param zoo_folder: a zoo folder of the run (see :func:`training_parts`)
    :return: its Monitor files, one per env
    """
    return sorted(zoo_folder.glob("*.monitor.csv"))


def read_marker(run_dir: Path) -> dict[str, Any] | None:
    """
    :param run_dir: the run's folder
    :return: the completion marker, or ``None`` when missing or unreadable
    """
    return read_json_object(run_dir / MARKER_FILE)


def read_json_object(path: Path) -> dict[str, Any] | None:
    """
    :param path: a JSON file
    :return: its object, or ``None`` when the file is missing, unreadable or holds no JSON object
    """
    try:
        with open(path) as file:
            content = json.load(file)
    except (OSError, ValueError):
        return None
    return content if isinstance(content, dict) else None


def write_json(path: Path, data: Any) -> None:
    """
    Write JSON atomically: to a temporary file in the same folder, then renamed.

    :param path: the file
    :param data: JSON-compatible data
    """
    temporary = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with open(temporary, "w") as file:
        json.dump(data, file, indent=2)
        file.flush()
        os.fsync(file.fileno())
    os.replace(temporary, path)


def saved_num_timesteps(path: Path) -> int | None:
    """:return: the step count saved in an SB3 model file, or ``None`` when the file is missing or damaged"""
    if model_damage(path) is not None:
        return None
    try:
        with zipfile.ZipFile(path) as archive:
            return int(json.loads(archive.read("data"))["num_timesteps"])
    except (KeyError, ValueError, TypeError):
        return None


def monitor_episodes(run_dir: Path, spec: ZooRun, steps: np.ndarray) -> np.ndarray | None:
    """
    Training episodes finished by each global step, from the run's Monitor files (envs step in lockstep). A run
    continued from a checkpoint has one zoo folder per part: a part's episodes count from the step it started from
    up to the step the next part started from (what a part did after that checkpoint was thrown away).

    :param run_dir: the run's folder
    :param spec: the run
    :param steps: global steps
    :return: the episode count at each step, or ``None`` when the run has no Monitor file
    """
    import pandas as pd  # the plots extra: only the race and the reports count episodes

    parts = training_parts(run_dir, spec)
    ends = []
    for index, (folder, start) in enumerate(parts):
        stop = parts[index + 1][1] if index + 1 < len(parts) else np.inf
        files = monitor_files(folder)
        for path in files:
            part_ends = start + np.cumsum(pd.read_csv(path, skiprows=1)["l"].to_numpy()) * len(files)
            ends.append(part_ends[part_ends <= stop])
    if not ends:
        return None
    return np.searchsorted(np.sort(np.concatenate(ends)), steps, side="right").astype(float)
