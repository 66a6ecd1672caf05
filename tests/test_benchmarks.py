"""The benchmarks' command lines (``sb3-npg bench NAME``, ``python benchmarks/NAME.py``): usage errors, old names."""

import importlib
import runpy
import sys
from pathlib import Path

import pytest

from sb3_npg.benchmarks.__main__ import COMMANDS
from sb3_npg.benchmarks.__main__ import main as bench

ROOT = Path(__file__).resolve().parents[1]


def test_bench_lists_the_benchmarks(capsys: pytest.CaptureFixture[str]) -> None:
    assert bench(["--help"]) == 0
    out = capsys.readouterr().out
    assert all(f"\n  {name} " in out for name in COMMANDS)
    assert set(COMMANDS) == {path.stem for path in (ROOT / "benchmarks").glob("*.py")}


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["throughput", "--steps", "x"], "argument --steps: expected an integer, got 'x'"),
        (["throughput", "--repeats", "0"], "argument --repeats: must be an integer >= 1, got '0'"),
        (["value_fit_cost", "--repeats", "-1"], "argument --repeats: must be an integer >= 1, got '-1'"),
        (["value_function", "--seeds", "0", "x"], "argument --seeds: expected an integer, got 'x'"),
        (["sample_efficiency", "--threshold", "nan"], "argument --threshold: must be a finite number"),
        (["sample_efficiency", "--parallel-runs", "0"], "argument --parallel-runs: must be an integer >= 1"),
        (["literal_call", "--out", "o", "--policy", "mlp"], "argument --policy: expected linear or rff, got 'mlp'"),
        (["literal_call", "--out", "o", "--seeds", "-1"], "argument --seeds: must be an integer >= 0, got '-1'"),
    ],
)
def test_bench_bad_values_are_usage_errors(argv: list[str], message: str, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as stopped:
        bench(argv)
    assert stopped.value.code == 2 and message in capsys.readouterr().err


def test_bench_out_that_is_a_file_is_a_usage_error(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    file = tmp_path / "file"
    file.write_text("")
    with pytest.raises(SystemExit) as stopped:
        bench(["literal_call", "--out", str(file)])
    assert stopped.value.code == 2 and f"argument --out: {file} is a file, not a folder" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("name", "old", "new"),
    [
        ("sample_efficiency", ["--workers", "2", "--chunk", "0"], "--parallel-runs"),
        ("sample_efficiency", ["--max-steps", "1000", "--chunk", "0"], "--steps"),
        ("literal_call", ["--out", "o", "--workers", "2", "--seeds", "-1"], "--parallel-runs"),
        ("literal_call", ["--out", "o", "--npg-kwargs", "delta:0.1", "--seeds", "-1"], "--hyperparams"),
    ],
)
def test_bench_old_option_names_still_parse_with_one_deprecation_line(
    name: str, old: list[str], new: str, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit):  # each stops at a bad value after it, so that nothing runs
        bench([name, *old])
    err = capsys.readouterr().err
    assert err.count("is deprecated") == 1 and f"use {new}" in err


@pytest.mark.parametrize("name", sorted(COMMANDS))
def test_bench_scripts_in_benchmarks_are_the_same_programs(
    name: str, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    script = ROOT / "benchmarks" / f"{name}.py"
    monkeypatch.setattr(sys, "argv", [str(script), "--help"])
    with pytest.raises(SystemExit) as stopped:
        runpy.run_path(str(script), run_name="__main__")
    assert stopped.value.code == 0
    assert capsys.readouterr().out.startswith(f"usage: sb3-npg bench {name} ")
    assert importlib.import_module(COMMANDS[name].module).main
