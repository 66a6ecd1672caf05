"""
The experiment runner end to end on tiny budgets: grids, zoo runs, evaluation, reports from the event files,
the command line's errors, the Ray path against a local head, and both notebooks.
"""

import ast
import configparser
import dataclasses
import json
import math
import socket
from pathlib import Path

import nbclient
import nbformat
import pandas as pd
import pytest
from runner_helpers import (
    FAST,
    ROOT,
    TABLE1_ARGS,
    TABLE1_RUNS,
    cli,
    scalars,
)

from sb3_npg import NPG
from sb3_npg import cli as sb3_npg_cli
from sb3_npg.configs import config_file
from sb3_npg.experiments import EXPERIMENTS, Experiment, Variant, build_grid, paper, results, tables
from sb3_npg.experiments.__main__ import main
from sb3_npg.experiments.evaluations import robustness_env
from sb3_npg.experiments.grid import parse_params, parse_policy_kwargs
from sb3_npg.experiments.layout import (
    MARKER_FILE,
    model_damage,
    model_path,
)
from sb3_npg.experiments.markdown import diagnostics_markdown
from sb3_npg.experiments.report import REPORTS, get_report, write_report
from sb3_npg.experiments.spec import algorithm_class, hyperparameters

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
ROBUSTNESS_ARGS = ["robustness", *FAST, "--robustness-episodes", "1", "--only", "linear__SimpleSwimmer*"]


