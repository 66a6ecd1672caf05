"""Robustness evaluation and model loading, end to end on tiny saved models."""

import json
import os
import re
import shutil
import subprocess
import sys
import zipfile

import gymnasium as gym
import numpy as np
import pandas as pd
import pytest
from sb3_contrib import TRPO
from stable_baselines3 import A2C, PPO
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

import simplepol_envs
from simplepol_envs import robustness
from simplepol_envs.algorithms import resolve_algo
from simplepol_envs.detection import detect_algo
from simplepol_envs.loading import check_spaces, load_model
from simplepol_envs.vecnormalize import find_vecnormalize, load_vecnormalize

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def _train(algo, env_id, path, **kwargs):
    model = algo("MlpPolicy", env_id, seed=0, device="cpu", **kwargs)
    model.learn(256)
    model.save(path)
    return model


@pytest.fixture(scope="module")
def hopper_model(tmp_path_factory):
    path = str(tmp_path_factory.mktemp("models") / "ppo_hopper.zip")
    _train(PPO, "SimpleHopperPeaked-v0", path, n_steps=128, batch_size=64, n_epochs=1)
    return path


def test_cli_writes_csv_and_png(hopper_model, tmp_path):
    out = tmp_path / "out"
    args = ["--model", hopper_model, hopper_model, "--label", "first", "second", "--env", "SimpleHopperPeaked-v0"]
    args += ["--magnitudes", "-300", "0", "300", "--episodes", "2", "--time", "0.2", "--max-episode-steps", "150"]
    summary = robustness.run([*args, "--out", str(out), "--name", "hopper"])

    table = pd.read_csv(out / "hopper.csv")
    assert list(table["magnitude"]) == [-300.0, 0.0, 300.0] * 2
    assert {"distance_mean", "distance_std", "return_mean", "episodes"} <= set(table.columns)
    assert (table["episodes"] == 2).all()
    pd.testing.assert_frame_equal(table, summary, check_dtype=False)
    episodes = pd.read_csv(out / "hopper_episodes.csv")
    assert len(episodes) == 2 * 3 * 2 and (episodes["length"] == 150).all() and episodes["perturbed"].all()
    assert (out / "hopper.png").read_bytes()[:8] == PNG_SIGNATURE

    # Same model, same seeds: the same numbers; a forward push carries the body further than a backward one.
    first, second = (table[table["model"] == name].reset_index(drop=True) for name in ("first", "second"))
    np.testing.assert_allclose(first["distance_mean"], second["distance_mean"])
    distance = dict(zip(first["magnitude"], first["distance_mean"], strict=True))
    assert distance[-300.0] < distance[0.0] < distance[300.0]


@pytest.mark.slow
def test_module_command_exits_cleanly(hopper_model, tmp_path):
    command = [sys.executable, "-m", "simplepol_envs.robustness", "--model", hopper_model]
    command += [
        "--env",
        "SimpleHopperPeaked-v0",
        "--magnitudes",
        "0",
        "50",
        "--episodes",
        "1",
        "--max-episode-steps",
        "10",
    ]
    result = subprocess.run(
        [*command, "--out", str(tmp_path)], capture_output=True, text=True, timeout=300, cwd=tmp_path
    )
    assert result.returncode == 0, result.stderr
    assert (tmp_path / "SimpleHopperPeaked-v0.csv").exists() and (tmp_path / "SimpleHopperPeaked-v0.png").exists()


def test_zero_push_equals_an_unperturbed_run(hopper_model):
    model = PPO.load(hopper_model, device="cpu")
    episodes = robustness.evaluate_robustness(
        model, "SimpleHopperPeaked-v0", magnitudes=[0.0], n_episodes=1, seed=7, max_steps=100
    )
    env = gym.make("SimpleHopperPeaked-v0")
    obs, info = env.reset(seed=7)
    start = info["x_position"]
    for _ in range(100):
        obs, *_, info = env.step(model.predict(obs, deterministic=True)[0])
    assert episodes["distance"].iloc[0] == pytest.approx(info["x_position"] - start, abs=1e-9)


