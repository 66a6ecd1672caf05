"""
The runner's trainings and evaluations end with the runner, however it ends (``SIGKILL`` included).

Each child gets the read end of a pipe whose write end only the runner holds (:func:`spawn`); when the runner's
process ends, the kernel closes that end, and a thread of the child (:func:`watch_parent`, started by
``python -m sb3_npg.zoo`` and ``python -m sb3_npg.experiments``) reads end-of-file and stops the child as the runner
would: ``SIGTERM``, then ``SIGKILL`` when it is still there :data:`GRACE_S` seconds later.
"""

from __future__ import annotations

import os
import signal
import subprocess
import threading
import time
from collections.abc import Sequence
from typing import IO, Any

#: The environment variable that hands the child the pipe's file descriptor.
ENV = "SB3_NPG_LIFELINE_FD"
#: Seconds between the child's SIGTERM to itself and its SIGKILL (the runner's own stop waits as long).
GRACE_S = 10.0


def spawn(command: Sequence[str], env: dict[str, str], stdout: IO[Any]) -> tuple[subprocess.Popen, int]:
    """
    Start ``command`` in a session of its own, watching the pipe whose write end this process keeps.

    :param command: the command
    :param env: its environment (:data:`ENV` is added)
    :param stdout: where its output (stdout and stderr) goes
    :return: the process and the pipe's write end, to close with :func:`os.close` once the process has ended
    """
    read_end, write_end = os.pipe()  # neither end is inherited unless passed: children started meanwhile lack both
    try:
        process = subprocess.Popen(
            command,
            stdout=stdout,
            stderr=subprocess.STDOUT,
            env={**env, ENV: str(read_end)},
            pass_fds=(read_end,),
            start_new_session=True,
        )
    except BaseException:
        os.close(write_end)
        raise
    finally:
        os.close(read_end)
    return process, write_end


def _watch(fd: int) -> None:
    """Block until the pipe ends (its writer is gone), then stop this process."""
    try:
        while os.read(fd, 1024):
            pass
    except OSError:
        pass  # a pipe that fails to read is a pipe that ended
    os.kill(os.getpid(), signal.SIGTERM)
    time.sleep(GRACE_S)
    os.kill(os.getpid(), signal.SIGKILL)


def watch_parent() -> bool:
    """
    In a child of :func:`spawn`: stop this process when the parent's end of the pipe closes. Removes :data:`ENV`
    from the environment, so that this process's own children do not read a descriptor they lack.

    :return: whether a pipe is watched (``False`` outside the runner)
    """
    value = os.environ.pop(ENV, None)
    if value is None:
        return False
    try:
        fd = int(value)
        os.set_inheritable(fd, False)
    except (ValueError, OSError):
        return False  # not a descriptor of this process: started by hand with a copied environment
    threading.Thread(target=_watch, args=(fd,), name="sb3-npg-lifeline", daemon=True).start()
    return True
