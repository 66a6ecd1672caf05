"""
The experiment runner end to end on tiny budgets: grids, zoo runs, evaluation, reports from the event files,
resume after an interrupt, damaged runs redone, trainings that end with a killed runner, the command line's errors,
the Ray path against a local head, and both notebooks.
"""

import ast
import configparser
import dataclasses
import hashlib
import json
import math
import os
import select
import shutil
import signal
import socket
import subprocess
import zipfile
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
    hold_env,
    is_alive,
    start_runner,
    wait_for_held_training,
)
from tensorboard.backend.event_processing.event_accumulator import SCALARS, EventAccumulator

from sb3_npg import NPG
from sb3_npg import cli as sb3_npg_cli
from sb3_npg.configs import config_file, read_config
from sb3_npg.experiments import EXPERIMENTS, Experiment, Variant, build_grid, paper, results, tables
from sb3_npg.experiments.__main__ import main
from sb3_npg.experiments.evaluations import robustness_env
from sb3_npg.experiments.execution import execute_run
from sb3_npg.experiments.grid import parse_params, parse_policy_kwargs
from sb3_npg.experiments.layout import (
    MARKER_FILE,
    SPEC_FILE,
    event_files,
    events_damage,
    model_damage,
    model_path,
    write_json,
)
from sb3_npg.experiments.markdown import diagnostics_markdown
from sb3_npg.experiments.report import REPORTS, get_report, write_report
from sb3_npg.experiments.resume import checkpoint_freq, newest_checkpoint, run_state
from sb3_npg.experiments.spec import algorithm_class, hyperparameters

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
ROBUSTNESS_ARGS = ["robustness", *FAST, "--robustness-episodes", "1", "--only", "linear__SimpleSwimmer*"]


def scalars(run_dir: Path) -> dict[str, list[tuple[int, float]]]:
    """All scalars of a run, read with tensorboard's EventAccumulator independently of the report."""
    (folder,) = {path.parent for path in (run_dir / "tb").glob("*/*/events.out.tfevents.*")}
    accumulator = EventAccumulator(str(folder), size_guidance={SCALARS: 0})
    accumulator.Reload()
    return {tag: [(e.step, e.value) for e in accumulator.Scalars(tag)] for tag in accumulator.Tags()[SCALARS]}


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


# -- resume --------------------------------------------------------------------------------------------------------


@pytest.mark.slow
def test_interrupted_grid_resumes_and_finishes_only_the_rest(table1_out: Path, tmp_path: Path) -> None:
    out = tmp_path / "results"
    shutil.copytree(table1_out / "table1", out / "table1")
    done, redo = (out / "table1" / run_id for run_id in TABLE1_RUNS)
    shutil.rmtree(redo)
    kept = {path: path.stat().st_mtime_ns for path in done.rglob("*") if path.is_file()}

    # Interrupt (Ctrl-C) the grid while the second run trains: it is left half-written. Its training blocks
    # until signalled and says when it started, so the interrupt always arrives while it runs.
    hold = tmp_path / "hold"
    runner = start_runner("run", *TABLE1_ARGS, "--parallel-runs", "1", "--out", str(out), env=hold_env(hold))
    training = wait_for_held_training(hold, runner)
    runner.send_signal(signal.SIGINT)
    output, _ = runner.communicate(timeout=120)
    assert runner.returncode == 130, output
    assert "1 done, 1 to run" in output and "run the same command again" in output
    assert not is_alive(training)  # the runner stopped its training before it ended
    assert redo.is_dir() and not (redo / MARKER_FILE).exists()
    assert not (redo / "npg" / "Hopper-v5_1" / "Hopper-v5.zip").exists()

    rerun = cli("run", *TABLE1_ARGS, "--parallel-runs", "2", "--out", str(out))
    assert rerun.returncode == 0, rerun.stdout + rerun.stderr
    assert "1 done, 1 to run" in rerun.stdout and f"done {redo.name}" in rerun.stdout
    assert {path: path.stat().st_mtime_ns for path in done.rglob("*") if path.is_file()} == kept
    assert (redo / MARKER_FILE).is_file()
    # The redone run gives the numbers of the first one: training and evaluation are seeded.
    assert main(["report", "table1", "--out", str(out)]) == 0
    pd.testing.assert_frame_equal(
        pd.read_csv(out / "report" / "table1_curves.csv"), pd.read_csv(table1_out / "report" / "table1_curves.csv")
    )
    pd.testing.assert_frame_equal(
        pd.read_csv(out / "report" / "table1.csv"), pd.read_csv(table1_out / "report" / "table1.csv")
    )
    again = cli("run", *TABLE1_ARGS, "--out", str(out))
    assert again.returncode == 0 and "2 done, 0 to run" in again.stdout