def test_turn_sweep_on_swimmer(tmp_path):
    path = str(tmp_path / "a2c_swimmer.zip")
    model = _train(A2C, "SimpleSwimmerPeaked-v0", path, n_steps=8)
    episodes = robustness.evaluate_robustness(
        model, "SimpleSwimmerPeaked-v0", n_episodes=1, perturb_time=0.4, max_steps=30
    )
    assert set(episodes["perturbation"]) == {"turn"} and episodes["perturbed"].all()
    np.testing.assert_allclose(sorted(set(episodes["magnitude"])), np.linspace(-np.pi / 2, np.pi / 2, 7), atol=1e-6)
    with pytest.raises(ValueError, match=r"angle must be in \[-pi/2, pi/2\]"):
        robustness.evaluate_robustness(model, "SimpleSwimmerPeaked-v0", magnitudes=[2.0], max_steps=5)


def test_bad_inputs(hopper_model, tmp_path):
    model = PPO.load(hopper_model, device="cpu")
    with pytest.raises(ValueError, match="Observation space mismatch"):
        robustness.evaluate_robustness(model, "SimpleWalkerPeaked-v0", max_steps=5)
    with pytest.raises(ValueError, match="Unknown environment 'SimpleHoper-v0'"):
        robustness.evaluate_robustness(model, "SimpleHoper-v0", max_steps=5)
    with pytest.raises(ValueError, match="duration must be non-negative and finite"):
        robustness.evaluate_robustness(model, "SimpleHopperPeaked-v0", duration=float("nan"), max_steps=5)
    with pytest.raises(ValueError, match="time must be non-negative and finite"):
        robustness.evaluate_robustness(model, "SimpleHopperPeaked-v0", perturb_time=float("nan"), max_steps=5)
    with pytest.raises(ValueError, match="Unknown algorithm 'nope'"):
        resolve_algo("nope")
    with pytest.raises(ValueError, match="Cannot import module 'not_a_module'"):
        resolve_algo("not_a_module:Algo")
    with pytest.raises(ValueError, match="does not exist"):
        load_model(str(tmp_path / "missing.zip"))
    with pytest.raises(ValueError, match="--label takes one value or one per model"):
        robustness.main(["--model", hopper_model, "--label", "a", "b", "--env", "SimpleHopperPeaked-v0"])


def test_algorithm_detection(hopper_model, tmp_path):
    assert detect_algo(hopper_model) == "ppo"
    a2c = str(tmp_path / "a2c.zip")
    _train(A2C, "SimpleHopperPeaked-v0", a2c, n_steps=8)
    assert detect_algo(a2c) == "a2c"
    assert isinstance(load_model(a2c), A2C)
    assert isinstance(load_model(hopper_model, "stable_baselines3:PPO"), PPO)
    assert isinstance(load_model(hopper_model[: -len(".zip")]), PPO)  # suffix optional

    # A policy from an unknown package: only the folder layout of an rl-zoo run can tell.
    unknown = tmp_path / "npg" / "SimpleHopperPeaked-v0_1" / "SimpleHopperPeaked-v0.zip"
    unknown.parent.mkdir(parents=True)
    with zipfile.ZipFile(hopper_model) as source, zipfile.ZipFile(unknown, "w") as target:
        for item in source.namelist():
            content = source.read(item)
            if item == "data":
                data = json.loads(content)
                data["policy_class"]["__module__"] = "some_package.policies"
                content = json.dumps(data).encode()
            target.writestr(item, content)
    assert detect_algo(str(unknown)) is None
    with pytest.raises(ValueError, match="sb3_npg:NPG"):
        load_model(str(unknown))
    zoo = tmp_path / "ppo" / "run_1" / "model.zip"
    zoo.parent.mkdir(parents=True)
    shutil.copy(unknown, zoo)
    assert detect_algo(str(zoo)) == "ppo"


