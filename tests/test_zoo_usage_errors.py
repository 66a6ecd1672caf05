"""Tests of ``sb3_npg.zoo``'s usage errors: a bad value, option, folder, config or command stops, before any training,
with a message that names it (exit code 2, or the zoo's own error where the zoo checks it)."""

from pathlib import Path

import pytest
import rl_zoo3.train

from sb3_npg import zoo
from sb3_npg.configs import config_file

RFF_HOPPER = ["train", "--algo", "npg", "--env", "Hopper-v5", "-conf", str(config_file("npg_rff.yml"))]


def test_n_workers_that_do_not_divide_the_batch_is_a_usage_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    logs = tmp_path / "logs"
    with pytest.raises(SystemExit) as excinfo:
        zoo.main([*RFF_HOPPER, "-n", "1000", "-params", "n_steps:1000", "n_workers:3", "-f", str(logs)])
    assert excinfo.value.code == 2
    assert (
        "sb3-npg zoo train: error: n_workers=3 with n_envs=1 and n_steps=1000: each sampling worker steps whole env "
        "copies, so the batch of 1000 samples would be 3 copies of 333.333 steps, not an integer; choose n_workers "
        "dividing 1000, or set n_envs >= n_workers (and n_steps) yourself"
    ) in capsys.readouterr().err
    assert not logs.exists()  # stopped before the zoo made its run folder


def test_a_params_value_that_does_not_evaluate_is_a_usage_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as excinfo:
        zoo.main([*RFF_HOPPER, "-params", "n_steps:1000", "delta:abc", "-f", str(tmp_path / "logs")])
    assert excinfo.value.code == 2
    assert (
        "sb3-npg zoo train: error: argument -params: 'delta:abc': the value 'abc' is not a Python "
        "expression that evaluates (NameError: name 'abc' is not defined); the zoo evaluates each value as Python, so "
        "a string needs quotes: delta:\"'abc'\""
    ) in capsys.readouterr().err
    # A quoted string that is no schedule: the schedule's own error, as a usage error.
    with pytest.raises(SystemExit):
        zoo.main([*RFF_HOPPER, "-params", "delta:'abc'", "-f", str(tmp_path / "logs")])
    assert "error: delta: 'abc' is neither a number nor 'lin_X' with X > 0" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("", "is empty: expected env ids mapped to hyperparameters"),
        ("Hopper-v5: [1, 2\n", "is not valid YAML: while parsing a flow sequence"),
        ("- 1\n", "is a YAML list, not env ids mapped to hyperparameters"),
    ],
)
def test_an_empty_or_malformed_conf_is_a_usage_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], text: str, message: str
) -> None:
    conf = tmp_path / "conf.yml"
    conf.write_text(text)
    with pytest.raises(SystemExit) as excinfo:
        zoo.main(["train", "--algo", "npg", "--env", "Hopper-v5", "-conf", str(conf), "-f", str(tmp_path / "logs")])
    assert excinfo.value.code == 2
    assert f"sb3-npg zoo train: error: -conf {conf} {message}" in capsys.readouterr().err


def test_bad_algo_gives_the_zoos_error(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as excinfo:
        zoo.main(["train", "--algo", "nope", "--env", "Hopper-v5"])
    assert excinfo.value.code == 2
    assert "argument --algo: invalid choice: 'nope'" in capsys.readouterr().err


def test_bad_env_gives_the_zoos_error() -> None:
    with pytest.raises(ValueError, match="Hoper-v5 not found in gym registry, you maybe meant Hopper-v5") as excinfo:
        zoo.main(["train", "--algo", "npg", "--env", "Hoper-v5"])
    assert "rl_zoo3" in str(excinfo.traceback[-1].path)


def test_unknown_command(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as excinfo:
        zoo.main(["trian"])
    assert excinfo.value.code == 2
    assert "unknown command 'trian'" in capsys.readouterr().err


@pytest.mark.parametrize(("value", "valid"), [("-5", False), ("0", False), ("abc", False), ("-1", True)])
def test_train_save_freq_that_is_not_positive_or_minus_one_is_a_usage_error(
    value: str, valid: bool, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(rl_zoo3.train, "train", lambda: None)  # a valid value reaches the zoo's train
    command = ["train", "--algo", "npg", "--env", "Hopper-v5", "--save-freq", value]
    if valid:
        zoo.main(command)
        return
    with pytest.raises(SystemExit) as excinfo:
        zoo.main(command)
    assert excinfo.value.code == 2
    message = f"--save-freq must be an integer >= 1, or -1 (the default: no checkpoints), got {value!r}"
    assert message in capsys.readouterr().err


def test_train_n_that_is_not_positive_is_a_usage_error(capsys: pytest.CaptureFixture[str]) -> None:
    for value in ("-5", "0", "many"):
        with pytest.raises(SystemExit) as stopped:
            zoo.main(["train", "--algo", "npg", "--env", "Pendulum-v1", "-n", value])
        assert stopped.value.code == 2 and "-n/--n-timesteps must be an integer >= 1" in capsys.readouterr().err


@pytest.mark.parametrize("value", ["-5", "0", "x"])
def test_enjoy_n_that_is_not_positive_is_a_usage_error(value: str, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as excinfo:
        zoo.main(["enjoy", "--algo", "npg", "--env", "Hopper-v5", "-n", value])
    assert excinfo.value.code == 2
    assert f"-n/--n-timesteps must be an integer >= 1, got {value!r}" in capsys.readouterr().err


@pytest.mark.parametrize("option", ["-f", "-tb"])
def test_train_folder_that_is_a_file_is_a_usage_error_naming_the_option(
    option: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    file = tmp_path / "file"
    file.write_text("")
    for path in (file, file / "below"):
        with pytest.raises(SystemExit) as excinfo:
            zoo.main(["train", "--algo", "npg", "--env", "Hopper-v5", option, str(path)])
        assert excinfo.value.code == 2
        assert f"argument {option}/" in capsys.readouterr().err