@pytest.mark.slow
def test_a_finished_run_with_other_evaluation_settings_is_evaluated_again_with_its_model_kept(
    table1_out: Path, tmp_path: Path
) -> None:
    out = tmp_path / "results"
    shutil.copytree(table1_out / "table1", out / "table1")
    run_dir = out / "table1" / TABLE1_RUNS[0]
    trained = _digests(run_dir / "npg")
    before = {name: (run_dir / name).read_bytes() for name in ("run.json", "evaluation.json", SPEC_FILE)}
    args = [*TABLE1_ARGS[:-2], TABLE1_RUNS[0], "--eval-episodes", "3", "--out", str(out)]  # was 2
    (spec,) = build_grid("table1", budget=1e-4, seeds=1, only=TABLE1_RUNS[:1], extra_params={"n_steps": "1000"})
    assert run_state(dataclasses.replace(spec, eval_episodes=3), out) == "unevaluated"
    assert cli("list", *args).stdout.startswith(f"unevaluated {TABLE1_RUNS[0]}:")
    assert main(["run", *args]) == 0
    assert run_state(dataclasses.replace(spec, eval_episodes=3), out) == "done"
    assert run_state(dataclasses.replace(spec, eval_episodes=2), out) == "unevaluated"
    evaluation = json.loads((run_dir / "evaluation.json").read_text())
    assert (
        len(evaluation["stoc"]["returns"]) == 3 and json.loads((run_dir / SPEC_FILE).read_text())["eval_episodes"] == 3
    )
    assert _digests(run_dir / "npg") == trained and sorted(path.name for path in run_dir.glob("train*.log")) == [
        "train.log"
    ]
    # The finished evaluation is kept, never overwritten: copied aside before the new one.
    (kept,) = (run_dir / "previous_evaluations").iterdir()
    assert {name: (kept / name).read_bytes() for name in before} == before
    # Another budget trains another model: still refused.
    assert run_state(dataclasses.replace(spec, n_timesteps=2 * spec.n_timesteps), out) == "different"


def _digests(folder: Path) -> dict[Path, str]:
    return {path: hashlib.sha256(path.read_bytes()).hexdigest() for path in folder.rglob("*") if path.is_file()}


def _rollout_steps(path: Path) -> list[int]:
    accumulator = EventAccumulator(str(path), size_guidance={SCALARS: 0})
    accumulator.Reload()
    return [event.step for event in accumulator.Scalars("rollout/ep_rew_mean")]


def test_checkpoint_frequency_is_whole_iterations() -> None:
    (npg,) = build_grid("table1", seeds=1, only=["linear__Hopper-v5__seed0"], extra_params={"n_steps": "1000"})
    (trpo,) = build_grid("table1", seeds=1, only=["trpo__Hopper-v5__seed0"])
    assert npg.rollout_steps() == 1000 and trpo.rollout_steps() == 2048  # n_steps 1024, n_envs 2
    assert checkpoint_freq(npg, 1500) == 2000 and checkpoint_freq(npg, 1000) == 1000
    assert checkpoint_freq(trpo, 500_000) == 501_760 and checkpoint_freq(trpo, 0) == -1
    assert npg.normalized() and trpo.normalized()
    assert not dataclasses.replace(npg, params=(("normalize", "False"),)).normalized()


def test_params_give_each_run_sampling_workers() -> None:
    workers = parse_params(["n_workers:2"])
    (spec,) = build_grid("table1", seeds=1, only=["rff__Humanoid-v5__seed0"], extra_params=workers)
    command = spec.command("out")
    assert command[command.index("-params") + 1 :] == ["n_workers:2"]
    # The zoo spreads the env copies to the workers and keeps the batch: the config entry's n_steps x n_envs.
    entry = read_config("npg_rff.yml")["Humanoid-v5"]
    assert spec.rollout_steps() == entry["n_steps"] * entry["n_envs"]


