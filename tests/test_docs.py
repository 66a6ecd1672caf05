"""
Tests of the documentation: every command and code block of the README and of the getting-started page runs (with
short budgets), every other command of the docs parses with its program's parser, and the Sphinx site builds with
warnings as errors.
"""

import importlib
import json
import os
import re
import shlex
import subprocess
import sys
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
GETTING_STARTED = ROOT / "docs" / "guide" / "getting_started.md"
sys.path.insert(0, str(ROOT / "docs" / "_ext"))

from command_help import help_text  # noqa: E402  (docs/_ext: the CLI reference's --help of a parser)

#: The pages whose commands are parse-checked. The study pages of docs/results are left out: each records the
#: commands as they were run at the commit it names, and the summary (docs/results/index.md) repeats the current ones.
DOCUMENTED = [
    README,
    ROOT / "docs" / "index.md",
    *sorted((ROOT / "docs" / "guide").glob("*.md")),
    *sorted((ROOT / "docs" / "modules").glob("*.*")),
    *sorted((ROOT / "docs" / "reference").glob("*.md")),
    ROOT / "docs" / "results" / "index.md",
]


def code_block_after(heading: str, language: str = "python", path: Path = README) -> str:
    """:return: the first ``language`` code block of ``path`` after the line ``heading``"""
    text = path.read_text()
    start = text.index(f"\n{heading}\n")
    match = re.compile(rf"```{language}\n(.*?)```", re.DOTALL).search(text, start)
    assert match is not None, f"no {language} block after {heading!r}"
    return match.group(1)


def fenced_blocks(path: Path, language: str) -> list[str]:
    """:return: the ``language`` code blocks of a Markdown page (or of an rst page's ``code-block`` directives)"""
    text = path.read_text()
    if path.suffix == ".rst":
        pattern = rf"\.\. code-block:: {language}\n\n((?:[ ]+.*\n|\n)+)"
        return [re.sub(r"^  ", "", block, flags=re.MULTILINE) for block in re.findall(pattern, text)]
    return re.findall(rf"```{language}\n(.*?)```", text, re.DOTALL)


def block_commands(block: str) -> list[str]:
    """:return: the commands of a shell block: continuation lines joined, comments dropped"""
    joined = re.sub(r"\\\n\s*", " ", block)
    commands = []
    for line in joined.splitlines():
        line = line.split(" # ")[0].strip() if not line.lstrip().startswith("#") else ""
        if line:
            commands.append(line)
    return commands


def inline_spans(path: Path) -> list[str]:
    """:return: the inline code spans of a page's prose (outside its code blocks), continuation lines joined"""
    text = re.sub(r"```.*?```", "", path.read_text(), flags=re.DOTALL)
    text = re.sub(r"\n\s*", " ", text)  # a span may wrap across lines
    return re.findall(r"``?([^`]+?)``?", text)


def split_command(command: str) -> list[list[str]]:
    """:return: each ``&&``-joined part of ``command`` as its words, leading ``VAR=value`` assignments dropped"""
    parts = []
    for part in command.split("&&"):
        words = shlex.split(part)
        while words and re.fullmatch(r"[A-Z_]+=\S*", words[0]):
            words = words[1:]
        if words:
            parts.append(words)
    return parts


def _parse_with(module: str, function: str = "parse_args") -> Callable[[list[str]], object]:
    return getattr(importlib.import_module(module), function)


def _experiments(argv: list[str]) -> object:
    return _parse_with("sb3_npg.experiments.__main__")(argv)


def _pretrained(argv: list[str]) -> object:
    return _parse_with("sb3_npg.pretrained.__main__", "build_parser")().parse_args(argv)


def _options(words: list[str]) -> list[str]:
    """:return: the options named in ``words`` (``-n``, ``--env``, without their ``=value``)"""
    return [word.split("=")[0] for word in words if re.match(r"--?[A-Za-z]", word)]


def _zoo(argv: list[str]) -> None:
    from sb3_npg.zoo import COMMANDS

    command, *args = argv
    assert command in COMMANDS, f"sb3-npg-zoo has no command {command!r}"
    text = help_text("sb3_npg.zoo:main", "sb3-npg-zoo", [command, "-h"])
    unknown = [option for option in _options(args) if not re.search(rf"(?<![\w-]){re.escape(option)}\b", text)]
    assert not unknown, f"sb3-npg-zoo {command}: no option {unknown}"


