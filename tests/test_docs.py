"""Tests of the documentation: the README's quick start runs as written (with the step count it names for a look)."""

import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def code_block_after(heading: str, language: str = "python") -> str:
    """:return: the first ``language`` code block of README.md after the line ``heading``"""
    text = (ROOT / "README.md").read_text()
    start = text.index(f"\n{heading}\n")
    match = re.compile(rf"```{language}\n(.*?)```", re.DOTALL).search(text, start)
    assert match is not None, f"no {language} block after {heading!r}"
    return match.group(1)


@pytest.mark.slow
def test_the_quick_start_runs_as_written_and_its_model_alone_acts(tmp_path):
    block = code_block_after("## Quick start")
    assert "model.learn(2_000_000" in block and "20_000 for a first look" in block
    script = block.replace("model.learn(2_000_000", "model.learn(20_000")
    subprocess.run([sys.executable, "-c", script], cwd=tmp_path, check=True, timeout=900)
    assert sorted(path.name for path in tmp_path.iterdir() if path.suffix == ".zip") == ["hopper_rff.zip"]
    getup = re.search(r"Then `(python -m simplepol_envs\.getup [^`]+)`", (ROOT / "README.md").read_text())
    assert getup is not None
    command = getup.group(1).split()
    result = subprocess.run(
        [sys.executable, *command[1:], "--episodes", "2"], cwd=tmp_path, check=True, capture_output=True, text=True
    )
    assert "hopper_rff.zip" in result.stdout
    assert "warning" not in result.stderr  # the policy's statistics are in the zip: nothing else is looked for