def _interrupted_run(out: Path, args: list[str]) -> Path:
    """The files an interrupted ``run ARGS`` leaves after a few checkpoints (no model, no evaluation, no marker)."""
    (spec,) = build_grid(
        "table1", seeds=1, steps=200_000, only=["linear__Swimmer-v5__seed0"], extra_params=parse_params(args)
    )
    spec = dataclasses.replace(spec, eval_episodes=1)
    run_dir = spec.folder(out)
    zoo = run_dir / "npg" / "Swimmer-v5_1"
    zoo.mkdir(parents=True)
    write_json(run_dir / SPEC_FILE, spec.to_dict())
    (run_dir / "train.log").write_text("$ python -m sb3_npg.zoo train ...\n")
    for steps in (2048, 4096, 6144):
        with zipfile.ZipFile(zoo / f"rl_model_{steps}_steps.zip", "w") as archive:
            archive.writestr("data", json.dumps({"num_timesteps": steps}))
    (zoo / "0.monitor.csv").write_text('#{"t_start": 0}\nr,l,t\n1.0,1000,1.0\n')
    events = run_dir / "tb" / "Swimmer-v5" / "NPG_1"
    events.mkdir(parents=True)
    (events / "events.out.tfevents.0").write_bytes(b"")
    return run_dir