def _benchmark(script: str) -> Callable[[list[str]], None]:
    def check(argv: list[str]) -> None:
        result = subprocess.run(
            [sys.executable, str(ROOT / script), "--help"], capture_output=True, text=True, timeout=300, check=True
        )
        unknown = [option for option in _options(argv) if option not in result.stdout]
        assert not unknown, f"{script}: no option {unknown}"

    return check


def parser_of(words: list[str]) -> tuple[Callable[[list[str]], object], list[str]] | None:
    """:return: the check of a documented command's arguments and the arguments, or None for other programs"""
    modules = {"sb3_npg.experiments": _experiments, "sb3_npg.zoo": _zoo, "sb3_npg.pretrained": _pretrained}
    scripts = {"sb3-npg-experiments": _experiments, "sb3-npg-zoo": _zoo, "sb3-npg-pretrained": _pretrained}
    tools = ("play", "getup", "robustness", "filmstrip")
    if words[0] == "python" and len(words) > 2 and words[1] == "-m":
        module, argv = words[2], words[3:]
        if module in modules:
            return modules[module], argv
        if module.startswith("simplepol_envs.") and module.split(".")[1] in tools:
            return _parse_with(module), argv
        return None
    if words[0] == "python" and len(words) > 1 and words[1].startswith("benchmarks/"):
        return _benchmark(words[1]), words[2:]
    if words[0] in scripts:
        return scripts[words[0]], words[1:]
    if words[0] == "sb3-npg" and len(words) > 1 and f"sb3-npg-{words[1]}" in scripts:
        return scripts[f"sb3-npg-{words[1]}"], words[2:]
    if words[0] == "sb3-npg" and len(words) > 2 and words[1] == "bench":
        return _benchmark(f"benchmarks/{words[2]}.py"), words[3:]
    if words[0] == "simplepol" and len(words) > 1 and words[1] in tools:
        return _parse_with(f"simplepol_envs.{words[1]}"), words[2:]
    if words[0].startswith("simplepol-") and words[0].removeprefix("simplepol-") in tools:
        return _parse_with(f"simplepol_envs.{words[0].removeprefix('simplepol-')}"), words[1:]
    return None


def documented_commands() -> Iterator[tuple[str, list[str]]]:
    """:return: ``(page, words)`` for every command of a program of this repository that the pages document"""
    for path in DOCUMENTED:
        page = str(path.relative_to(ROOT))
        commands = [command for block in fenced_blocks(path, "bash") for command in block_commands(block)]
        commands += inline_spans(path)
        for command in commands:
            if "..." in command or "<" in command or "|" in command:
                continue  # a pattern of a command (`sb3-npg-zoo <command> -h`, `train ... -params`), not one
            try:
                parts = split_command(command)
            except ValueError:
                continue  # prose in backquotes that is not a command
            for words in parts:
                named = parser_of(words)
                if named is not None and named[1]:  # a program's name alone is not a command
                    yield page, words


def test_the_docs_document_commands_of_every_program():
    programs = {
        " ".join(words[:2])
        if words[0] in ("sb3-npg", "simplepol")
        else words[0]
        if words[0] != "python"
        else words[1 + (words[1] == "-m")]
        for _, words in documented_commands()
    }
    assert {"sb3_npg.zoo", "sb3_npg.experiments", "simplepol_envs.getup", "simplepol play", "sb3-npg zoo"} <= programs


def test_every_documented_command_parses(capsys):
    failures = []
    for page, words in documented_commands():
        check, argv = parser_of(words)
        try:
            check(argv)
        except SystemExit as stop:
            if stop.code not in (0, None):
                failures.append(f"{page}: {shlex.join(words)}\n{capsys.readouterr().err.strip()}")
        except AssertionError as error:
            failures.append(f"{page}: {shlex.join(words)}\n{error}")
    assert not failures, "\n\n".join(failures)