def test_vecnormalize_from_zoo_layout(hopper_model, tmp_path):
    env_id = "SimpleHopperPeaked-v0"
    run = tmp_path / "ppo" / f"{env_id}_1"
    (run / env_id).mkdir(parents=True)
    model_path = run / f"{env_id}.zip"
    shutil.copy(hopper_model, model_path)
    assert find_vecnormalize(str(model_path), env_id) is None

    venv = VecNormalize(DummyVecEnv([lambda: gym.make(env_id)]))
    venv.reset()
    for _ in range(50):
        venv.step(np.array([venv.action_space.sample()]))
    venv.save(str(run / env_id / "vecnormalize.pkl"))
    found = find_vecnormalize(str(model_path), f"simplepol_envs:{env_id}")
    assert found == str(run / env_id / "vecnormalize.pkl")

    stats = load_vecnormalize(found, lambda: gym.make(env_id))
    assert not stats.training and not stats.norm_reward
    np.testing.assert_allclose(stats.obs_rms.mean, venv.obs_rms.mean)
    with pytest.raises(ValueError, match="do not fit the environment"):
        load_vecnormalize(found, lambda: gym.make("SimpleWalkerPeaked-v0"))

    # The CLI finds and uses the statistics by itself.
    args = ["--model", str(model_path), "--env", env_id, "--magnitudes", "0", "--episodes", "1"]
    summary = robustness.run([*args, "--max-episode-steps", "20", "--out", str(tmp_path / "out")])
    assert len(summary) == 1 and os.path.exists(tmp_path / "out" / f"{env_id}.png")


def test_check_spaces_names_both_sides(hopper_model):
    model = PPO.load(hopper_model, device="cpu")
    with pytest.raises(ValueError, match=r"hopper\.zip expects .* but SimpleAntPeaked-v0 gives"):
        check_spaces(model, simplepol_envs.make("SimpleAntPeaked-v0"), "hopper.zip", "SimpleAntPeaked-v0")


@pytest.mark.parametrize(
    ("option", "value"), [("--time", "nan"), ("--time", "-1"), ("--duration", "nan"), ("--duration", "inf")]
)
def test_non_finite_or_negative_times_stop_the_parser_naming_the_option(option, value, capsys):
    with pytest.raises(SystemExit) as stopped:
        robustness.parse_args(["--model", "m.zip", "--env", "SimpleHopperPeaked-v0", option, value])
    message = f"argument {option}: must be a finite number of seconds >= 0, got '{value}'"
    assert stopped.value.code == 2 and message in capsys.readouterr().err


def test_a_zip_of_another_algorithm_is_refused(tmp_path):
    trpo = str(tmp_path / "trpo.zip")
    TRPO("MlpPolicy", "SimpleHopperPeaked-v0", n_steps=64, batch_size=64, device="cpu").save(trpo)
    args = ["--model", trpo, "--algo", "ppo", "--env", "SimpleHopperPeaked-v0", "--out", str(tmp_path)]
    with pytest.raises(ValueError, match=r"trpo\.zip' was not saved by PPO .*it fits trpo: pass --algo trpo"):
        robustness.run(args)
    assert not any(tmp_path.glob("*.csv"))