@pytest.mark.parametrize(
    ("settings", "differs"),
    [
        (["--steps", "300000", "-params", "n_steps:512"], "n_timesteps 200000 in the folder, 300000 here"),
        (["--steps", "200000", "-params", "n_steps:1024"], "params n_steps:512 in the folder, n_steps:1024 here"),
    ],
)
def test_an_interrupted_run_is_refused_never_overwritten_when_rerun_with_other_settings(
    settings: list[str], differs: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    run_dir = _interrupted_run(tmp_path, ["n_steps:512"])
    before = _digests(run_dir)
    grid = ["table1", "--seeds", "0", "--only", "linear__Swimmer-v5__seed0", *settings, "--eval-episodes", "1"]
    assert main(["list", *grid, "--out", str(tmp_path)]) == 0
    assert capsys.readouterr().out.startswith("different  linear__Swimmer-v5__seed0:")
    assert main(["run", *grid, "--save-freq", "2048", "--parallel-runs", "1", "--out", str(tmp_path)]) == 2
    error = capsys.readouterr().err
    assert "made with other settings; they are kept" in error and f"{run_dir}: {differs}" in error
    assert "use another --out, or delete them" in error
    assert _digests(run_dir) == before
    # The unit of work of both executors refuses it too (a Ray task, a runner of an older command line).
    (spec,) = build_grid(
        "table1",
        seeds=1,
        steps=int(settings[1]),
        only=["linear__Swimmer-v5__seed0"],
        extra_params=parse_params(settings[3:]),
    )
    result = execute_run(dataclasses.replace(spec, eval_episodes=1).to_dict(), str(tmp_path), save_freq=2048)
    assert result["status"] == "failed" and differs in result["message"] and "it is kept" in result["message"]
    assert _digests(run_dir) == before


@pytest.mark.slow
def test_interrupted_run_continues_from_its_newest_intact_checkpoint(tmp_path: Path) -> None:
    # NPG linear on Hopper-v5, iterations of 1000 steps, a 4000-step budget (4e-3 of the config's 1e6).
    args = ["table1", "--seeds", "0", "--budget", "4e-3", "-params", "n_steps:1000", "--eval-episodes", "2"]
    args += ["--only", TABLE1_RUNS[0], "--out", str(tmp_path), "--save-freq", "1000"]
    (spec,) = build_grid("table1", budget=4e-3, seeds=1, only=TABLE1_RUNS[:1], extra_params={"n_steps": "1000"})
    spec = dataclasses.replace(spec, eval_episodes=2)
    assert spec.n_timesteps == 4000
    run_dir = spec.folder(tmp_path)
    first_part = run_dir / "npg" / "Hopper-v5_1"

    # The first part, stopped explicitly: the runner's own command for this run with a 3000-step budget exits
    # normally after checkpoints at 1000, 2000 and 3000 steps, leaving the run unfinished (no marker).
    run_dir.mkdir(parents=True)
    write_json(run_dir / SPEC_FILE, spec.to_dict())
    command = dataclasses.replace(spec, n_timesteps=3000).command(tmp_path, save_freq=1000)
    trained = subprocess.run(command, capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert trained.returncode == 0, trained.stdout + trained.stderr
    assert run_state(spec, tmp_path) == "incomplete"
    for steps in (1000, 2000, 3000):
        assert (first_part / f"rl_model_{steps}_steps.zip").is_file()
        assert (first_part / f"rl_model_vecnormalize_{steps}_steps.pkl").is_file()
    # The newest checkpoint is damaged (as by a kill while it was written): the continuation falls back to 2000.
    newest = first_part / "rl_model_3000_steps.zip"
    newest.write_bytes(newest.read_bytes()[:500])
    assert newest_checkpoint(spec, run_dir)[2] == 2000
    kept = _digests(first_part)
    (first_events,) = (run_dir / "tb").glob("*/*/events.out.tfevents.*")
    assert _rollout_steps(first_events) == [1000, 2000, 3000]
    first_events_digest = hashlib.sha256(first_events.read_bytes()).hexdigest()

    assert main(["run", *args]) == 0
    marker = json.loads((run_dir / MARKER_FILE).read_text())
    assert marker["continued_from"] == [2000] and marker["num_timesteps"] == 4000
    path = model_path(run_dir, spec)
    assert path == run_dir / "npg" / "Hopper-v5_2" / "Hopper-v5.zip"
    from sb3_npg import NPG

    assert NPG.load(path, device="cpu").num_timesteps == spec.n_timesteps
    log = (run_dir / "train.from2000.log").read_text()
    assert " -i " in log and "-n 2000" in log
    assert "Loading pretrained agent" in log and "Loading saved VecNormalize stats" in log
    # The checkpoint's own statistics were put where the zoo reads them, beside the model it continued.
    assert (run_dir / "resume" / "Hopper-v5" / "vecnormalize.pkl").read_bytes() == (
        first_part / "rl_model_vecnormalize_2000_steps.pkl"
    ).read_bytes()

    # The first part is untouched; the continuation went on in the same TensorBoard run from step 2000.
    assert _digests(first_part) == kept
    assert hashlib.sha256(first_events.read_bytes()).hexdigest() == first_events_digest
    events = sorted(first_events.parent.glob("events.out.tfevents.*"))
    assert events[0] == first_events and _rollout_steps(events[1]) == [3000, 4000]
    tags = scalars(run_dir)
    assert sorted({step for step, _ in tags["rollout/ep_rew_mean"]}) == [1000, 2000, 3000, 4000]
    (run,) = results.load_runs(tmp_path, "table1")
    curve = results.learning_curve(run)
    assert curve["step"].tolist() == [1000, 2000, 3000, 4000]
    assert curve["return"].iloc[2] == pytest.approx(tags["rollout/ep_rew_mean"][-2][1])  # the continuation's
    # The episode count goes on from the checkpoint's; counted from both parts' Monitor files it is the same.
    assert curve["episodes"].is_monotonic_increasing
    del run.scalars["time/episodes"]
    assert results.learning_curve(run)["episodes"].tolist() == curve["episodes"].tolist()
    # The race evaluates the checkpoints of the training that made the model: the first part's up to the step it was
    # continued from (not its damaged 3000), then the continuation's, then the final model.
    race = pd.read_csv(run_dir / "race.csv")
    assert race["steps"].tolist() == [1000, 2000, 3000, 4000, 4000]
    assert [model.split("/")[1] for model in race["model"]] == ["Hopper-v5_1"] * 2 + ["Hopper-v5_2"] * 3
    assert race["episodes"].tolist() == [*curve["episodes"], curve["episodes"].iloc[-1]]  # each step's count
    # The continuation checkpoints too: a later interruption would go on from its newest checkpoint.
    assert newest_checkpoint(spec, run_dir)[0] == run_dir / "npg" / "Hopper-v5_2" / "rl_model_3000_steps.zip"

    # A run trained to its budget but not evaluated (stopped during the evaluation) is only evaluated.
    (run_dir / MARKER_FILE).unlink()
    (run_dir / "evaluation.json").unlink()
    trained_files = _digests(run_dir / "npg")
    assert main(["run", *args]) == 0
    assert run_state(spec, tmp_path) == "done" and _digests(run_dir / "npg") == trained_files
    assert sorted(path.name for path in run_dir.glob("train*.log")) == ["train.from2000.log"]


def test_an_emptied_or_truncated_events_file_is_damaged_and_a_whole_one_is_not(tmp_path: Path) -> None:
    from torch.utils.tensorboard import SummaryWriter

    writer = SummaryWriter(str(tmp_path))
    for step in range(3):
        writer.add_scalar("rollout/ep_rew_mean", float(step), step)
    writer.close()
    (events,) = tmp_path.glob("events.out.tfevents.*")
    assert events_damage(events) is None
    whole = events.read_bytes()
    events.write_bytes(whole[:-5])
    assert events_damage(events).startswith("cut short")
    events.write_bytes(whole[:10])
    assert events_damage(events).startswith("cut short")
    events.write_bytes(b"")
    assert events_damage(events) == "empty"


@pytest.mark.slow
def test_damaged_runs_are_detected(table1_out: Path, tmp_path: Path) -> None:
    fast = {"seeds": 1, "only": TABLE1_RUNS[:1], "extra_params": {"n_steps": "1000"}, "eval_episodes": 2}
    (spec,) = build_grid("table1", budget=1e-4, **fast)
    assert run_state(spec, table1_out) == "done"

    def damaged(damage: str) -> str:
        out = tmp_path / damage
        shutil.copytree(spec.folder(table1_out), spec.folder(out))
        run_dir = spec.folder(out)
        if damage == "truncated-marker":
            (run_dir / MARKER_FILE).write_text((run_dir / MARKER_FILE).read_text()[:50])
        elif damage == "truncated-model":
            path = model_path(run_dir, spec)
            path.write_bytes(path.read_bytes()[:1000])
        elif damage == "model-cut-to-a-third":  # still opens as a zip: the torch archive it was cut in
            path = model_path(run_dir, spec)
            path.write_bytes(path.read_bytes()[: path.stat().st_size // 3])
        elif damage == "no-events":
            shutil.rmtree(run_dir / "tb")
        elif damage == "emptied-events":
            for events in event_files(run_dir):
                events.write_bytes(b"")
        elif damage == "truncated-events":
            for events in event_files(run_dir):
                events.write_bytes(events.read_bytes()[:-7])
        elif damage == "no-evaluation":
            (run_dir / "evaluation.json").unlink()
        return run_state(spec, out)

    # A finished run with a damaged marker or file is "damaged": kept, never redone without --redo-damaged.
    damages = ("truncated-marker", "truncated-model", "model-cut-to-a-third", "no-events")
    for damage in (*damages, "emptied-events", "truncated-events"):
        assert damaged(damage) == "damaged", damage
    # Its evaluation is derived from the model: without it the run is evaluated again, not trained.
    assert damaged("no-evaluation") == "unevaluated"
    assert run_state(spec, tmp_path / "empty") == "missing"
    # The same folder with another budget: finished, but not this run; `run` refuses instead of deleting it.
    (other,) = build_grid("table1", budget=2e-4, **fast)
    assert run_state(other, table1_out) == "different"
    refused = cli(
        "run",
        "table1",
        "--seeds",
        "0",
        "--budget",
        "2e-4",
        "-params",
        "n_steps:1000",
        "--eval-episodes",
        "2",
        "--only",
        TABLE1_RUNS[0],
        "--out",
        str(table1_out),
    )
    assert refused.returncode == 2 and "other settings" in refused.stderr
    listed = cli("list", *TABLE1_ARGS, "--out", str(table1_out))
    assert listed.returncode == 0 and listed.stdout.count("done ") == 2


@pytest.mark.slow
def test_a_model_cut_to_a_third_is_reported_as_damaged_and_never_used(table1_out: Path, tmp_path: Path) -> None:
    out = tmp_path / "results"
    shutil.copytree(table1_out / "table1", out / "table1")
    run_dir = out / "table1" / TABLE1_RUNS[1]
    (spec,) = build_grid("table1", budget=1e-4, seeds=1, only=TABLE1_RUNS[1:], extra_params={"n_steps": "1000"})
    model = model_path(run_dir, dataclasses.replace(spec, eval_episodes=2))
    model.write_bytes(model.read_bytes()[: model.stat().st_size // 3])
    damage = f"its model {model} is damaged (no 'data' member: cut short, or not an SB3 model)"

    with pytest.warns(results.LeftOut) as left_out:
        assert main(["report", "table1", "--out", str(out)]) == 0
    assert [str(warning.message) for warning in left_out] == [
        f"{run_dir} is damaged: {damage}; it is left out (`python -m sb3_npg.experiments run table1 ... "
        "--redo-damaged` trains it again)"
    ]
    assert set(pd.read_csv(out / "report" / "table1.csv")["variant"]) == {"linear"}
    assert f"Left out of this report:\n\n- {run_dir} is damaged: {damage}" in (out / "report" / "table1.md").read_text()
    # The runner counts it as damaged, not done, and says what is damaged.
    listed = cli("list", *TABLE1_ARGS, "--out", str(out))
    assert f"damaged    {TABLE1_RUNS[1]}:" in listed.stdout and f"done       {TABLE1_RUNS[0]}:" in listed.stdout
    refused = cli("run", *TABLE1_ARGS, "--out", str(out))
    assert refused.returncode == 2 and f"{run_dir}: {damage}" in refused.stderr, refused.stderr


#: As runner_helpers' hold, but the zoo training blocks only once it watches its runner's pipe (the lifeline).
HOLD_WATCHING_SITECUSTOMIZE = """
import os, signal, sys
if "sb3_npg.zoo" in sys.orig_argv:
    from sb3_npg import lifeline

    watch = lifeline.watch_parent

    def held():
        if watch():
            folder = os.path.dirname(os.path.abspath(__file__))
            started = os.path.join(folder, f"{os.getpid()}.started")
            with open(started + ".tmp", "w"):
                pass
            os.replace(started + ".tmp", started)
        while True:
            signal.pause()

    lifeline.watch_parent = held
"""


def _wait_for_exit(pid: int, timeout: float) -> bool:
    """Wait until process ``pid`` (not a child of this one) has ended: its pidfd becomes readable then."""
    try:
        fd = os.pidfd_open(pid)
    except ProcessLookupError:
        return True
    try:
        readable, _, _ = select.select([fd], [], [], timeout)
        return bool(readable)
    finally:
        os.close(fd)


@pytest.mark.slow
def test_a_killed_runner_takes_its_training_with_it(tmp_path: Path) -> None:
    out, hold = tmp_path / "results", tmp_path / "hold"
    env = hold_env(hold)
    (hold / "sitecustomize.py").write_text(HOLD_WATCHING_SITECUSTOMIZE)
    runner = start_runner("run", *TABLE1_ARGS, "--parallel-runs", "1", "--out", str(out), env=env)
    training = None
    try:
        training = wait_for_held_training(hold, runner)  # it watches the pipe, and blocks
        runner.kill()  # SIGKILL: no handler of the runner runs
        runner.communicate(timeout=60)
        ended = _wait_for_exit(training, timeout=120)
    finally:
        if runner.poll() is None:
            runner.kill()
        if training is not None and is_alive(training):
            os.kill(training, signal.SIGKILL)  # only when the test fails: leave no stray training
    assert runner.returncode == -signal.SIGKILL
    assert ended and not is_alive(training)
    # Nothing goes on writing into the run folder, and the next runner may take it.
    assert not (out / "table1" / TABLE1_RUNS[0] / "npg" / "Hopper-v5_1" / "Hopper-v5.zip").exists()
    listed = cli("list", *TABLE1_ARGS, "--out", str(out))
    assert listed.returncode == 0 and f"incomplete {TABLE1_RUNS[0]}:" in listed.stdout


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
