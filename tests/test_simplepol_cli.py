"""The command-line convention shared by the simplepol commands: the parent parser, its types and old spellings."""

import argparse
import configparser
import importlib
import importlib.metadata
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

from simplepol_envs import __main__ as simplepol_main
from simplepol_envs import cli

ROOT = Path(__file__).resolve().parents[1]
TOOLS = ("play", "getup", "filmstrip", "robustness")
BASE = ["--model", "m.zip", "--env", "SimpleHopperDiverse-v0"]


def parser(**kwargs) -> argparse.ArgumentParser:
    return argparse.ArgumentParser(prog="tool", parents=[cli.common_parser(**kwargs)])


def usage_error(argv, capsys, **kwargs) -> str:
    """:return: the error message of a command line that must stop with argparse's usage error (exit status 2)"""
    with pytest.raises(SystemExit) as stopped:
        parser(**kwargs).parse_args(argv)
    assert stopped.value.code == 2
    return capsys.readouterr().err


def test_cli_env_kwargs_pairs_are_read_as_python_literals(capsys):
    argv = [*BASE, "--env-kwargs", "max_episode_steps:100", "prone_fraction:0.5", "name:'a:b'", "flag:True"]
    args = parser().parse_args([*argv, "size:[1, 2]", "none:None", "shift:-1e-3"])
    assert args.env_kwargs == {
        "max_episode_steps": 100,
        "prone_fraction": 0.5,
        "name": "a:b",  # the key ends at the first colon, as in rl-zoo's StoreDict
        "flag": True,
        "size": [1, 2],
        "none": None,
        "shift": -0.001,
    }
    assert parser().parse_args(BASE).env_kwargs == {}
    assert capsys.readouterr().err == ""


@pytest.mark.parametrize(
    ("pair", "message"),
    [
        ("name:text", "the value of 'name', 'text', is not a Python literal (quote a string: name:\"'text'\")"),
        ("call:__import__('os')", "the value of 'call', \"__import__('os')\", is not a Python literal"),
        ("steps:", "the value of 'steps', '', is not a Python literal"),
        ("steps=100", "expected key:value, got 'steps=100'"),
        (":1", "expected key:value, got ':1'"),
    ],
)
def test_cli_env_kwargs_that_do_not_parse_are_usage_errors_naming_the_value(pair, message, capsys):
    assert f"argument --env-kwargs: {message}" in usage_error([*BASE, "--env-kwargs", pair], capsys)


def test_cli_env_kwargs_as_a_json_dict_are_still_read_with_a_deprecation_warning(capsys):
    args = parser().parse_args([*BASE, "--env-kwargs", '{"prone_fraction": 1.0, "name": "x"}'])
    assert args.env_kwargs == {"prone_fraction": 1.0, "name": "x"}
    assert "warning: --env-kwargs as a JSON dict is deprecated" in capsys.readouterr().err
    assert "is not a JSON dict" in usage_error([*BASE, "--env-kwargs", '{"prone_fraction": }'], capsys)


@pytest.mark.parametrize(
    ("option", "value", "message"),
    [
        ("--episodes", "0", "must be an integer >= 1, got '0'"),
        ("--episodes", "-3", "must be an integer >= 1, got '-3'"),
        ("--episodes", "2.5", "expected an integer, got '2.5'"),
        ("--episodes", "many", "expected an integer, got 'many'"),
        ("--seed", "-1", "must be an integer >= 0, got '-1'"),
        ("--seed", "one", "expected an integer, got 'one'"),
    ],
)
def test_cli_bad_numbers_are_usage_errors_naming_the_option(option, value, message, capsys):
    assert f"argument {option}: {message}" in usage_error([*BASE, option, value], capsys)


@pytest.mark.parametrize(
    ("function", "good", "bad"),
    [
        (cli.positive_int, {"1": 1, "12": 12}, ("0", "-1", "1.0", "x")),
        (cli.non_negative_int, {"0": 0, "7": 7}, ("-1", "nan", "")),
        (cli.finite_float, {"-1.5": -1.5, "0": 0.0, "1e3": 1000.0}, ("nan", "inf", "-inf", "x")),
        (cli.non_negative_float, {"0": 0.0, "2.5": 2.5}, ("-0.1", "nan", "inf")),
        (cli.positive_float, {"0.1": 0.1, "30": 30.0}, ("0", "-1", "nan", "inf")),
    ],
)
def test_cli_number_types_accept_their_range_and_refuse_the_rest(function, good, bad):
    for text, value in good.items():
        assert function(text) == value
    for text in bad:
        with pytest.raises(argparse.ArgumentTypeError, match=re.escape(repr(text))):
            function(text)


