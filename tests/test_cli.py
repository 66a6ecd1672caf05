"""``sb3-npg COMMAND``: one program of the zoo, the runner, the catalog and the benchmarks, and its old script names."""

import configparser
import importlib
import subprocess
import sys
from pathlib import Path

import pytest

from sb3_npg import cli
from sb3_npg.benchmarks.__main__ import COMMANDS as BENCHMARKS

ROOT = Path(__file__).resolve().parents[1]
COMMANDS = ("zoo", "experiments", "pretrained", "bench")


def test_sb3_npg_help_lists_its_commands(capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.run(["--help"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("usage: sb3-npg {zoo,experiments,pretrained,bench} ...")
    assert all(f"\n  {command} " in out for command in COMMANDS)
    assert cli.run(["zo"]) == 2 and "unknown command 'zo'" in capsys.readouterr().err


def test_python_m_sb3_npg_is_the_sb3_npg_program() -> None:
    result = subprocess.run(
        [sys.executable, "-m", "sb3_npg", "--help"], capture_output=True, text=True, check=True, timeout=120
    )
    assert "usage: sb3-npg {zoo,experiments,pretrained,bench}" in result.stdout


@pytest.mark.parametrize(
    ("argv", "usage"),
    [
        (["experiments", "run", "-h"], "usage: sb3-npg experiments run "),
        (["pretrained", "check", "-h"], "usage: sb3-npg pretrained check "),
        (["bench", "throughput", "-h"], "usage: sb3-npg bench throughput "),
        (["zoo", "-h"], "usage: sb3-npg zoo {train,"),
    ],
)
def test_sb3_npg_command_hands_its_flags_to_the_command(
    argv: list[str], usage: str, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as stopped:
        cli.run(argv)
    assert stopped.value.code == 0 and capsys.readouterr().out.startswith(usage)


def test_the_console_scripts_are_sb3_npg_and_the_old_names_aliases() -> None:
    config = configparser.ConfigParser()
    config.read(ROOT / "setup.cfg")
    scripts = dict(
        line.replace(" ", "").split("=", 1)
        for line in config["options.entry_points"]["console_scripts"].splitlines()
        if line.strip()
    )
    assert scripts["sb3-npg"] == "sb3_npg.cli:main"
    for old in ("zoo", "experiments", "pretrained"):
        assert scripts[f"sb3-npg-{old}"] == f"sb3_npg.cli:{old}"


@pytest.mark.parametrize("old", ["zoo", "experiments", "pretrained"])
def test_old_script_names_say_the_new_form_once_then_work(
    old: str, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(sys, "argv", [f"sb3-npg-{old}", "--help"])
    with pytest.raises(SystemExit) as stopped:
        getattr(cli, old)()
    assert stopped.value.code == 0
    captured = capsys.readouterr()
    assert captured.err == (
        f"warning: sb3-npg-{old} is deprecated and will be removed in the next release; use sb3-npg {old}\n"
    )
    assert captured.out.startswith(f"usage: sb3-npg {old}")


@pytest.mark.parametrize(
    ("module", "prog"),
    [
        ("sb3_npg.experiments.__main__", "sb3-npg experiments"),
        ("sb3_npg.pretrained.__main__", "sb3-npg pretrained"),
        *[(f"sb3_npg.benchmarks.{name}", f"sb3-npg bench {name}") for name in BENCHMARKS],
        *[(f"simplepol_envs.{tool}", f"simplepol {tool}") for tool in ("play", "getup", "robustness", "filmstrip")],
    ],
)
def test_every_command_builds_its_parser_for_the_cli_reference(module: str, prog: str) -> None:
    assert importlib.import_module(module).build_parser().prog == prog
