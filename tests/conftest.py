"""
Shared test set-up: one torch thread (2-core machines), headless MuJoCo rendering, MuJoCo's warnings on stderr only
(not also appended to a MUJOCO_LOG.TXT in the working directory, the checkout), the tiny table1 results, and a local
Ray head (for the runner's and the sampler's Ray paths).
"""

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import contextlib
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import mujoco
import pytest
import torch as th
from runner_helpers import TABLE1_ARGS

th.set_num_threads(1)


def _mujoco_warning(message: str) -> None:
    """MuJoCo's warnings (a NaN action, an unstable simulation) printed, as by default, but written to no log file."""
    print(f"MuJoCo warning: {message}", file=sys.stderr)


mujoco.set_mju_user_warning(_mujoco_warning)


@pytest.fixture(scope="session")
def table1_out(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Two tiny table1 runs (NPG linear and RFF on Hopper-v5), reported as table1 and table2."""
    from sb3_npg.experiments.__main__ import main

    out = tmp_path_factory.mktemp("results")
    assert main(["run", *TABLE1_ARGS, "--workers", "2", "--out", str(out)]) == 0
    assert main(["report", "table1", "--out", str(out)]) == 0
    assert main(["report", "table2", "--out", str(out)]) == 0
    return out


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


@pytest.fixture(scope="session")
def ray_head() -> tuple[str, dict[str, str]]:
    """A local Ray head (2 CPUs, its own temp folder and token), stopped by its process group at the end."""
    temp = Path(tempfile.mkdtemp(prefix="ray", dir="/tmp"))  # short: Ray's socket paths have a length limit
    env = {**os.environ, "RAY_AUTH_TOKEN": secrets.token_hex(32)}
    port = _free_port()
    command = [sys.executable, "-m", "ray.scripts.scripts", "start", "--head", "--block", "--num-cpus", "2"]
    command += ["--port", str(port), "--temp-dir", str(temp), "--include-dashboard", "false", "--disable-usage-stats"]
    command += ["--dashboard-agent-listen-port", str(_free_port()), "--runtime-env-agent-port", str(_free_port())]
    log = open(temp / "head.log", "w")  # noqa: SIM115  (closed at teardown)
    head = subprocess.Popen(command, env=env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
    try:
        deadline = time.time() + 120
        while "will now block" not in (temp / "head.log").read_text():
            assert head.poll() is None and time.time() < deadline, (temp / "head.log").read_text()
            time.sleep(0.5)
        yield f"127.0.0.1:{port}", env
    finally:
        for sig, wait in ((signal.SIGTERM, 5), (signal.SIGKILL, 10)):
            try:
                os.killpg(head.pid, sig)
            except ProcessLookupError:
                break
            try:
                head.wait(timeout=wait)
                break
            except subprocess.TimeoutExpired:
                continue
        with contextlib.suppress(ProcessLookupError):
            os.killpg(head.pid, signal.SIGKILL)  # what the head started, in its process group
        log.close()
        shutil.rmtree(temp, ignore_errors=True)
