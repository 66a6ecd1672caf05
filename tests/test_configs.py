"""
The shipped rl-zoo configs and policies as package data (``sb3_npg/configs.py``, ``sb3_npg/pretrained``), from the
source tree and from a built wheel; the checks of ``-conf`` files and of NPG's sampling-worker layout.
"""

import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
import yaml
from runner_helpers import ROOT

from sb3_npg import pretrained
from sb3_npg.configs import (
    CONFIGS,
    DEFAULT_CONFIG,
    ConfigError,
    check_config_file,
    config_file,
    config_names,
    entry_source,
    read_config,
    worker_layout,
)

SHIPPED = ["ars.yml", "npg_linear.yml", "npg_rff.yml", "ppo.yml", "sac.yml", "trpo.yml"]


def test_the_configs_are_package_data() -> None:
    assert config_names() == SHIPPED
    assert DEFAULT_CONFIG in SHIPPED
    for name in SHIPPED:
        path = config_file(name)
        assert path.is_file() and path.read_text() == (CONFIGS / name).read_text()
        assert yaml.safe_load(path.read_text()) == read_config(name)
    # The repository's zoo_configs/ is the package's folder, not a copy.
    assert (ROOT / "zoo_configs").resolve() == config_file(DEFAULT_CONFIG).parent.resolve()


def test_unknown_config() -> None:
    for call in (config_file, read_config):
        with pytest.raises(ValueError, match=r"ships no config 'npg\.yml': expected one of ars\.yml, npg_linear\.yml"):
            call("npg.yml")


def _run(command: list[str | Path], cwd: Path, env: dict[str, str]) -> str:
    result = subprocess.run(command, cwd=cwd, env=env, capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, f"{command}\n{result.stdout}\n{result.stderr}"
    return result.stdout


@pytest.mark.slow
def test_an_installed_wheel_trains_with_its_shipped_config(tmp_path: Path) -> None:
    # Build from a copy of what the build reads, so that no build/ or *.egg-info lands in the source tree.
    source = tmp_path / "source"
    source.mkdir()
    for name in ("setup.cfg", "pyproject.toml", "README.md"):
        shutil.copy(ROOT / name, source / name)
    for package in ("sb3_npg", "simplepol_envs"):
        shutil.copytree(ROOT / package, source / package, ignore=shutil.ignore_patterns("__pycache__"))
    env = {key: value for key, value in os.environ.items() if key != "PYTHONPATH"}
    env.update(MUJOCO_GL="egl", OMP_NUM_THREADS="1", PIP_NO_INDEX="1", PIP_DISABLE_PIP_VERSION_CHECK="1")
    _run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-w", tmp_path, source],
        tmp_path,
        env,
    )
    (wheel,) = tmp_path.glob("sb3_npg-*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    assert {f"sb3_npg/zoo_configs/{name}" for name in SHIPPED} <= set(names)
    # The shipped policies are package data too, and keep the wheel small.
    policies = {f"sb3_npg/pretrained/models/{entry.file}" for entry in pretrained.available()}
    assert policies and {"sb3_npg/pretrained/catalog.json", *policies} <= set(names)
    assert wheel.stat().st_size < 5_000_000

    # sb3-npg from the wheel, in a folder of its own first on the path; torch, SB3, ... from this interpreter,
    # however it was installed (a virtual environment or not), and no checkout on the path (the working directory
    # is outside it).
    target = tmp_path / "site"
    _run([sys.executable, "-m", "pip", "install", "--no-deps", "--target", target, wheel], tmp_path, env)
    env["PYTHONPATH"] = str(target)
    program = target / "bin" / "sb3-npg"
    work = tmp_path / "work"
    work.mkdir()
    # The packages, the shipped policies and a config named by its file name (as `-conf npg_rff.yml`) come from the
    # installed package (one interpreter for all three).
    script = "; ".join(
        [
            "import sb3_npg, simplepol_envs, sb3_npg.pretrained as p, sb3_npg.zoo as z",
            "p.load('SimpleHopperDiverse-v0')",
            "policy = p.path('SimpleHopperDiverse-v0')",
            "print(sb3_npg.__file__, simplepol_envs.__file__, policy, z.shipped_config('npg_rff'))",
        ]
    )
    loaded = _run([sys.executable, "-c", script], work, env)
    assert all(Path(path).is_relative_to(target) for path in loaded.split()), loaded
    assert Path(loaded.split()[-1]).name == "npg_rff.yml", loaded
    # The shipped policies load also through the simplepol commands' entry point.
    getup = _run([sys.executable, "-m", "simplepol_envs.getup", "SimpleHopperDiverse-v0", "--episodes", "1"], work, env)
    assert str(target / "sb3_npg" / "pretrained" / "models") in getup

    # train --algo npg without -conf reads the shipped npg_linear.yml from the installed package (training with a
    # config named by its file name, from outside the checkout: tests/test_zoo.py).
    _run([program, "zoo", "train", "--algo", "npg", "--env", "Hopper-v5", "-n", "8192"], work, env)
    saved = work / "logs" / "npg" / "Hopper-v5_1" / "Hopper-v5"
    args = dict(yaml.load((saved / "args.yml").read_text(), Loader=yaml.UnsafeLoader))
    assert Path(args["conf_file"]).is_relative_to(target) and Path(args["conf_file"]).name == DEFAULT_CONFIG
    config = dict(yaml.load((saved / "config.yml").read_text(), Loader=yaml.UnsafeLoader))
    shipped = read_config(DEFAULT_CONFIG)["Hopper-v5"]
    assert config["n_steps"] == shipped["n_steps"] and config["policy"] == shipped["policy"]

    # The runner; the commands it prints name the installed configs, which run from anywhere.
    listed = _run([program, "experiments", "list", "table1"], work, env)
    assert len(listed.splitlines()) == 6 * 3 * 3 and "linear__Hopper-v5__seed0" in listed
    conf = listed.splitlines()[0].split(" -conf ")[1].split()[0]
    assert Path(conf).is_relative_to(target) and Path(conf).is_file(), listed


# -- -conf files the zoo cannot read, and sampling workers --------------------------------------------------------


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("", r"-conf .*bad\.yml is empty: expected env ids mapped to hyperparameters"),
        ("# only a comment\n", r"-conf .*bad\.yml is empty"),
        ("Hopper-v5: [1, 2\n", r"-conf .*bad\.yml is not valid YAML: while parsing a flow sequence\n  in \".*bad\.yml"),
        ("- Hopper-v5\n", r"-conf .*bad\.yml is a YAML list, not env ids mapped to hyperparameters"),
        ("Hopper-v5: 3\n", r"-conf .*bad\.yml: the entry Hopper-v5 is 3, not a mapping of hyperparameters"),
    ],
)
def test_check_config_file_names_what_is_wrong(tmp_path: Path, text: str, message: str) -> None:
    path = tmp_path / "bad.yml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=message):
        check_config_file(path, "Hopper-v5")


