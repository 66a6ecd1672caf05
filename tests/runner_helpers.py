"""
Shared by the experiment-runner tests: the tiny table1 grid, the CLI in a subprocess, a run's TensorBoard scalars,
and trainings that block until they are signalled, so that a test interrupts a run at a moment it knows (no sleep
racing a subprocess).
"""

import contextlib
import hashlib
import io
import json
import os
import subprocess
import sys
import time
from pathlib import Path

from tensorboard.backend.event_processing.event_accumulator import SCALARS, EventAccumulator

from sb3_npg.experiments import RunSpec
from sb3_npg.experiments.__main__ import main
from sb3_npg.experiments.layout import SPEC_FILE

ROOT = Path(__file__).resolve().parent.parent
# 1e-4 of the configs' budgets with 1000-step iterations: one or two iterations per run.
FAST = ["--seeds", "0", "--budget", "1e-4", "-params", "n_steps:1000", "--eval-episodes", "2"]
TABLE1_RUNS = ("linear__Hopper-v5__seed0", "rff__Hopper-v5__seed0")
TABLE1_ARGS = ["table1", *FAST, "--only", *TABLE1_RUNS]
# The race's runs: NPG linear (1024-step iterations, a checkpoint after each) and TRPO (2 envs of 1024 steps per
# iteration, the checkpoint frequency rounded up to it) on Hopper-v5, 3072 steps each (TRPO ends at 4096).
RACE_RUNS = ("linear__Hopper-v5__seed0", "trpo__Hopper-v5__seed0")
RACE_ARGS = ["table1", "--seeds", "0", "--steps", "3072", "-params", "n_steps:1024", "--eval-episodes", "2"]
RACE_ARGS += ["--only", *RACE_RUNS]

#: Imported by every Python process started with the hold folder first on PYTHONPATH: a zoo training then writes
#: ``<pid>.started`` into the folder and blocks until a signal ends it; other processes are unaffected.
HOLD_SITECUSTOMIZE = """
import os, signal, sys
if "sb3_npg.zoo" in sys.orig_argv:
    folder = os.path.dirname(os.path.abspath(__file__))
    with open(os.path.join(folder, f"{os.getpid()}.started.tmp"), "w"):
        pass
    os.replace(os.path.join(folder, f"{os.getpid()}.started.tmp"), os.path.join(folder, f"{os.getpid()}.started"))
    while True:
        signal.pause()
"""


def cli(*args: str, env: dict[str, str] | None = None, timeout: float = 300) -> subprocess.CompletedProcess:
    """Run ``python -m sb3_npg.experiments`` in a subprocess."""
    command = [sys.executable, "-m", "sb3_npg.experiments", *args]
    return subprocess.run(command, capture_output=True, text=True, env=env, timeout=timeout, cwd=ROOT)


def run_here(*args: str) -> subprocess.CompletedProcess:
    """
    Run the runner's ``main`` in this process, with its output captured as :func:`cli` captures it: no interpreter
    start, for the commands that need no process of their own (no lock held, no signal, no environment of their own).
    """
    stdout, stderr = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
        try:
            code = main(list(args))
        except SystemExit as stopped:  # argparse's usage errors
            code = stopped.code
    return subprocess.CompletedProcess(["sb3_npg.experiments", *args], code, stdout.getvalue(), stderr.getvalue())


def hold_env(folder: Path) -> dict[str, str]:
    """:return: an environment whose zoo trainings block until signalled (see :data:`HOLD_SITECUSTOMIZE`)"""
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "sitecustomize.py").write_text(HOLD_SITECUSTOMIZE)
    path = os.pathsep.join(p for p in (str(folder), os.environ.get("PYTHONPATH")) if p)
    return {**os.environ, "PYTHONPATH": path}


def start_runner(*args: str, env: dict[str, str]) -> subprocess.Popen:
    """Start ``python -m sb3_npg.experiments`` in the background."""
    command = [sys.executable, "-m", "sb3_npg.experiments", *args]
    return subprocess.Popen(command, cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def wait_for_held_training(folder: Path, runner: subprocess.Popen, timeout: float = 300) -> int:
    """
    Wait until a training started by ``runner`` is blocked in the hold (the event is the file it writes).

    :return: the training's process id
    """
    deadline = time.monotonic() + timeout
    while not (started := sorted(folder.glob("*.started"))):
        if runner.poll() is not None:
            raise AssertionError(f"the runner ended before its training started: {runner.communicate()[0]}")
        if time.monotonic() > deadline:
            runner.kill()
            raise AssertionError(f"no training started in {timeout} s: {runner.communicate()[0]}")
        time.sleep(0.1)  # polling for the event, not racing it
    return int(started[0].name.split(".")[0])


def is_alive(pid: int) -> bool:
    """:return: whether a process with this id exists (a zombie counts as ended)"""
    try:
        with open(f"/proc/{pid}/stat") as file:
            return file.read().rsplit(")", 1)[1].split()[0] != "Z"
    except FileNotFoundError:
        return False


def scalars(run_dir: Path) -> dict[str, list[tuple[int, float]]]:
    """All scalars of a run, read with tensorboard's EventAccumulator independently of the report."""
    (folder,) = {path.parent for path in (run_dir / "tb").glob("*/*/events.out.tfevents.*")}
    accumulator = EventAccumulator(str(folder), size_guidance={SCALARS: 0})
    accumulator.Reload()
    return {tag: [(e.step, e.value) for e in accumulator.Scalars(tag)] for tag in accumulator.Tags()[SCALARS]}


def file_digests(folder: Path) -> dict[Path, str]:
    """The SHA-256 of every file below ``folder``: equal digests before and after mean nothing was touched."""
    return {path: hashlib.sha256(path.read_bytes()).hexdigest() for path in folder.rglob("*") if path.is_file()}


def saved_spec(run_dir: Path) -> RunSpec:
    """The run spec a run folder holds."""
    return RunSpec.from_dict(json.loads((run_dir / SPEC_FILE).read_text()))