def test_the_readme_keeps_its_two_set_up_commands_and_its_extras_exist():
    section = README.read_text().split("\n## Set-up on a fresh machine\n")[1].split("\n## ")[0]
    train, test = [block_commands(block)[0] for block in re.findall(r"```bash\n(.*?)```", section, re.DOTALL)]
    assert test.split(" && ")[-1].startswith("MUJOCO_GL=egl python -m pytest -q ")
    assert test in (ROOT / ".ci" / "run").read_text().splitlines()  # CI runs exactly the README's test command
    for command in (train, test):
        install_torch, install_self, _ = command.split(" && ")
        assert install_torch == "python -m pip install torch==2.13.0"
        extra = re.fullmatch(r'python -m pip install -e "\.\[(\w+)\]"', install_self).group(1)
        assert f"\n{extra} =\n" in (ROOT / "setup.cfg").read_text(), extra
    assert train.endswith("-n 50000 --num-threads 1 --eval-freq -1 -tb runs")


def _run(words: list[str], cwd: Path, timeout: int = 900) -> subprocess.CompletedProcess:
    """Run a documented command with this interpreter (``python`` is ``sys.executable``)."""
    command = [sys.executable, *words[1:]] if words[0] == "python" else words
    env = {**os.environ, "MUJOCO_GL": "egl", "OMP_NUM_THREADS": "1"}
    result = subprocess.run(command, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    assert result.returncode == 0, f"{shlex.join(words)}\n{result.stdout[-3000:]}\n{result.stderr[-3000:]}"
    return result


#: Marks the start of each step in the output of ``_run_in_one_process``.
STEP_MARK = "\n==== documented step "

#: Runs documented Python blocks and ``python -m MODULE ...`` commands one after another in one interpreter, so that
#: torch, SB3 and MuJoCo are imported once rather than once per step. Each block gets its own namespace, as a fresh
#: ``python -c`` would; each step starts a fresh warning registry, so that it warns as it would alone.
ONE_PROCESS_DRIVER = f"""
import json, runpy, sys, warnings
for index, step in enumerate(json.loads(sys.argv[1])):
    for stream in (sys.stdout, sys.stderr):
        print({STEP_MARK!r} + str(index), file=stream, flush=True)
    warnings.simplefilter("default")
    if isinstance(step, str):
        exec(compile(step, "<documented block " + str(index) + ">", "exec"), {{"__name__": "__main__"}})
        continue
    sys.argv = [step[2], *step[3:]]
    try:
        runpy.run_module(step[2], run_name="__main__", alter_sys=True)
    except SystemExit as stop:
        if stop.code not in (None, 0):
            raise
"""


def _run_in_one_process(steps: list[str | list[str]], cwd: Path) -> list[tuple[str, str]]:
    """
    Run documented steps in order in one fresh interpreter.

    :param steps: Python blocks (a ``str``) and commands (their words, ``python -m MODULE ...``)
    :param cwd: the folder they run in
    :return: each step's stdout and stderr
    """
    for step in steps:
        assert isinstance(step, str) or step[:2] == ["python", "-m"], step
    result = subprocess.run(
        [sys.executable, "-c", ONE_PROCESS_DRIVER, json.dumps(steps)],
        cwd=cwd,
        env={**os.environ, "MUJOCO_GL": "egl", "OMP_NUM_THREADS": "1"},
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert result.returncode == 0, f"{result.stdout[-3000:]}\n{result.stderr[-3000:]}"
    outs, errs = (stream.split(STEP_MARK)[1:] for stream in (result.stdout, result.stderr))
    return [(out.split("\n", 1)[-1], err.split("\n", 1)[-1]) for out, err in zip(outs, errs, strict=True)]


def _shorter(words: list[str]) -> list[str]:
    """:return: a documented command with a short budget: fewer steps and episodes, the same flags otherwise"""
    words = list(words)
    if "-n" in words:
        position = words.index("-n") + 1
        words[position] = "1000" if "train" in words else "50"
        if "train" in words:
            words += ["-params", "n_steps:1000"]
    if "simplepol_envs.getup" in words:
        words += ["--episodes", "2"]
    if "simplepol_envs.filmstrip" in words:
        words += ["--frames", "2", "--every", "5", "--video-steps", "10"]
    return words


@pytest.mark.slow
def test_the_readmes_set_up_training_runs_with_a_short_budget(tmp_path):
    # The pip installs are what made this environment; the training after them runs as written, shorter.
    train = block_commands(code_block_after("## Set-up on a fresh machine", "bash"))[0]
    words = split_command(train)[-1]
    assert words[:4] == ["python", "-m", "sb3_npg.zoo", "train"]
    (tmp_path / "zoo_configs").symlink_to(ROOT / "zoo_configs")
    _run(_shorter(words), tmp_path)
    assert list((tmp_path / "logs" / "npg").glob("SimpleHopperDiverse-v0_1/SimpleHopperDiverse-v0.zip"))
    assert list((tmp_path / "runs").iterdir())


@pytest.mark.slow
def test_the_quick_start_runs_as_written_and_its_model_alone_acts(tmp_path):
    block = code_block_after("## Quick start")
    assert "model.learn(2_000_000" in block and "20_000 for a first look" in block
    script = block.replace("model.learn(2_000_000", "model.learn(20_000")
    getup, filmstrip = quick_start_commands()
    _, (getup_out, getup_err), _ = _run_in_one_process([script, _shorter(getup), _shorter(filmstrip)], tmp_path)
    assert sorted(path.name for path in tmp_path.iterdir() if path.suffix == ".zip") == ["hopper_rff.zip"]
    assert "hopper_rff.zip" in getup_out
    assert "warning" not in getup_err.lower()  # the policy's statistics are in the zip: nothing else is looked for
    assert (tmp_path / "figures" / "getup.png").is_file() and (tmp_path / "figures" / "getup.mp4").is_file()


def quick_start_commands() -> tuple[list[str], list[str]]:
    """:return: the words of the README's getup and filmstrip commands, after its quick start"""
    text = README.read_text()
    getup = re.search(r"Then `(python -m simplepol_envs\.getup [^`]+)`", text)
    filmstrip = re.search(r"`(MUJOCO_GL=egl python -m simplepol_envs\.filmstrip [^`]+)`", re.sub(r"\n", " ", text))
    assert getup is not None and filmstrip is not None
    return getup.group(1).split(), split_command(filmstrip.group(1))[0]


@pytest.mark.slow
def test_the_getting_started_page_runs_as_written(tmp_path):
    """
    Its Python blocks in order, in one folder (the first trains what the next loads), then its commands; the getup
    and filmstrip commands are the README's quick start's (whose filmstrip adds ``--video``), which its test runs.
    """
    blocks = fenced_blocks(GETTING_STARTED, "python")
    assert "model.learn(2_000_000)" in blocks[0] and "20_000 for a first look" in blocks[0]
    literal_call = 'NPG("RFFPolicy", "SimpleHopperDiverse-v0", '
    assert literal_call in blocks[0]
    # The README's quick start test trains the first look's 20_000 steps; here a smaller batch does.
    shorter = [block.replace("model.learn(2_000_000)", "model.learn(2_048)") for block in blocks]
    steps: list[str | list[str]] = [block.replace(literal_call, literal_call + "n_steps=1024, ") for block in shorter]
    readme_commands = quick_start_commands()
    (tmp_path / "zoo_configs").symlink_to(ROOT / "zoo_configs")
    ran, run_by_the_quick_start_test = [], []
    for block in fenced_blocks(GETTING_STARTED, "bash"):
        for command in block_commands(block):
            words = split_command(command)[-1]
            if words[0] == "tensorboard":  # a server: its flag is checked, it is not started
                assert words[1:] == ["--logdir", "runs"]
            elif "pip" in words:  # what made this environment
                continue
            elif words in readme_commands or [*words, "--video"] in readme_commands:
                run_by_the_quick_start_test.append(words[2])
            else:
                steps.append(_shorter(words))
                ran.append(words[2])
    assert run_by_the_quick_start_test == ["simplepol_envs.getup", "simplepol_envs.filmstrip"]
    assert ran == ["sb3_npg.zoo", "sb3_npg.zoo"]
    _run_in_one_process(steps, tmp_path)
    assert (tmp_path / "hopper_rff.zip").is_file() and list((tmp_path / "runs").iterdir())
    assert list((tmp_path / "logs" / "npg").glob("SimpleHopperDiverse-v0_1/SimpleHopperDiverse-v0.zip"))


@pytest.mark.slow
def test_the_sphinx_site_builds_with_warnings_as_errors(tmp_path):
    command = [sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b", "html", "docs", tmp_path / "html"]
    result = subprocess.run(command, cwd=ROOT, capture_output=True, text=True, timeout=900)
    assert result.returncode == 0, result.stderr[-5000:]
    assert (tmp_path / "html" / "results" / "index.html").is_file()
