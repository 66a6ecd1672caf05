"""
Shared test set-up: one torch thread (2-core machines), headless MuJoCo rendering, MuJoCo's warnings on stderr only
(not also appended to a MUJOCO_LOG.TXT in the working directory, the checkout), the tiny table1 results, a local
Ray head (for the runner's and the sampler's Ray paths), and, for pytest-xdist's ``--dist loadgroup``, one group per
set of tests that share a fixture built once per process (so that it is built on one worker, not on each).
"""

import os
import re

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
from collections.abc import Iterator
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

#: Where :func:`pytest_configure` points SB3's logger.
SB3_LOGDIR = pytest.StashKey[str]()


def pytest_configure(config: pytest.Config) -> None:
    """
    SB3's logger, given no folder (a model trained without ``tensorboard_log``), makes an empty folder in the temp
    dir at every ``learn()``; the suite's (its subprocesses' too) go to one folder, SB3's ``SB3_LOGDIR``, removed at
    the end (:func:`pytest_unconfigure`).
    """
    config.stash[SB3_LOGDIR] = os.environ["SB3_LOGDIR"] = tempfile.mkdtemp(prefix="sb3-npg-tests-sb3-logger-")


def pytest_unconfigure(config: pytest.Config) -> None:
    """Remove the folder of :func:`pytest_configure`."""
    shutil.rmtree(config.stash[SB3_LOGDIR], ignore_errors=True)


#: The scopes of fixtures that a process builds once and its tests then share.
SHARED_SCOPES = ("session", "package", "module", "class")


def _shared_fixtures(item: pytest.Item) -> set[str]:
    """
    :param item: a collected test
    :return: the suite's own fixtures of a :data:`SHARED_SCOPES` scope that it uses, as an argument or by name (a
        parameter naming one, for ``request.getfixturevalue``), each as a key that tells the instances apart: the
        module of a module's fixture, the parameter of a parametrized one
    """
    callspec = getattr(item, "callspec", None)
    params = callspec.params if callspec is not None else {}
    names = {*getattr(item, "fixturenames", ()), *(value for value in params.values() if isinstance(value, str))}
    keys = set()
    for name in names:
        for fixture in item.session._fixturemanager.getfixturedefs(name, item) or ():
            if fixture.scope not in SHARED_SCOPES or not fixture.baseid:  # a plugin's (tmp_path_factory, ...)
                continue
            owner = {"module": item.path.name, "class": item.parent.nodeid if item.parent else ""}.get(fixture.scope)
            key = f"{owner}::{name}" if owner else name
            keys.add(f"{key}={params[name]}" if name in params else key)
    return {re.sub(r"[@\]]", "_", key) for key in keys}  # xdist reads a group name up to an "@" after the last "]"


@pytest.hookimpl(tryfirst=True)  # before pytest-xdist reads the groups
def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """
    Put the tests that share a fixture of a :data:`SHARED_SCOPES` scope, directly or through each other, in one
    ``xdist_group``, named after the first such fixture: with ``-n N --dist loadgroup`` each group runs on one
    worker, so a run's zoo trainings and its Ray head are each built once. Without xdist the marks change nothing.
    """
    owner: dict[str, str] = {}  # union-find over the fixture keys

    def root(key: str) -> str:
        while owner[key] != key:
            key = owner[key] = owner[owner[key]]
        return key

    shared = {item: sorted(_shared_fixtures(item)) for item in items}
    for keys in shared.values():
        for key in keys:
            owner.setdefault(key, key)
        for key in keys[1:]:
            first, other = root(keys[0]), root(key)
            owner[max(first, other)] = min(first, other)
    for item, keys in shared.items():
        if keys and not item.get_closest_marker("xdist_group"):
            item.add_marker(pytest.mark.xdist_group(root(keys[0])))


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
def ray_head() -> Iterator[tuple[str, dict[str, str]]]:
    """A local Ray head (2 CPUs, its own temp folder, token and ports), stopped by its process group at the end."""
    temp = Path(tempfile.mkdtemp(prefix="ray", dir="/tmp"))  # short: Ray's socket paths have a length limit
    env = {**os.environ, "RAY_AUTH_TOKEN": secrets.token_hex(32)}
    port = _free_port()
    command = [sys.executable, "-m", "ray.scripts.scripts", "start", "--head", "--block", "--num-cpus", "2"]
    command += ["--port", str(port), "--temp-dir", str(temp), "--include-dashboard", "false", "--disable-usage-stats"]
    command += ["--dashboard-agent-listen-port", str(_free_port()), "--runtime-env-agent-port", str(_free_port())]
    command += ["--ray-client-server-port", str(_free_port())]  # not the fixed 10001 that another head may hold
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
