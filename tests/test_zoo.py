"""The zoo plugin: train, enjoy, record_video, plots and -optimize through ``sb3_npg.zoo``, in-process."""

import shutil
import socket
import subprocess
import sys
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")

import gymnasium as gym
import optuna
import pytest
import rl_zoo3.enjoy
import rl_zoo3.train
import yaml
from matplotlib import pyplot as plt
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import VecNormalize
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

import simplepol_envs
from sb3_npg import NPG, zoo, zoo_patches
from sb3_npg.configs import ConfigError, config_file, read_config

STEPS = 3000
# Small budgets: one env, 1000-step iterations (a full episode of the Simple tasks, which never terminate).
FAST = ["-n", str(STEPS), "--num-threads", "1", "--seed", "0", "-params", "n_envs:1", "n_steps:1000", "batch_size:200"]
RUNS = {
    # name: (algo, config file, env id)
    "npg_linear-Hopper": ("npg", "npg_linear.yml", "Hopper-v5"),
    "npg_linear-Simple": ("npg", "npg_linear.yml", "SimpleSwimmerDiverse-v0"),
    "npg_rff-Hopper": ("npg", "npg_rff.yml", "Hopper-v5"),
    "npg_rff-Simple": ("npg", "npg_rff.yml", "SimpleHopperDiverse-v0"),
    "trpo-Hopper": ("trpo", "trpo.yml", "Hopper-v5"),
    "trpo-Simple": ("trpo", "trpo.yml", "SimpleHopperDiverse-v0"),
}
RFF_HOPPER = ["train", "--algo", "npg", "--env", "Hopper-v5", "-conf", str(config_file("npg_rff.yml"))]
# The run that is also evaluated during training, for all_plots.
EVALUATED = "npg_linear-Hopper"


@pytest.fixture(autouse=True)
def no_network(monkeypatch: pytest.MonkeyPatch) -> None:
    """Nothing in the zoo commands may reach the network (e.g. the Hugging Face hub)."""

    connect = socket.socket.connect

    def refuse(*args: Any, **kwargs: Any) -> None:
        raise AssertionError("network access attempted")

    def local_only(sock: socket.socket, address: Any) -> None:
        if sock.family != socket.AF_UNIX:  # the sampling workers' fork server is a local socket
            refuse()
        connect(sock, address)

    monkeypatch.setattr(socket.socket, "connect", local_only)
    monkeypatch.setattr(socket, "create_connection", refuse)