def test_cli_shared_parser_defaults_and_options_per_tool():
    args = parser().parse_args(BASE)
    assert (args.model, args.algo, args.vecnormalize, args.no_vecnormalize) == ("m.zip", None, None, False)
    assert (args.env, args.env_kwargs, args.seed, args.episodes, args.out, args.name) == (
        "SimpleHopperDiverse-v0",
        {},
        0,
        1,
        None,
        None,
    )
    many = parser(many_models=True, episodes=20, out="results", name="stem")
    argv = ["--model", "a.zip", "b.zip", "--algo", "ppo", "--vecnormalize", "a.pkl", "b.pkl", *BASE[2:]]
    args = many.parse_args(argv)
    assert (args.model, args.algo, args.vecnormalize) == (["a.zip", "b.zip"], ["ppo"], ["a.pkl", "b.pkl"])
    assert (args.episodes, args.out, args.name) == (20, "results", "stem")
    args = parser(vecnormalize=False, episodes=None).parse_args(BASE)
    assert not hasattr(args, "vecnormalize") and not hasattr(args, "episodes")


def test_cli_each_call_gives_a_new_parser_so_defaults_stay_per_tool():
    first = argparse.ArgumentParser(parents=[cli.common_parser()])
    first.set_defaults(episodes=9)
    assert first.parse_args(BASE).episodes == 9 and parser().parse_args(BASE).episodes == 1


def test_cli_out_is_a_folder_the_tool_names_its_file_in(tmp_path, capsys):
    assert cli.output_file(str(tmp_path), "getup", ".csv") == str(tmp_path / "getup.csv")
    assert cli.output_file(None, "getup", ".csv") is None
    folder = tmp_path / "tables.csv"
    folder.mkdir()  # a folder whose name ends like the file: still the folder
    assert cli.output_file(str(folder), "getup", ".csv") == str(folder / "getup.csv")
    assert capsys.readouterr().err == ""


def test_cli_out_naming_a_file_is_still_that_file_with_a_deprecation_warning(tmp_path, capsys):
    path = str(tmp_path / "table.csv")
    assert cli.output_file(path, "getup", ".csv") == path
    err = capsys.readouterr().err
    assert f"warning: --out {path} (a file) is deprecated" in err and f"use --out {tmp_path}" in err


def test_cli_deprecated_alias_stores_into_the_new_option_with_a_warning(capsys):
    command = parser(out="results")
    command.add_argument("--out-dir", dest="out", action=cli.DeprecatedAlias, new="--out")
    assert command.parse_args(BASE).out == "results" and capsys.readouterr().err == ""
    assert command.parse_args([*BASE, "--out-dir", "old"]).out == "old"
    warning = "warning: --out-dir is deprecated and will be removed in the next release; use --out"
    assert warning in capsys.readouterr().err


def test_cli_per_model_takes_one_value_or_one_per_model():
    assert cli.per_model(None, 2, "--algo") == [None, None]
    assert cli.per_model(["ppo"], 3, "--algo") == ["ppo"] * 3
    assert cli.per_model(["ppo", "sac"], 2, "--algo") == ["ppo", "sac"]
    with pytest.raises(ValueError, match=r"--algo takes one value or one per model \(3\), got 2"):
        cli.per_model(["ppo", "sac"], 3, "--algo")


@pytest.mark.parametrize("tool", TOOLS)
def test_cli_every_tool_builds_on_the_shared_parser(tool, tmp_path, capsys):
    module = importlib.import_module(f"simplepol_envs.{tool}")
    argv = [*BASE, "--env-kwargs", "max_episode_steps:50", "--seed", "3", "--out", str(tmp_path)]
    args = module.parse_args(argv)
    assert (args.model if isinstance(args.model, str) else args.model[0]) == "m.zip"
    assert (args.env_kwargs, args.seed, args.out) == ({"max_episode_steps": 50}, 3, str(tmp_path))
    with pytest.raises(SystemExit) as stopped:
        module.parse_args([*BASE, "--seed", "-2"])
    assert stopped.value.code == 2 and "argument --seed: must be an integer >= 0" in capsys.readouterr().err