def test_check_config_file_reads_a_good_config_and_names_a_missing_one(tmp_path: Path) -> None:
    path = config_file(DEFAULT_CONFIG)
    assert check_config_file(path, "Hopper-v5") == read_config(DEFAULT_CONFIG)
    with pytest.raises(ConfigError, match=r"-conf .*nope\.yml: cannot read it \(No such file or directory\)"):
        check_config_file(tmp_path / "nope.yml")


def test_worker_layout_keeps_the_batch_or_says_why_it_cannot() -> None:
    assert worker_layout(4, 1, 20000) == (4, 5000)
    assert worker_layout(2, 2, 100) == (2, 100) and worker_layout(3, 4, 100) == (4, 100)  # copies enough already
    with pytest.raises(
        ConfigError,
        match=r"n_workers=3 with n_envs=1 and n_steps=1000: .* the batch of 1000 samples would be 3 copies of "
        r"333\.333 steps, not an integer; choose n_workers dividing 1000",
    ):
        worker_layout(3, 1, 1000)


def test_entry_source_is_the_envs_own_entry_else_its_tasks_first_configuration() -> None:
    config = {"Hopper-v5": {}, "SimpleHopperDiverse-v0": {}, "SimpleHopperPeaked-v0": {}}
    assert entry_source(config, "Hopper-v5") == "Hopper-v5"
    assert entry_source(config, "SimpleHopperPeaked-v0") == "SimpleHopperPeaked-v0"
    assert entry_source(config, "SimpleHopperTerminate-v0") == "SimpleHopperDiverse-v0"
    assert entry_source({"SimpleHopperPeaked-v0": {}}, "SimpleHopperTerminate-v0") == "SimpleHopperPeaked-v0"
    assert entry_source(config, "SimpleWalkerDiverse-v0") is None  # no configuration of its task has one
    assert entry_source(config, "Walker2d-v5") is None  # a stock task never borrows another's entry