@pytest.fixture(scope="module")
def trained(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Train every run of ``RUNS`` once, each in its own folder; :return: run name -> folder."""
    folders = {}
    for name, (algo, config, env_id) in RUNS.items():
        folder = tmp_path_factory.mktemp(name)
        evaluation = ["--eval-freq", "1000", "--eval-episodes", "2"] if name == EVALUATED else ["--eval-freq", "-1"]
        logs = ["-f", str(folder / "logs"), "-tb", str(folder / "runs")]
        zoo.main(
            ["train", "--algo", algo, "--env", env_id, "-conf", str(config_file(config)), *FAST, *evaluation, *logs]
        )
        folders[name] = folder
    return folders


def scalar_tags(folder: Path) -> set[str]:
    (event_file,) = folder.glob("*/*/events.out.tfevents.*")
    accumulator = EventAccumulator(str(event_file))
    accumulator.Reload()
    return set(accumulator.Tags()["scalars"])


@pytest.mark.slow
@pytest.mark.parametrize("name", RUNS)
def test_train_writes_the_zoo_logs_folder(trained: dict[str, Path], name: str) -> None:
    algo, _, env_id = RUNS[name]
    run = trained[name] / "logs" / algo / f"{env_id}_1"
    assert (run / f"{env_id}.zip").is_file()
    assert (run / env_id / "config.yml").is_file()
    # NPG's Simple Hopper entry is NPG's defaults (the policy keeps its own statistics); the others use VecNormalize.
    on_defaults = algo == "npg" and env_id == "SimpleHopperDiverse-v0"
    assert (run / env_id / "vecnormalize.pkl").is_file() != on_defaults
    assert list(run.glob("*.monitor.csv"))
    tags = scalar_tags(trained[name] / "runs")
    assert "rollout/ep_rew_mean" in tags
    assert ("train/kl" if algo == "npg" else "train/kl_divergence_loss") in tags
    if algo == "npg":
        assert {"train/step_size", "train/explained_variance", "time/episodes"} <= tags


@pytest.mark.slow
@pytest.mark.parametrize("name", RUNS)
def test_enjoy_runs_the_trained_agent_headless(
    trained: dict[str, Path], name: str, capsys: pytest.CaptureFixture[str]
) -> None:
    algo, _, env_id = RUNS[name]
    logs = trained[name] / "logs"
    zoo.main(["enjoy", "--algo", algo, "--env", env_id, "-f", str(logs), "--no-render", "-n", "1000"])
    out = capsys.readouterr().out
    assert f"Loading {logs / algo / f'{env_id}_1' / f'{env_id}.zip'}" in out
    assert "Episode Reward" in out


@pytest.mark.slow
def test_enjoy_reads_logs_by_default(
    trained: dict[str, Path], monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.chdir(trained["npg_rff-Simple"])
    zoo.main(["enjoy", "--algo", "npg", "--env", "SimpleHopperDiverse-v0", "--no-render", "-n", "10"])
    assert "Loading logs/npg/SimpleHopperDiverse-v0_1/SimpleHopperDiverse-v0.zip" in capsys.readouterr().out


def test_enjoy_never_downloads(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    # No local agent: the zoo's own error, not a download.
    with pytest.raises(AssertionError, match="logs/npg folder was not found"):
        zoo.main(["enjoy", "--algo", "npg", "--env", "Hopper-v5", "--no-render"])
    # rl_zoo3 downloads from the hub for an rl-trained-agents folder; we refuse.
    with pytest.raises(ValueError, match="does not download"):
        zoo.main(["enjoy", "--algo", "npg", "--env", "Hopper-v5", "--no-render", "-f", "rl-trained-agents"])


@pytest.mark.slow
@pytest.mark.parametrize("name", ["npg_linear-Hopper", "npg_rff-Simple"])
def test_record_video_writes_an_mp4(trained: dict[str, Path], name: str) -> None:
    algo, _, env_id = RUNS[name]
    logs = trained[name] / "logs"
    output = trained[name] / "videos"
    zoo.main(["record_video", "--algo", algo, "--env", env_id, "-f", str(logs), "-n", "5", "-o", str(output)])
    (video,) = output.glob("*.mp4")
    assert video.name.startswith(f"final-model-{algo}-{env_id}")
    assert video.stat().st_size > 0


@pytest.mark.slow
def test_record_training_joins_the_videos(trained: dict[str, Path]) -> None:
    logs = trained["npg_linear-Hopper"] / "logs"
    output = trained["npg_linear-Hopper"] / "training-video"
    zoo.main(["record_training", "--algo", "npg", "--env", "Hopper-v5", "-f", str(logs), "-n", "5", "-o", str(output)])
    assert (output / "training.mp4").stat().st_size > 0
    assert any(path.name.startswith("best-model") for path in output.glob("*.mp4"))


@pytest.mark.slow
def test_plots(trained: dict[str, Path], tmp_path: Path) -> None:
    logs = tmp_path / "logs"
    # Two runs (the zoo's tables need more than one): the evaluated one and a copy of it.
    shutil.copytree(trained[EVALUATED] / "logs" / "npg" / "Hopper-v5_1", logs / "npg" / "Hopper-v5_1")
    shutil.copytree(trained[EVALUATED] / "logs" / "npg" / "Hopper-v5_1", logs / "npg" / "Hopper-v5_2")
    plt.close("all")
    zoo.main(["plot_train", "-a", "npg", "-e", "Hopper-v5", "-f", str(logs), "-w", "1"])
    assert plt.get_figlabels() == ["Training Episodic Reward"]
    plt.close("all")
    results = tmp_path / "results"
    zoo.main(["all_plots", "-a", "npg", "-e", "Hopper-v5", "-f", str(logs), "--no-display", "-o", str(results)])
    assert results.with_suffix(".pkl").is_file()
    plt.close("all")
    plot = tmp_path / "plot.png"
    zoo.main(["plot_from_file", "-i", str(results.with_suffix(".pkl")), "-o", str(plot), "--format", "png"])
    assert plot.is_file()
    plt.close("all")


@pytest.mark.slow
def test_optimize_into_sqlite_and_resume(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    storage = f"sqlite:///{tmp_path / 'npg.db'}"
    # (VecNormalize?, normalized reward?) of every env the experiment manager creates
    envs: list[tuple[bool, bool]] = []
    create_envs = zoo_patches.ExperimentManager.create_envs

    def recording_create_envs(self: zoo_patches.ExperimentManager, *args: Any, **kwargs: Any) -> Any:
        env = create_envs(self, *args, **kwargs)
        envs.append((isinstance(env, VecNormalize), isinstance(env, VecNormalize) and env.norm_reward))
        return env

    monkeypatch.setattr(zoo_patches.ExperimentManager, "create_envs", recording_create_envs)

    def optimize(n_trials: int, seed: int) -> None:
        search = ["-optimize", "--n-trials", str(n_trials), "--n-evaluations", "1", "--eval-episodes", "1"]
        search += ["--sampler", "random", "--pruner", "none", "--no-optim-plots", "--storage", storage]
        zoo.main([*RFF_HOPPER, "-n", "500", "--num-threads", "1", "--seed", str(seed), *search, "--study-name", "S"])

    optimize(2, seed=0)
    study = optuna.load_study(study_name="S", storage=storage)
    assert [t.state for t in study.trials] == [optuna.trial.TrialState.COMPLETE] * 2
    params = study.trials[0].params
    assert set(params) == {
        "delta",
        "cg_max_steps",
        "one_minus_gamma",
        "one_minus_gae_lambda",
        "n_steps_pow",
        "log_std_init",
        "normalization",
        "n_features",  # RFFPolicy only
    }
    # setup_experiment's env has the config's obs normalization; each trial's train and eval envs the sampled one.
    expected = {"none": (False, False), "policy": (False, False), "obs": (True, False), "obs_and_reward": (True, True)}
    assert envs[0] == (True, False)
    for number, trial in enumerate(study.trials):
        train_env, eval_env = envs[1 + 2 * number], envs[2 + 2 * number]
        assert train_env == expected[trial.params["normalization"]]
        assert eval_env == (expected[trial.params["normalization"]][0], False)

    optimize(1, seed=1)
    assert len(optuna.load_study(study_name="S", storage=storage).trials) == 3
    # A stored trial's hyperparameters train a model (the zoo's --trial-id).
    stored = ["--storage", storage, "--study-name", "S", "--trial-id", "1"]
    zoo.main([*RFF_HOPPER, "-n", "500", "--eval-freq", "-1", "--num-threads", "1", *stored])
    # (-optimize makes a run folder too, without a model)
    (run,) = [run for run in (tmp_path / "logs" / "npg").glob("Hopper-v5_*") if (run / "Hopper-v5.zip").is_file()]
    config = (run / "Hopper-v5" / "config.yml").read_text()
    assert f"n_features: {study.trials[1].params['n_features']}" in config


@pytest.mark.slow
def test_train_with_sampling_workers_spreads_the_env_copies(tmp_path: Path) -> None:
    logs = tmp_path / "logs"
    params = ["-params", "n_envs:1", "n_steps:1000", "batch_size:200", "n_workers:2"]
    zoo.main([*RFF_HOPPER, "-n", "2000", "--num-threads", "1", "--seed", "0", *params, "-f", str(logs)])
    (run,) = (logs / "npg").iterdir()
    config = yaml.unsafe_load((run / "Hopper-v5" / "config.yml").read_text())  # the zoo writes an OrderedDict
    assert dict(config)["n_envs"] == 2 and dict(config)["n_steps"] == 500 and dict(config)["n_workers"] == 2
    model = NPG.load(run / "Hopper-v5.zip")
    assert model.n_workers == 2 and model.n_envs == 2 and model.num_timesteps == 2000
    for index in (0, 1):  # the workers' episodes reach the training env's Monitor files
        rows = (run / f"{index}.monitor.csv").read_text().splitlines()
        assert len(rows) > 2 and rows[1] == "r,l,t"


def test_a_task_variant_added_to_tasks_trains_with_its_tasks_entry(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """CONTRIBUTING's "a task variant": one configuration in ``TASKS``; the zoo trains it with every shipped config."""
    entry_point, configurations = simplepol_envs.TASKS["Hopper"]
    lying = {**configurations, "Lying": {"prone_fraction": 1.0}}
    monkeypatch.setitem(simplepol_envs.TASKS, "Hopper", (entry_point, lying))
    variant = simplepol_envs.env_id("Hopper", "Lying")
    simplepol_envs.register()
    try:
        assert gym.spec(variant).kwargs == {"prone_fraction": 1.0}
        for name, algo in [("npg_rff.yml", "npg"), ("npg_linear.yml", "npg"), ("trpo.yml", "trpo"), ("ppo.yml", "ppo")]:
            logs = tmp_path / name
            conf = str(config_file(name))
            args = ["--env", variant, "-conf", conf, "-n", "256", "--eval-freq", "-1", "--seed", "0", "-f", str(logs)]
            zoo.main(["train", "--algo", algo, *args, "-params", "n_steps:128", "--num-threads", "1"])
            assert f"{variant} has no entry in {conf}: it trains with the entry of SimpleHopperDiverse-v0" in (
                capsys.readouterr().out
            )
            (run,) = (logs / algo).iterdir()
            saved = dict(yaml.unsafe_load((run / variant / "config.yml").read_text()))
            expected = {**read_config(name)["SimpleHopperDiverse-v0"], "n_steps": 128}
            assert saved == {key: expected[key] for key in sorted(expected)}, name
            assert (run / f"{variant}.zip").is_file()
    finally:
        gym.registry.pop(variant, None)


def test_spread_env_copies_keeps_the_batch_or_leaves_it() -> None:
    hyperparams = {"n_workers": 4, "n_envs": 1, "n_steps": 20000}
    assert zoo_patches.spread_env_copies(hyperparams) and hyperparams == {"n_workers": 4, "n_envs": 4, "n_steps": 5000}
    for unchanged in ({"n_workers": 2, "n_envs": 2, "n_steps": 100}, {"n_workers": 1, "n_steps": 1000}, {}):
        assert not zoo_patches.spread_env_copies(dict(unchanged))
    with pytest.raises(ConfigError, match="n_workers=3 with n_envs=1 and n_steps=1000: "):
        zoo_patches.spread_env_copies({"n_workers": 3, "n_steps": 1000})


def test_a_lin_delta_decays_to_zero_as_the_zoos_lin_learning_rates() -> None:
    hyperparams = zoo_patches.ExperimentManager._preprocess_schedules(
        {"delta": "lin_0.05", "learning_rate": "lin_0.001"}
    )
    assert hyperparams["delta"](1.0) == pytest.approx(0.05) and hyperparams["delta"](0.0) == 0.0
    assert hyperparams["delta"](0.4) == pytest.approx(hyperparams["learning_rate"](0.4) * 50)
    assert (
        zoo_patches.ExperimentManager._preprocess_schedules({"delta": 0.1})["delta"] == 0.1
    )  # a number stays a number


def test_train_with_a_lin_delta_saves_the_schedule_in_the_model(tmp_path: Path) -> None:
    logs = tmp_path / "logs"
    params = ["-params", "n_steps:500", "batch_size:100", "delta:'lin_0.05'"]  # -params evaluates each value as Python
    zoo.main([*RFF_HOPPER, "-n", "1000", "--num-threads", "1", "--seed", "0", *params, "-f", str(logs)])
    (run,) = (logs / "npg").iterdir()
    model = NPG.load(run / "Hopper-v5.zip")
    assert model.delta(1.0) == pytest.approx(0.05) and model.delta(0.5) == pytest.approx(0.025)


@pytest.mark.parametrize("value", ["exp_0.05", "lin_x", "lin_-0.1", "lin_nan"])
def test_a_bad_delta_schedule_string_names_delta(value: str) -> None:
    with pytest.raises(ValueError, match=f"delta: '{value}' is neither a number nor 'lin_X'"):
        zoo_patches.ExperimentManager._preprocess_schedules({"delta": value})


def test_continuing_a_normalized_model_needs_its_vecnormalize_statistics(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # A model of the normalized npg_rff.yml Hopper config, copied without the statistics beside it.
    agent = tmp_path / "copied" / "Hopper-v5.zip"
    agent.parent.mkdir()
    env = make_vec_env("Hopper-v5", n_envs=1)
    NPG("RFFPolicy", VecNormalize(env, norm_reward=False), n_steps=1000, device="cpu").save(agent)
    logs = tmp_path / "logs"
    args = [*RFF_HOPPER, "-i", str(agent), "-n", "1500", "--num-threads", "1", "-f", str(logs), "--eval-freq", "-1"]
    with pytest.raises(SystemExit) as excinfo:
        zoo.main([*args, "-params", "n_steps:1000"])
    assert excinfo.value.code == 2
    missing = agent.parent / "Hopper-v5" / "vecnormalize.pkl"
    assert (
        f"sb3-npg zoo train: error: -i {agent}: the config normalizes the env (normalize: \"{{'norm_obs': True, "
        f"'norm_reward': False}}\") but there is no {missing}, where the zoo reads the statistics the model was "
        "trained with; without it the training would go on with fresh statistics. Copy the run's "
        "<env>/vecnormalize.pkl there"
    ) in capsys.readouterr().err
    assert not logs.exists()
    # With the statistics there, it continues them; 1500 steps are two whole iterations of 1000, said once.
    missing.parent.mkdir()
    VecNormalize(env, norm_reward=False).save(missing)
    zoo.main([*args, "-params", "n_steps:1000"])
    out = capsys.readouterr().out
    assert "Loading saved VecNormalize stats" in out
    assert (
        "total_timesteps 1500 is not a multiple of n_steps * n_envs = 1000 * 1 = 1000: NPG trains whole iterations, "
        "2000 steps (2 iterations)"
    ) in out
    assert out.count("is not a multiple of n_steps * n_envs") == 1  # said by NPG, not once more by the zoo
    assert NPG.load(logs / "npg" / "Hopper-v5_1" / "Hopper-v5.zip").num_timesteps == 2000


def test_continuing_a_model_that_normalizes_inside_its_policy_asks_for_no_vecnormalize_statistics(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # Its policy holds its statistics (normalize_observations=True): no vecnormalize.pkl is asked for; the config's
    # VecNormalize of the observations would normalize them twice, and the error says so and what to do.
    agent = tmp_path / "copied" / "Hopper-v5.zip"
    agent.parent.mkdir()
    NPG("RFFPolicy", make_vec_env("Hopper-v5", n_envs=1), n_steps=1000, device="cpu").save(agent)
    logs = tmp_path / "logs"
    args = [*RFF_HOPPER, "-i", str(agent), "-n", "1500", "--num-threads", "1", "-f", str(logs), "--eval-freq", "-1"]
    with pytest.raises(SystemExit) as excinfo:
        zoo.main([*args, "-params", "n_steps:1000"])
    assert excinfo.value.code == 2
    err = capsys.readouterr().err
    assert "vecnormalize.pkl, where the zoo reads" not in err
    assert f"-i {agent}: the model normalizes its observations inside its policy" in err
    assert "they would be normalized twice" in err and "it needs no vecnormalize.pkl" in err
    assert not logs.exists()


def test_iterations_note_says_what_an_uneven_budget_trains() -> None:
    # The README's quick start: -n 50000 with 16384-step iterations.
    model = NPG("LinearPolicy", make_vec_env("Hopper-v5", n_envs=1), n_steps=16384, device="cpu")
    assert zoo_patches.iterations_note(model, 50000) == (
        "n_timesteps 50000 is not a multiple of n_steps * n_envs = 16384 * 1 = 16384: NPG trains whole iterations, "
        "65536 steps (4 iterations)"
    )
    assert zoo_patches.iterations_note(model, 4 * 16384) is None


@pytest.mark.slow
def test_command_line() -> None:
    """``python -m sb3_npg.zoo`` is the same program, with npg among the zoo's algorithms."""
    result = subprocess.run(
        [sys.executable, "-m", "sb3_npg.zoo", "train", "-h"], capture_output=True, text=True, check=True, timeout=60
    )
    assert "npg" in result.stdout and "--conf-file" in result.stdout


@pytest.mark.parametrize(
    ("normalization", "normalize", "policy_normalizes"),
    [("none", False, False), ("policy", False, True), ("obs", "{'norm_obs': True, 'norm_reward': False}", True)],
)
def test_the_searched_normalization_is_vec_normalize_or_the_policys_own(normalization, normalize, policy_normalizes):
    from sb3_npg.hyperparams_opt import convert_npg_params

    params = {"delta": 0.05, "cg_max_steps": 10, "one_minus_gamma": 0.01, "one_minus_gae_lambda": 0.05}
    params |= {"n_steps_pow": 10, "log_std_init": 0.0, "normalization": normalization}
    converted = convert_npg_params(params)
    assert converted["normalize"] == normalize
    # the policy's own normalization is on unless turned off; NPG turns it off itself under VecNormalize
    assert converted["policy_kwargs"].get("normalize_observations", True) is policy_normalizes


# -- the front door: shipped configs by name, the newest run that has a model ------------------------------------------


@pytest.mark.parametrize("conf", ["npg_rff.yml", "npg_rff", "zoo_configs/npg_rff.yml"])
def test_conf_names_a_shipped_config_by_its_file_name_from_any_folder(
    conf: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)  # not the checkout: no zoo_configs/ here
    assert zoo.shipped_config(conf) == str(config_file("npg_rff.yml"))
    (tmp_path / "npg_rff.yml").write_text("Hopper-v5: {n_timesteps: 1000}\n")
    assert zoo.shipped_config("npg_rff.yml") == "npg_rff.yml"  # a path that exists wins
    assert zoo.shipped_config("elsewhere/npg_rff.yml") == "elsewhere/npg_rff.yml"  # a path is not a name


def test_train_with_a_shipped_config_named_by_file_name_trains_its_entry(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    zoo.main(["train", "--algo", "npg", "--env", "Hopper-v5", "-conf", "npg_rff", *FAST, "--eval-freq", "-1"])
    (run,) = (tmp_path / "logs" / "npg").iterdir()
    saved = yaml.load((run / "Hopper-v5" / "config.yml").read_text(), Loader=yaml.UnsafeLoader)
    assert "RFFPolicy" in str(dict(saved)["policy"])


def test_enjoy_runs_the_newest_run_that_has_a_model(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    logs = tmp_path / "logs" / "npg"
    (logs / "Hopper-v5_1").mkdir(parents=True)
    (logs / "Hopper-v5_1" / "Hopper-v5.zip").write_bytes(b"")
    (logs / "Hopper-v5_2").mkdir()  # a training that failed: no model
    argv = []
    monkeypatch.setattr(rl_zoo3.enjoy, "enjoy", lambda: argv.extend(sys.argv))
    zoo.main(["enjoy", "--algo", "npg", "--env", "Hopper-v5", "-f", str(tmp_path / "logs")])
    assert argv[-2:] == ["--exp-id", "1"]
    err = capsys.readouterr().err
    assert f"the newest run folder, {logs / 'Hopper-v5_2'}, has no model" in err and str(logs / "Hopper-v5_1") in err
    argv.clear()
    zoo.main(["enjoy", "--algo", "npg", "--env", "Hopper-v5", "-f", str(tmp_path / "logs"), "--exp-id", "2"])
    assert "--exp-id" not in argv[:-2]  # a chosen run is the user's