def test_cli_every_tool_is_a_simplepol_command_and_its_old_script_an_alias():
    config = configparser.ConfigParser()
    config.read(ROOT / "setup.cfg")
    scripts = dict(
        line.replace(" ", "").split("=", 1)
        for line in config["options.entry_points"]["console_scripts"].splitlines()
        if line.strip()
    )
    assert scripts["simplepol"] == "simplepol_envs.__main__:main"
    for tool in TOOLS:
        assert scripts[f"simplepol-{tool}"] == f"simplepol_envs.__main__:{tool}"
        assert simplepol_main.COMMANDS[tool].module == f"simplepol_envs.{tool}"


def example_commands() -> list[tuple[str, list[str]]]:
    """:return: the ``simplepol <tool>`` (or ``python -m simplepol_envs.<tool>``) commands of the README, docstrings"""
    texts = [(ROOT / "simplepol_envs" / "README.md").read_text()]
    texts += [importlib.import_module(f"simplepol_envs.{tool}").__doc__ or "" for tool in TOOLS]
    commands = []
    for text in texts:
        joined = re.sub(r"\\{1,2}\n\s*", " ", text)  # continuation lines (a docstring writes the backslash twice)
        for match in re.finditer(rf"(?:python -m simplepol_envs\.|simplepol )({'|'.join(TOOLS)}) ([^\n`#]*)", joined):
            commands.append((match[1], shlex.split(match[2])))
    return commands


def test_cli_readme_and_docstring_examples_parse_as_written_without_old_spellings(capsys):
    commands = example_commands()
    assert {tool for tool, _ in commands} == set(TOOLS)
    for tool, argv in commands:
        importlib.import_module(f"simplepol_envs.{tool}").parse_args(argv)
        assert capsys.readouterr().err == "", (tool, argv)


# -- the env id given first, and the policies a package ships (--pretrained) -------------------------------------


def shipped(env_id: str, kind: str | None = None) -> str:
    import sb3_npg.pretrained

    return str(sb3_npg.pretrained.path(env_id, kind))


def test_cli_the_env_id_may_be_given_first_instead_of_env(capsys):
    args = cli.parse_command_line(parser(), ["SimpleHopperDiverse-v0", "--model", "m.zip"])
    assert (args.env, args.model) == ("SimpleHopperDiverse-v0", "m.zip")
    same = cli.parse_command_line(parser(), ["SimpleHopperDiverse-v0", *BASE])
    assert same.env == "SimpleHopperDiverse-v0"
    with pytest.raises(SystemExit):
        cli.parse_command_line(parser(), ["SimpleWalkerDiverse-v0", *BASE])
    assert "the env id is given twice, 'SimpleWalkerDiverse-v0' and --env 'SimpleHopperDiverse-v0'" in (
        capsys.readouterr().err
    )
    with pytest.raises(SystemExit) as stopped:
        cli.parse_command_line(parser(many_models=True), ["--model", "a.zip", "SimpleHopperDiverse-v0"])
    message = capsys.readouterr().err
    assert stopped.value.code == 2 and "the env id is required: give it first" in message
    assert "'SimpleHopperDiverse-v0' after --model is read as a model: give the env id first" in message


@pytest.mark.parametrize("tool", TOOLS)
def test_cli_without_model_every_tool_loads_the_shipped_policy(tool, capsys):
    module = importlib.import_module(f"simplepol_envs.{tool}")
    args = module.parse_args(["SimpleHopperDiverse-v0"])
    models = [args.model] if isinstance(args.model, str) else args.model
    algos = [args.algo] if isinstance(args.algo, str) else args.algo
    assert models == [shipped("SimpleHopperDiverse-v0")] == [shipped("SimpleHopperDiverse-v0", "rff")]
    assert algos == ["sb3_npg:NPG"] and args.no_vecnormalize  # its statistics are inside: nothing to look for
    args = module.parse_args(["--env", "SimpleHopperDiverse-v0", "--policy", "linear"])
    assert (args.model if isinstance(args.model, str) else args.model[0]) == shipped("SimpleHopperDiverse-v0", "linear")
    assert capsys.readouterr().err == ""


def test_cli_pretrained_takes_one_kind_per_model_where_a_tool_takes_several():
    getup = importlib.import_module("simplepol_envs.getup")
    args = getup.parse_args(["SimpleHopperDiverse-v0", "--policy", "linear", "rff"])
    assert args.model == [shipped("SimpleHopperDiverse-v0", "linear"), shipped("SimpleHopperDiverse-v0", "rff")]
    assert args.algo == ["sb3_npg:NPG"] * 2
    args = getup.parse_args(["SimpleHopperDiverse-v0", "--policy", "rff", "--algo", "sb3_npg:NPG"])
    assert args.algo == ["sb3_npg:NPG"]


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--model", "m.zip", "--policy", "rff"], "argument --policy: not allowed with argument --model"),
        (["--vecnormalize", "v.pkl"], "argument --vecnormalize: not allowed without --model"),
        (["--policy", "mlp"], "argument --policy: invalid choice: 'mlp'"),
    ],
)
def test_cli_pretrained_with_model_or_vecnormalize_or_an_unknown_kind_is_a_usage_error(argv, message, capsys):
    assert message in usage_error_of(["SimpleHopperDiverse-v0", *argv], capsys)