def test_zoo_run_folders_as_models(hopper_model, tmp_path, capsys):
    env_id = "SimpleHopperPeaked-v0"
    runs = []
    for algo in ("ppo", "a2c"):  # a PPO zip in an a2c folder: the zip's hyperparameters win over the folder
        run = tmp_path / "logs" / algo / f"{env_id}_1"
        (run / env_id).mkdir(parents=True)
        shutil.copy(hopper_model, run / f"{env_id}.zip")
        (run / env_id / "config.yml").write_text(
            "!!python/object/apply:collections.OrderedDict\n- - - normalize\n    - false\n"
        )
        runs.append(str(run))
    args = ["--model", *runs, "--env", env_id, "--magnitudes", "0", "--episodes", "1", "--max-episode-steps", "5"]
    summary = robustness.run([*args, "--out", str(tmp_path / "out")])
    assert list(summary["model"]) == [f"ppo/{env_id}_1", f"a2c/{env_id}_1"]
    printed = capsys.readouterr()
    assert f"ppo/{env_id}_1: {runs[0]}/{env_id}.zip (PPO), VecNormalize: None" in printed.out
    assert "warning" not in printed.err  # the runs say they did not normalize

    # A run that normalized, without its statistics: stopped, naming them.
    (tmp_path / "logs" / "ppo" / f"{env_id}_1" / env_id / "config.yml").write_text(
        "!!python/object/apply:collections.OrderedDict\n- - - normalize\n    - true\n"
    )
    missing = os.path.join(runs[0], env_id, "vecnormalize.pkl")
    with pytest.raises(ValueError, match=re.escape(f"its VecNormalize statistics {missing!r} are missing")):
        robustness.run([*args, "--out", str(tmp_path / "out")])


def test_models_with_the_same_default_label_need_labels(hopper_model, tmp_path):
    other = tmp_path / "other" / os.path.basename(hopper_model)
    other.parent.mkdir()
    shutil.copy(hopper_model, other)
    with pytest.raises(ValueError, match=r"same label .*: name them with --label"):
        robustness.run(["--model", hopper_model, str(other), "--env", "SimpleHopperPeaked-v0"])


def test_a_bare_zip_without_statistics_is_evaluated_with_a_warning(hopper_model, tmp_path, capsys):
    args = ["--model", hopper_model, "--env", "SimpleHopperPeaked-v0", "--magnitudes", "0", "--episodes", "1"]
    robustness.run([*args, "--max-episode-steps", "5", "--out", str(tmp_path)])
    err = capsys.readouterr().err
    assert f"warning: no VecNormalize statistics for {hopper_model!r}" in err and "raw observations" in err


def test_the_old_out_dir_still_names_the_folder_with_a_deprecation_warning(hopper_model, tmp_path, capsys):
    args = ["--model", hopper_model, "--env", "SimpleHopperPeaked-v0", "--magnitudes", "0", "--episodes", "1"]
    robustness.run([*args, "--max-episode-steps", "5", "--no-vecnormalize", "--out-dir", str(tmp_path / "old")])
    assert (tmp_path / "old" / "SimpleHopperPeaked-v0.csv").exists()
    assert (
        "warning: --out-dir is deprecated and will be removed in the next release; use --out" in capsys.readouterr().err
    )


@pytest.mark.parametrize(
    ("option", "value", "message"),
    [
        ("--magnitudes", "nan", "must be a finite number, got 'nan'"),
        ("--episodes", "0", "must be an integer >= 1, got '0'"),
        ("--max-episode-steps", "-5", "must be an integer >= 1, got '-5'"),
        ("--seed", "-1", "must be an integer >= 0, got '-1'"),
    ],
)
def test_bad_numbers_stop_the_parser_naming_the_option(option, value, message, capsys):
    with pytest.raises(SystemExit) as stopped:
        robustness.parse_args(["--model", "m.zip", "--env", "SimpleHopperPeaked-v0", option, value])
    assert stopped.value.code == 2 and f"argument {option}: {message}" in capsys.readouterr().err


def test_env_kwargs_are_key_value_pairs(hopper_model, tmp_path):
    args = ["--model", hopper_model, "--env", "SimpleHopperPeaked-v0", "--magnitudes", "0", "--episodes", "1"]
    summary = robustness.run([*args, "--env-kwargs", "max_episode_steps:7", "--out", str(tmp_path)])
    assert summary["length_mean"].tolist() == [7.0]
