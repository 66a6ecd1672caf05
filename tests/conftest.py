"""Shared test set-up: one torch thread (2-core machines), headless MuJoCo rendering, the tiny table1 results."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")

from pathlib import Path

import pytest
import torch as th
from runner_helpers import TABLE1_ARGS

th.set_num_threads(1)


@pytest.fixture(scope="session")
def table1_out(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Two tiny table1 runs (NPG linear and RFF on Hopper-v5), reported as table1 and table2."""
    from sb3_npg.experiments.__main__ import main

    out = tmp_path_factory.mktemp("results")
    assert main(["run", *TABLE1_ARGS, "--workers", "2", "--out", str(out)]) == 0
    assert main(["report", "table1", "--out", str(out)]) == 0
    assert main(["report", "table2", "--out", str(out)]) == 0
    return out