def test_cli_an_env_without_a_shipped_policy_is_a_usage_error_naming_the_shipped_ones(capsys):
    message = usage_error_of(["Pendulum-v1"], capsys)
    assert "no --model given, and sb3-npg ships no policy for 'Pendulum-v1'" in message
    assert "SimpleHopperDiverse-v0 (linear, rff)" in message
    assert "argument --policy: sb3-npg ships no policy" in usage_error_of(["Pendulum-v1", "--policy", "rff"], capsys)


def test_cli_another_configuration_of_a_task_gets_its_diverse_shipped_policy_said_in_one_line(capsys):
    robustness = importlib.import_module("simplepol_envs.robustness")
    args = robustness.parse_args(["SimpleSwimmerPeaked-v0", "--policy", "linear"])
    assert args.model in (shipped("SimpleSwimmerDiverse-v0", "linear"), [shipped("SimpleSwimmerDiverse-v0", "linear")])
    assert capsys.readouterr().err.strip().splitlines() == [
        "No policy is shipped for SimpleSwimmerPeaked-v0: using the one of SimpleSwimmerDiverse-v0, the same task "
        "in its Diverse configuration"
    ]


def test_cli_without_a_package_that_ships_policies_says_to_pass_model(capsys, monkeypatch):
    from simplepol_envs import pretrained

    entry_points = importlib.metadata.entry_points
    monkeypatch.setattr(
        importlib.metadata,
        "entry_points",
        lambda **selection: (
            [] if selection.get("group") == pretrained.PRETRAINED_ENTRY_POINT_GROUP else entry_points(**selection)
        ),
    )
    message = usage_error_of(["SimpleHopperDiverse-v0"], capsys)
    assert "No installed package ships pretrained policies" in message and "pass --model" in message


def test_cli_sb3_npg_registers_its_shipped_policies_and_their_console_script():
    config = configparser.ConfigParser()
    config.read(ROOT / "setup.cfg")
    entry_points = config["options.entry_points"]
    assert entry_points["simplepol_envs.pretrained"].split() == ["sb3_npg", "=", "sb3_npg.pretrained:shipped_model"]
    assert "sb3-npg-pretrained = sb3_npg.cli:pretrained" in entry_points["console_scripts"]


def usage_error_of(argv, capsys) -> str:
    """:return: the usage error of :func:`cli.parse_command_line` with the shared parser"""
    with pytest.raises(SystemExit) as stopped:
        cli.parse_command_line(parser(), argv)
    assert stopped.value.code == 2
    return capsys.readouterr().err


@pytest.mark.slow
def test_cli_play_records_the_shipped_policy_from_the_env_id_alone(tmp_path, capsys):
    from simplepol_envs import play

    play.main(
        [
            "SimpleHopperDiverse-v0",
            "--out",
            str(tmp_path),
            "--max-episode-steps",
            "40",
            "--no-perturbation",
            "--width",
            "64",
            "--height",
            "64",
        ]
    )
    assert (tmp_path / "play.mp4").stat().st_size > 0
    assert f"wrote {tmp_path / 'play.mp4'}" in capsys.readouterr().out


def _zoo_run_with_env_kwargs(root: Path, env_kwargs: str) -> str:
    """An rl-zoo run folder of Hopper-v5 whose config.yml holds ``env_kwargs`` (a YAML flow mapping)."""
    settings = root / "npg" / "Hopper-v5_1" / "Hopper-v5"
    settings.mkdir(parents=True)
    (settings / "config.yml").write_text(
        f"!!python/object/apply:collections.OrderedDict\n- - - env_kwargs\n    - {env_kwargs}\n"
    )
    return str(settings.parent)