@pytest.fixture(scope="module")
def robustness_out(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The robustness experiment for the linear Swimmer (Peaked and Diverse), tiny, reported."""
    out = tmp_path_factory.mktemp("robustness")
    assert main(["run", *ROBUSTNESS_ARGS, "--parallel-runs", "2", "--out", str(out)]) == 0
    assert main(["report", "robustness", "--out", str(out)]) == 0
    return out


# -- grids ---------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", EXPERIMENTS)
def test_every_experiment_builds_its_grid(name: str, tmp_path: Path) -> None:
    experiment = EXPERIMENTS[name]
    specs = build_grid(name, seeds=2, budget=0.5)
    assert len(specs) == len(experiment.envs) * len(experiment.variants) * 2
    assert len({spec.run_id for spec in specs}) == len(specs)
    for spec in specs:
        entry = hyperparameters(spec.config, spec.env_id)
        # A clocked experiment's runs train for its clock, its steps a cap.
        steps = experiment.steps or round(0.5 * float(entry["n_timesteps"]))
        assert spec.n_timesteps == steps
        command = spec.command(tmp_path)
        assert command[1:4] == ["-m", "sb3_npg.zoo", "train"]
        assert command[command.index("--algo") + 1] == spec.algo
        assert Path(command[command.index("-conf") + 1]).is_file()
        assert command[command.index("-f") + 1] == str(tmp_path / experiment.runs_folder / spec.run_id)
        assert command[command.index("-n") + 1] == str(spec.n_timesteps)
        for _, value in spec.params:
            ast.parse(value, mode="eval")  # the zoo evaluates every -params value
        assert (spec.robustness_env is not None) == ("robustness" in experiment.evaluations)


def test_grids_hold_the_papers_settings() -> None:
    def params(name: str) -> dict[str, dict[str, str]]:
        return {spec.variant: dict(spec.params) for spec in build_grid(name, seeds=1)}

    table1 = build_grid("table1", seeds=3)
    assert len(table1) == 6 * 3 * 3 and {spec.algo for spec in table1} == {"npg", "trpo"}
    assert [spec.run_id for spec in build_grid("table2", seeds=3)] == [spec.run_id for spec in table1]
    assert {spec.experiment for spec in build_grid("table2")} == {"table1"}  # the same runs
    assert params("cg")["cg0"]["cg_max_steps"] == "0"
    assert parse_policy_kwargs(params("cg")["cg0"]["policy_kwargs"]) == {"n_features": 300}
    assert parse_policy_kwargs(params("capacity")["rff100"]["policy_kwargs"])["n_features"] == 100
    assert params("capacity")["mlp"]["policy"] == "'MlpPolicy'"
    assert {float(p["gae_lambda"]) for p in params("gae").values()} == {0.0, 0.5, 0.9, 0.97, 1.0}
    assert "fixed_step_size" in params("step_size")["alpha0.25"]
    robustness = build_grid("robustness", seeds=1)
    assert "SimpleSwimmerTerminate-v0" not in {spec.env_id for spec in robustness}
    assert {spec.robustness_env for spec in robustness if "Walker" in spec.env_id} == {"SimpleWalkerPeaked-v0"}
    # Filters and overrides.
    only = build_grid("table1", seeds=2, only=["linear__Hopper*"], extra_params=parse_params(["n_steps:500"]))
    assert [spec.run_id for spec in only] == ["linear__Hopper-v5__seed0", "linear__Hopper-v5__seed1"]
    assert all(dict(spec.params) == {"n_steps": "500"} for spec in only)


def test_grid_errors() -> None:
    with pytest.raises(ValueError, match="Unknown experiment"):
        build_grid("table3")
    with pytest.raises(ValueError, match="budget"):
        build_grid("gae", budget=0)
    with pytest.raises(ValueError, match="key:value"):
        parse_params(["n_steps"])
    assert parse_policy_kwargs("dict(n_features=500, log_std_init=0.0)") == {"n_features": 500, "log_std_init": 0.0}
    assert parse_policy_kwargs("{'a': [1, 2]}") == {"a": [1, 2]}
    with pytest.raises(ValueError):
        parse_policy_kwargs("dict(a=os.system('x'))")
    with pytest.raises(ValueError, match="is not a simplepol_envs id"):
        robustness_env("Hopper-v5")


def test_steps_give_every_run_the_same_budget_whatever_its_config_says() -> None:
    specs = build_grid("table1", seeds=1, steps=1_000_000, only=["rff__Ant-v5__*", "linear__Hopper-v5__*"])
    assert [spec.n_timesteps for spec in specs] == [1_000_000, 1_000_000]
    assert {spec.n_timesteps for spec in build_grid("table1", seeds=1, only=["rff__Ant-v5__*"])} == {30_000_000}
    with pytest.raises(ValueError, match="steps must be an integer >= 1"):
        build_grid("table1", steps=0)


def test_steps_and_budget_together_are_a_usage_error(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exit_info:
        main(["list", "table1", "--steps", "1000", "--budget", "0.5"])
    assert exit_info.value.code == 2
    assert "--budget: not allowed with argument --steps" in capsys.readouterr().err


def test_algorithms_resolve_as_the_zoo_resolves_them() -> None:
    from rl_zoo3.utils import ALGOS
    from sb3_contrib import TRPO
    from stable_baselines3 import PPO

    assert algorithm_class("npg") is NPG and algorithm_class("trpo") is TRPO and algorithm_class("ppo") is PPO
    assert all(algorithm_class(name) is cls for name, cls in ALGOS.items())
    with pytest.raises(ValueError, match=r"unknown algorithm 'ppo2': the zoo trains one of a2c, ars, .*npg, ppo, "):
        algorithm_class("ppo2")


def test_an_unknown_algorithm_is_named_before_any_training(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    bogus = Experiment("bogus", "an unknown algorithm", ("Hopper-v5",), (Variant("x", "ppo2", "ppo.yml"),))
    monkeypatch.setitem(EXPERIMENTS, "bogus", bogus)
    assert main(["run", "bogus", "--seeds", "0", "--out", str(tmp_path)]) == 2
    assert "error: x__Hopper-v5__seed0: unknown algorithm 'ppo2': the zoo trains one of " in capsys.readouterr().err
    assert not list(tmp_path.iterdir())


def test_printed_commands_name_the_installed_config_files(tmp_path: Path) -> None:
    # `list` and run.json print commands that run from any folder, from a wheel install too (no zoo_configs/ there).
    for spec in build_grid("table1", seeds=1):
        command = spec.shell_command("results")
        assert command.startswith(f"python -m sb3_npg.zoo train --algo {spec.algo} --env {spec.env_id} -conf ")
        assert f" -conf {config_file(spec.config)} " in command and config_file(spec.config).is_absolute()


def test_list_without_an_experiment_lists_the_experiments(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["list"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0] == "experiments (`sb3-npg experiments list NAME` prints the runs of one):"
    assert out[1:] == [f"  {name:<11} {experiment.description}" for name, experiment in EXPERIMENTS.items()]


def test_the_runner_is_the_experiments_command_of_sb3_npg_and_its_old_script_an_alias() -> None:
    config = configparser.ConfigParser()
    config.read(Path(__file__).parents[1] / "setup.cfg")
    scripts = config["options.entry_points"]["console_scripts"]
    assert "sb3-npg = sb3_npg.cli:main" in scripts and "sb3-npg-experiments = sb3_npg.cli:experiments" in scripts
    assert sb3_npg_cli.COMMANDS["experiments"].module == main.__module__


def test_a_negative_save_freq_is_a_usage_error(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    with pytest.raises(SystemExit) as excinfo:
        main(["run", *TABLE1_ARGS, "--save-freq", "-5", "--out", str(tmp_path)])
    assert excinfo.value.code == 2
    assert "argument --save-freq: must be an integer >= 0 (0: no checkpoints), got '-5'" in capsys.readouterr().err
    assert not tmp_path.joinpath("table1").exists()


def test_n_workers_that_do_not_divide_a_batch_are_refused_before_training(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    args = ["table1", "--seeds", "0", "--budget", "1e-4", "--only", TABLE1_RUNS[0], "--out", str(tmp_path)]
    assert main(["run", *args, "-params", "n_steps:1000", "n_workers:3"]) == 2
    assert (
        "error: linear__Hopper-v5__seed0: n_workers=3 with n_envs=1 and n_steps=1000: each sampling worker steps "
        "whole env copies, so the batch of 1000 samples would be 3 copies of 333.333 steps, not an integer; choose "
        "n_workers dividing 1000, or set n_envs >= n_workers (and n_steps) yourself"
    ) in capsys.readouterr().err
    assert not tmp_path.joinpath("table1").exists()
    assert main(["list", *args, "-params", "n_steps:1000", "n_workers:4"]) == 0  # 4 copies of 250 steps


def test_a_ray_address_with_no_cluster_is_named(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    # A bound socket that does not listen: connections to it are refused at once.
    with socket.socket() as closed:
        closed.bind(("127.0.0.1", 0))
        address = f"127.0.0.1:{closed.getsockname()[1]}"
        assert main(["run", *TABLE1_ARGS, "--ray-address", address, "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert f"error: No Ray cluster answers at {address} (Connection refused): start one there" in err
    assert not list(tmp_path.glob("table1/*/"))  # no run started
    assert main(["run", *TABLE1_ARGS, "--ray-address", "head-node", "--out", str(tmp_path)]) == 2
    assert "--ray-address 'head-node' is not 'host:port' (e.g. 10.0.0.1:6379) nor 'auto'" in capsys.readouterr().err


def test_results_folder_resolves_a_relative_path_against_the_folder_jupyter_started_in(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # `SB3_NPG_RESULTS=results jupyter lab notebooks/` from the repository root: the kernel works in notebooks/.
    (tmp_path / "notebooks").mkdir()
    monkeypatch.chdir(tmp_path / "notebooks")
    monkeypatch.setenv("PWD", str(tmp_path))
    monkeypatch.setenv("SB3_NPG_RESULTS", "results")
    assert results.results_folder() == tmp_path / "results"
    monkeypatch.setenv("SB3_NPG_RESULTS", str(tmp_path / "elsewhere"))
    assert results.results_folder() == tmp_path / "elsewhere"
    monkeypatch.delenv("PWD")  # not started from a shell: the working directory
    monkeypatch.setenv("SB3_NPG_RESULTS", "results")
    assert results.results_folder() == tmp_path / "notebooks" / "results"
    monkeypatch.delenv("SB3_NPG_RESULTS")  # the default is relative to the notebook's folder
    assert results.results_folder("../results") == tmp_path / "results"


def test_model_damage_sees_a_model_cut_short(tmp_path: Path) -> None:
    import gymnasium as gym

    path = tmp_path / "model.zip"
    NPG("LinearPolicy", gym.make("Pendulum-v1"), n_steps=64, device="cpu").save(path)
    assert model_damage(path) is None
    whole = path.read_bytes()
    # Cut to a third, the file still opens as a zip: the last torch archive stored in it (policy.pth, ...).
    path.write_bytes(whole[: len(whole) // 3])
    assert model_damage(path) == "damaged (no 'data' member: cut short, or not an SB3 model)"
    path.write_bytes(whole[:1000])
    assert model_damage(path) == "damaged (BadZipFile: File is not a zip file)"
    assert model_damage(tmp_path / "none.zip") == "missing"


def test_every_experiment_names_a_report(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    assert {name: get_report(experiment) for name, experiment in EXPERIMENTS.items()} == {
        "table1": REPORTS["table1"],
        "table2": REPORTS["table2"],
        **{name: REPORTS["finals"] for name in ("capacity", "cg", "robustness", "step_size", "gae")},
        "peers": REPORTS["peers"],
    }
    # A report nobody wrote is named before any run is read.
    monkeypatch.setitem(EXPERIMENTS, "gae", dataclasses.replace(EXPERIMENTS["gae"], report="table9"))
    with pytest.raises(
        ValueError, match="'gae' names the report 'table9': expected one of table1, table2, finals, peers"
    ):
        write_report("gae", tmp_path)


def test_training_diagnostics_average_each_quarter_of_the_iterations() -> None:
    npg_spec, trpo_spec = build_grid("table1", seeds=1, only=["linear__Hopper*", "trpo__Hopper*"])

    def logged(values: list[float]) -> pd.DataFrame:
        return pd.DataFrame({"step": range(1, len(values) + 1), "value": values})

    agreement = [0.8, 0.6, 0.4, 0.2, 0.1, 0.0, -0.1, 0.1]
    npg_run = results.Run(
        npg_spec,
        Path("npg"),
        {
            "train/grad_agreement": logged(agreement),
            "train/std": logged([1.0, 0.9, 0.8, 0.7, 0.6, 0.5, 0.4, 0.3]),
            "rollout/ep_rew_mean": logged([-5.0, 12.0]),
        },
    )
    trpo_run = results.Run(trpo_spec, Path("trpo"), {"rollout/ep_rew_mean": logged([3.0])})
    table = tables.training_diagnostics([npg_run, trpo_run])
    npg, trpo = table.iloc[0], table.iloc[1]
    assert npg["iterations"] == 8 and npg["return_last"] == 12.0
    assert [npg[f"agreement_q{q}"] for q in range(1, 5)] == pytest.approx([0.7, 0.3, 0.05, 0.0])
    assert [npg[f"std_q{q}"] for q in range(1, 5)] == pytest.approx([0.95, 0.75, 0.55, 0.35])
    assert all(math.isnan(npg[f"kl_q{q}"]) for q in range(1, 5))  # not logged here
    assert trpo["iterations"] == 0 and math.isnan(trpo["agreement_q1"]) and trpo["return_last"] == 3.0
    markdown = diagnostics_markdown(table)
    assert "| Hopper-v5 | linear | 0 | 8 | 0.70 | 0.30 | 0.05 | 0.00 | 0.95 | 0.75 | 0.55 | 0.35 | 12 |" in markdown
    assert "| Hopper-v5 | trpo | 0 | 0 |  |  |  |  |  |  |  |  | 3 |" in markdown


# -- run and report ------------------------------------------------------------------------------------------------


@pytest.mark.slow
def test_runs_are_ordinary_zoo_runs(table1_out: Path) -> None:
    for run_id in TABLE1_RUNS:
        run_dir = table1_out / "table1" / run_id
        marker = json.loads((run_dir / MARKER_FILE).read_text())
        env_id = marker["spec"]["env_id"]
        zoo_run = run_dir / "npg" / f"{env_id}_1"
        assert (zoo_run / f"{env_id}.zip").is_file()
        assert (zoo_run / env_id / "vecnormalize.pkl").is_file()
        assert (zoo_run / env_id / "config.yml").is_file()
        config = config_file(marker["spec"]["config"])
        assert marker["command"].startswith(f"python -m sb3_npg.zoo train --algo npg --env {env_id} -conf {config} ")
        assert marker["num_timesteps"] >= marker["spec"]["n_timesteps"]
        assert {"stable-baselines3", "torch", "rl_zoo3"} <= set(marker["versions"])
        tags = scalars(run_dir)
        assert {"rollout/ep_rew_mean", "time/episodes", "final/return_stoc", "final/return_mean"} <= set(tags)
        # SB3 writes an iteration's train/* values with the next iteration's rollout/* ones.
        assert ("train/kl" in tags) == (len(tags["rollout/ep_rew_mean"]) > 1)


@pytest.mark.slow
def test_report_numbers_come_from_the_event_files(table1_out: Path) -> None:
    folder = table1_out / "report"
    table1 = pd.read_csv(folder / "table1.csv")
    curves = pd.read_csv(folder / "table1_curves.csv")
    table2 = pd.read_csv(folder / "table2.csv")
    for run_id in TABLE1_RUNS:
        variant = run_id.split("__")[0]
        run_dir = table1_out / "table1" / run_id
        tags = scalars(run_dir)
        evaluation = json.loads((run_dir / "evaluation.json").read_text())
        for metric in ("stoc", "mean"):
            row = table1[(table1["variant"] == variant) & (table1["metric"] == metric)].iloc[0]
            assert row["mean"] == pytest.approx(tags[f"final/return_{metric}"][-1][1])
            assert row["mean"] == pytest.approx(evaluation[metric]["return_mean"], rel=1e-6)
            assert row["seeds"] == 1
        assert table1[table1["variant"] == variant]["paper"].tolist() == [
            paper.TABLE1["Hopper-v5"][f"{variant}_stoc"],
            paper.TABLE1["Hopper-v5"][f"{variant}_mean"],
        ]
        curve = curves[curves["variant"] == variant]
        assert curve["step"].tolist() == [step for step, _ in tags["rollout/ep_rew_mean"]]
        assert curve["return"].to_numpy() == pytest.approx([value for _, value in tags["rollout/ep_rew_mean"]])
        assert curve["episodes"].tolist() == [value for _, value in tags["time/episodes"]]
        # The tiny runs stay below the paper's threshold; a threshold they reach gives the logged episode count.
        row = table2[table2["variant"] == variant].iloc[0]
        assert (
            row["reached"] == 0 and math.isnan(row["episodes"]) and row["paper"] == paper.TABLE2["Hopper-v5"][variant]
        )
        _, best = max(tags["rollout/ep_rew_mean"], key=lambda item: item[1])
        first_step = next(step for step, value in tags["rollout/ep_rew_mean"] if value >= best)
        episodes, steps = results.first_reach(curve, best)
        assert steps == first_step and episodes == dict(tags["time/episodes"])[first_step]
        assert math.isnan(results.first_reach(curve, best + 1)[0])
    markdown = (folder / "table1.md").read_text()
    assert "| Hopper-v5 |" in markdown and "3466" in markdown and "not run" in markdown
    linear = table1[(table1["variant"] == "linear") & (table1["metric"] == "stoc")]["mean"].iloc[0]
    assert f"| Hopper-v5 | {linear:.0f} | 3466 |" in markdown
    assert "not reached in" in (folder / "table2.md").read_text()
    for png in ("table1_curves.png", "table2_curves.png"):
        assert (folder / png).read_bytes()[:8] == PNG_SIGNATURE


@pytest.mark.slow
def test_a_ppo_variant_trains_and_is_evaluated(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from stable_baselines3 import PPO

    variant = Variant("ppo", "ppo", "ppo.yml", label="PPO MLP")
    monkeypatch.setitem(EXPERIMENTS, "ppo", Experiment("ppo", "PPO on the Hopper", ("Hopper-v5",), (variant,)))
    # 1e-4 of the config's 1e6 steps: one iteration of 256 steps (minibatches of 32).
    args = ["ppo", "--seeds", "0", "--budget", "1e-4", "-params", "n_steps:256", "--eval-episodes", "2"]
    assert main(["run", *args, "--parallel-runs", "1", "--out", str(tmp_path)]) == 0
    run_dir = tmp_path / "ppo" / "ppo__Hopper-v5__seed0"
    evaluation = json.loads((run_dir / "evaluation.json").read_text())
    assert evaluation["num_timesteps"] == 256 and evaluation["vecnormalize"]
    assert all(len(evaluation[mode]["returns"]) == 2 for mode in ("stoc", "mean"))
    (run,) = results.load_runs(tmp_path, "ppo")
    assert PPO.load(model_path(run_dir, run.spec), device="cpu").num_timesteps == 256
    assert scalars(run_dir)["final/return_mean"][-1][1] == pytest.approx(evaluation["mean"]["return_mean"])
    assert main(["report", "ppo", "--out", str(tmp_path)]) == 0
    table = pd.read_csv(tmp_path / "report" / "ppo.csv").set_index("metric")
    assert table.loc["stoc", "mean"] == pytest.approx(evaluation["stoc"]["return_mean"], rel=1e-6)
    assert "| Hopper-v5 | PPO MLP | 1 |" in (tmp_path / "report" / "ppo.md").read_text()


@pytest.mark.slow
def test_trpo_episodes_come_from_the_monitor_files(table1_out: Path) -> None:
    # TRPO logs no time/episodes: the report counts Monitor episodes; check that against NPG's own count.
    run_dir = table1_out / "table1" / TABLE1_RUNS[0]
    (run,) = [run for run in results.load_runs(table1_out, "table1") if run.spec.run_id == TABLE1_RUNS[0]]
    logged = results.learning_curve(run)
    del run.scalars["time/episodes"]
    counted = results.learning_curve(run)
    assert counted["episodes"].tolist() == logged["episodes"].tolist()
    assert model_path(run_dir, run.spec).is_file()


@pytest.mark.slow
def test_robustness_report(robustness_out: Path) -> None:
    folder = robustness_out / "report"
    summary = pd.read_csv(folder / "robustness_distance.csv")
    assert set(summary["configuration"]) == {"Peaked", "Diverse"} and set(summary["perturbation"]) == {"turn"}
    assert len(summary) == 2 * 7 and (summary["episodes"] == 1).all()
    for configuration in ("Peaked", "Diverse"):
        run_dir = robustness_out / "robustness" / f"linear__SimpleSwimmer{configuration}-v0__seed0"
        episodes = pd.read_csv(run_dir / "robustness.csv")
        ours = summary[summary["configuration"] == configuration].sort_values("magnitude")
        assert ours["distance_mean"].to_numpy() == pytest.approx(
            episodes.sort_values("magnitude")["distance"].to_numpy()
        )
    markdown = (folder / "robustness.md").read_text()
    assert "| Swimmer | linear | Peaked | turn | 1 |" in markdown
    diagnostics = pd.read_csv(folder / "robustness_diagnostics.csv")
    assert sorted(diagnostics["env"]) == ["SimpleSwimmerDiverse-v0", "SimpleSwimmerPeaked-v0"]
    for row in diagnostics.itertuples():
        run_dir = robustness_out / "robustness" / f"linear__{row.env}__seed0"
        assert row.iterations == len(scalars(run_dir).get("train/grad_agreement", []))
    assert (folder / "robustness_distance.png").read_bytes()[:8] == PNG_SIGNATURE


# -- Ray -----------------------------------------------------------------------------------------------------------


@pytest.mark.slow
def test_ray_gives_the_same_report_as_the_local_path(
    ray_head: tuple[str, dict[str, str]], table1_out: Path, tmp_path: Path
) -> None:
    address, env = ray_head
    out = tmp_path / "ray-results"
    result = cli("run", *TABLE1_ARGS, "--ray-address", address, "--out", str(out), env=env)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "2 to run" in result.stdout and result.stdout.count("] done ") == 2
    assert main(["report", "table1", "--out", str(out)]) == 0
    for name in ("table1.csv", "table1_curves.csv"):
        assert (out / "report" / name).read_text() == (table1_out / "report" / name).read_text()
    again = cli("run", *TABLE1_ARGS, "--ray-address", address, "--out", str(out), env=env)
    assert again.returncode == 0 and "2 done, 0 to run" in again.stdout


# -- notebooks -----------------------------------------------------------------------------------------------------


@pytest.mark.slow
@pytest.mark.parametrize(("notebook", "fixture"), [("learning_curves", "table1_out"), ("robustness", "robustness_out")])
def test_notebook_executes(notebook: str, fixture: str, request: pytest.FixtureRequest, monkeypatch) -> None:
    out = request.getfixturevalue(fixture)
    # As `SB3_NPG_RESULTS=<name> jupyter lab notebooks/` from the folder above the results: the kernel works in
    # notebooks/, and the relative path is read against the folder Jupyter was started in ($PWD).
    monkeypatch.setenv("PWD", str(out.parent))
    monkeypatch.setenv("SB3_NPG_RESULTS", out.name)
    book = nbformat.read(ROOT / "notebooks" / f"{notebook}.ipynb", as_version=4)
    client = nbclient.NotebookClient(
        book, timeout=300, kernel_name="python3", resources={"metadata": {"path": str(ROOT / "notebooks")}}
    )
    client.execute()
    outputs = [output for cell in book.cells if cell.cell_type == "code" for output in cell.outputs]
    assert not [output for output in outputs if output.output_type == "error"]
    images = [output for output in outputs if "image/png" in output.get("data", {})]
    assert len(images) >= 2
    text = "".join(output.get("text", "") for output in outputs)
    assert f"results folder: {out}\n" in text
    assert f"2 finished runs in {out}" in text if notebook == "learning_curves" else "2 finished runs" in text
    markdown = [output["data"]["text/markdown"] for output in outputs if "text/markdown" in output.get("data", {})]
    assert markdown and all("| --- |" in table or "|---|" in table for table in markdown)


# -- the shared vocabulary: --seeds a list, -params checked before launching, --parallel-runs, --out a folder --------

ONE_RUN = ["table1", "--seeds", "0", "--budget", "1e-4", "--only", TABLE1_RUNS[0]]


def test_seeds_is_a_list_of_seeds(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    assert main(["list", "table1", "--seeds", "0", "3", "--only", "linear__Swimmer-v5__*", "--out", str(tmp_path)]) == 0
    listed = [line.split()[1] for line in capsys.readouterr().out.splitlines()]
    assert listed == ["linear__Swimmer-v5__seed0:", "linear__Swimmer-v5__seed3:"]


def test_one_seed_above_zero_says_it_is_a_seed_not_the_count_it_was(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    assert main(["list", "table1", "--seeds", "3", "--only", "linear__Swimmer-v5__*", "--out", str(tmp_path)]) == 0
    captured = capsys.readouterr()
    assert [line.split()[1] for line in captured.out.splitlines()] == ["linear__Swimmer-v5__seed3:"]
    assert "this runs seed 3 only (for seeds 0 to 2, pass --seeds 0 1 2)" in captured.err


@pytest.mark.parametrize(
    ("params", "message"),
    [
        ("n_steps:abc", "-params n_steps:abc: the value 'abc' is not a Python expression that evaluates"),
        ("delta:-1", "-params delta:-1: delta must be a positive number or a schedule"),
    ],
)
def test_params_the_zoo_or_npg_would_refuse_are_a_usage_error_before_launching(
    params: str, message: str, capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    assert main(["run", *ONE_RUN, "-params", params, "--out", str(tmp_path)]) == 2
    assert message in capsys.readouterr().err
    assert not tmp_path.joinpath("table1").exists()  # nothing launched


def test_a_linear_delta_schedule_in_params_is_accepted(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    assert main(["list", *ONE_RUN, "-params", "delta:'lin_0.1'", "--out", str(tmp_path)]) == 0


def test_old_runner_spellings_work_with_one_deprecation_line(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    old = ["list", *ONE_RUN, "--params", "n_steps:500", "--out", str(tmp_path)]
    assert main(old) == 0
    captured = capsys.readouterr()
    assert captured.err.count("deprecated") == 1 and "use --hyperparams" in captured.err
    assert "-params n_steps:500" in captured.out
    with pytest.raises(SystemExit) as stopped:  # --workers still reads its number, with the new name's check
        main(["run", *TABLE1_ARGS, "--workers", "0", "--out", str(tmp_path)])
    assert stopped.value.code == 2 and "--workers: must be an integer >= 1" in capsys.readouterr().err


@pytest.mark.parametrize("command", ["run", "report"])
def test_out_that_is_a_file_is_a_usage_error_naming_it(
    command: str, capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    file = tmp_path / "results.txt"
    file.write_text("")
    args = TABLE1_ARGS if command == "run" else ["table1"]
    for out in (file, file / "below"):
        with pytest.raises(SystemExit) as stopped:
            main([command, *args, "--out", str(out)])
        assert stopped.value.code == 2 and f"argument --out: {out} is" in capsys.readouterr().err