def test_cli_a_zoo_runs_model_plays_on_the_env_its_run_made_updated_by_env_kwargs(tmp_path, capsys):
    run = _zoo_run_with_env_kwargs(tmp_path / "a", "{frame_skip: 2, reset_noise_scale: 0.1}")
    args = cli.parse_command_line(parser(), ["Hopper-v5", "--model", run])
    assert args.env_kwargs == {"frame_skip": 2, "reset_noise_scale": 0.1}
    args = cli.parse_command_line(parser(), ["Hopper-v5", "--model", run, "--env-kwargs", "frame_skip:4"])
    assert args.env_kwargs == {"frame_skip": 4, "reset_noise_scale": 0.1}  # the command line wins, as in enjoy
    assert cli.parse_command_line(parser(), ["Hopper-v5", "--model", "m.zip"]).env_kwargs == {}  # not a zoo run
    other = _zoo_run_with_env_kwargs(tmp_path / "b", "{frame_skip: 3}")
    with pytest.raises(SystemExit) as stopped:
        cli.parse_command_line(parser(many_models=True), ["Hopper-v5", "--model", run, other])
    message = capsys.readouterr().err
    assert stopped.value.code == 2 and "the runs made their envs with different env_kwargs" in message
    assert cli.parse_command_line(parser(many_models=True), ["Hopper-v5", "--model", run, run]).env_kwargs == {
        "frame_skip": 2,
        "reset_noise_scale": 0.1,
    }


# -- one program, simplepol COMMAND, and the old names --------------------------------------------------------------


def test_cli_simplepol_help_lists_its_commands(capsys):
    assert simplepol_main.run(["--help"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("usage: simplepol {play,getup,robustness,filmstrip} ...")
    assert all(f"\n  {tool} " in out for tool in TOOLS)
    assert simplepol_main.run([]) == 2  # nothing: the usage, on stderr
    assert simplepol_main.run(["plya"]) == 2 and "unknown command 'plya'" in capsys.readouterr().err


def test_cli_python_m_simplepol_envs_is_the_simplepol_program():
    result = subprocess.run(
        [sys.executable, "-m", "simplepol_envs", "--help"], capture_output=True, text=True, check=True, timeout=120
    )
    assert "usage: simplepol {play,getup,robustness,filmstrip}" in result.stdout


@pytest.mark.parametrize("tool", TOOLS)
def test_cli_simplepol_command_hands_its_flags_to_the_tool(tool, capsys):
    with pytest.raises(SystemExit) as stopped:
        simplepol_main.run([tool, "--help"])
    assert stopped.value.code == 0 and capsys.readouterr().out.startswith(f"usage: simplepol {tool} ")


@pytest.mark.parametrize("tool", TOOLS)
def test_cli_old_script_names_say_the_new_form_once_then_work(tool, capsys, monkeypatch):
    monkeypatch.setattr(sys, "argv", [f"simplepol-{tool}", "--help"])
    with pytest.raises(SystemExit) as stopped:
        getattr(simplepol_main, tool)()
    assert stopped.value.code == 0
    captured = capsys.readouterr()
    assert captured.err == (
        f"warning: simplepol-{tool} is deprecated and will be removed in the next release; use simplepol {tool}\n"
    )
    assert captured.out.startswith(f"usage: simplepol {tool} ")


@pytest.mark.parametrize(
    ("tool", "old", "new", "dest"),
    [
        ("play", ["--pretrained", "linear"], "--policy", "policy"),
        ("play", ["--steps", "7"], "--max-episode-steps", "max_episode_steps"),
        ("robustness", ["--max-steps", "7"], "--max-episode-steps", "max_episode_steps"),
        ("getup", ["--pretrained", "linear"], "--policy", "policy"),
    ],
)
def test_cli_old_option_spellings_work_with_one_deprecation_line(tool, old, new, dest, capsys):
    module = importlib.import_module(f"simplepol_envs.{tool}")
    args = module.parse_args(["SimpleHopperDiverse-v0", *old])
    assert getattr(args, dest) in (7, "linear", ["linear"])
    err = capsys.readouterr().err
    assert err == f"warning: {old[0]} is deprecated and will be removed in the next release; use {new}\n"


@pytest.mark.parametrize("tool", TOOLS)
def test_cli_out_that_is_a_file_or_below_one_is_a_usage_error_naming_it(tool, tmp_path, capsys):
    file = tmp_path / "notes.txt"
    file.write_text("")
    module = importlib.import_module(f"simplepol_envs.{tool}")
    for out in (file, file / "below"):
        with pytest.raises(SystemExit) as stopped:
            module.parse_args(["SimpleHopperDiverse-v0", "--out", str(out)])
        assert stopped.value.code == 2 and f"argument --out: {out} is" in capsys.readouterr().err
