"""Model loading: the algorithm of a zip or an rl-zoo run folder, zips of another algorithm, VecNormalize statistics."""

import argparse
import importlib.metadata
import json
import re
import shutil
import sys
import zipfile

import gymnasium as gym
import pytest
from sb3_contrib import TRPO
from stable_baselines3 import A2C, PPO
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

from simplepol_envs import cli, zoo_runs
from simplepol_envs.algorithms import ENTRY_POINT_GROUP, resolve_algo
from simplepol_envs.detection import check_algo, detect_algo
from simplepol_envs.loading import load_model, model_file
from simplepol_envs.vecnormalize import (
    find_vecnormalize,
    normalizes_inside,
    resolve_vecnormalize,
    vecnormalize_candidates,
)
from simplepol_envs.zoo_runs import normalizes_observations, read_zoo_file, zoo_run

ENV_ID = "Pendulum-v1"
TOY = "toy_algorithms"  # a package outside SB3 with its own algorithm, as sb3_npg is
TOY_PACKAGE = {
    "__init__.py": (
        "from stable_baselines3 import PPO\n\n"
        f"from {TOY}.policies import ToyPolicy\n\n\n"
        "class NPG(PPO):\n"
        "    policy_aliases = {'MlpPolicy': ToyPolicy}\n\n"
        "    def __init__(self, *args, delta: float = 0.05, **kwargs):\n"
        "        super().__init__(*args, **kwargs)\n"
        "        self.delta = delta\n"
    ),
    "policies.py": (
        "from stable_baselines3.common.policies import ActorCriticPolicy\n\n\n"
        "class ToyPolicy(ActorCriticPolicy):\n"
        "    pass\n"
    ),
}
# config.yml as rl-zoo writes it: an OrderedDict as a list of pairs.
CONFIG = """!!python/object/apply:collections.OrderedDict
- - - n_envs
    - 1
  - - normalize
    - {normalize}
  - - policy
    - MlpPolicy
  - - policy_kwargs
    - dict(log_std_init=-2, ortho_init=False)
"""


def make_run(root, algo, source, env_id=ENV_ID, config=None, args=None):
    """A zoo run folder <root>/<algo>/<env>_1 with the model ``source`` as <env>.zip and optional settings files."""
    run = root / algo / f"{env_id}_1"
    (run / env_id).mkdir(parents=True)
    shutil.copy(source, run / f"{env_id}.zip")
    if config is not None:
        (run / env_id / "config.yml").write_text(config)
    if args is not None:
        (run / env_id / "args.yml").write_text(args)
    return run


def rewrite_data(source, target, change):
    """Copy a model zip, passing its saved data through ``change``."""
    with zipfile.ZipFile(source) as archive, zipfile.ZipFile(target, "w") as copy:
        for name in archive.namelist():
            content = archive.read(name)
            if name == "data":
                data = json.loads(content)
                change(data)
                content = json.dumps(data).encode()
            copy.writestr(name, content)
    return target


@pytest.fixture(scope="module")
def models(tmp_path_factory):
    """Untrained PPO, A2C and TRPO models (what they save does not depend on training), and the toy package's NPG."""
    folder = tmp_path_factory.mktemp("models")
    for name, contents in TOY_PACKAGE.items():
        (folder / TOY).mkdir(exist_ok=True)
        (folder / TOY / name).write_text(contents)
    with pytest.MonkeyPatch.context() as patch:
        patch.syspath_prepend(str(folder))
        toy = importlib.import_module(TOY)
        paths = {}
        for name, cls in (("ppo", PPO), ("a2c", A2C), ("trpo", TRPO), ("npg", toy.NPG)):
            kwargs = {} if cls is A2C else {"batch_size": 64}
            cls("MlpPolicy", ENV_ID, n_steps=64, seed=0, device="cpu", **kwargs).save(folder / f"{name}.zip")
            paths[name] = str(folder / f"{name}.zip")
        yield paths
    for name in [module for module in sys.modules if module == TOY or module.startswith(f"{TOY}.")]:
        del sys.modules[name]


@pytest.mark.parametrize("name", ["ppo", "a2c", "trpo"])
def test_each_zip_is_detected_and_loads_with_its_algorithm(models, name):
    assert detect_algo(models[name]) == name
    assert type(load_model(models[name])) is resolve_algo(name)
    check_algo(models[name], resolve_algo(name))


@pytest.mark.parametrize(
    ("saved", "algo", "message"),
    [
        ("trpo", "ppo", r"not saved by PPO \(it has cg_damping, .*which PPO does not have; it lacks PPO's clip_range"),
        ("trpo", "ppo", r"it fits trpo: pass --algo trpo, or leave --algo out to detect it"),
        ("a2c", "ppo", r"not saved by PPO \(it lacks PPO's batch_size, clip_range, .*\); it fits a2c"),
        ("ppo", "a2c", r"not saved by A2C \(it has batch_size, clip_range, .*which A2C does not have\); it fits ppo"),
        ("ppo", "trpo", r"not saved by TRPO .*; it fits ppo: pass --algo ppo"),
        ("npg", "ppo", rf"not saved by PPO \(it has delta, which PPO does not have\); it fits {TOY}:NPG"),
        ("npg", "trpo", rf"not saved by TRPO .*; it fits {TOY}:NPG: pass --algo {TOY}:NPG"),
    ],
)
def test_a_zip_of_another_algorithm_is_refused(models, saved, algo, message):
    with pytest.raises(ValueError, match=message):
        load_model(models[saved], algo)


def test_the_check_can_be_left_out(models):
    assert type(load_model(models["trpo"], "ppo", check=False)) is PPO  # what loading did before: silently


def test_a_zip_of_an_older_version_lacking_a_newer_hyperparameter_still_loads(models, tmp_path):
    older = rewrite_data(models["ppo"], tmp_path / "older.zip", lambda data: data.pop("target_kl"))
    assert type(load_model(str(older), "ppo")) is PPO


def test_a_zoo_folder_of_a_name_rl_zoo_does_not_know_means_the_class_of_the_policys_package(models, tmp_path):
    run = make_run(tmp_path, "npg", models["npg"])
    path = model_file(str(run), ENV_ID)
    assert path == str(run / f"{ENV_ID}.zip")
    assert detect_algo(path) == f"{TOY}:NPG"
    model = load_model(path)
    assert type(model).__module__ == TOY and type(model).__name__ == "NPG"
    # Outside a zoo folder, the one algorithm of the package that fits the zip.
    assert detect_algo(models["npg"]) == f"{TOY}:NPG"


def test_a_zoo_folder_name_registered_as_an_entry_point(models, tmp_path, monkeypatch):
    entry_points = importlib.metadata.entry_points

    def registered(**selection):
        if selection.get("group") == ENTRY_POINT_GROUP:
            point = importlib.metadata.EntryPoint(name="mine", value=f"{TOY}:NPG", group=ENTRY_POINT_GROUP)
            return [point] if selection.get("name") == "mine" else []
        return entry_points(**selection)

    monkeypatch.setattr(importlib.metadata, "entry_points", registered)
    run = make_run(tmp_path, "mine", models["npg"])
    assert detect_algo(str(run / f"{ENV_ID}.zip")) == "mine"
    assert resolve_algo("mine").__name__ == "NPG"
    assert type(load_model(model_file(str(run), ENV_ID))).__name__ == "NPG"


def test_an_unknown_zoo_folder_name_says_to_pass_algo(models, tmp_path):
    unknown = rewrite_data(
        models["ppo"], tmp_path / "unknown.zip", lambda data: data["policy_class"].update(__module__="elsewhere.p")
    )
    run = make_run(tmp_path, "foo", unknown)
    with pytest.raises(ValueError, match=r"its rl-zoo folder names 'foo', .*pass --algo module:Class"):
        load_model(model_file(str(run), ENV_ID))


def test_zoo_run_reads_the_layout(models, tmp_path):
    run = make_run(
        tmp_path, "ppo", models["ppo"], args="!!python/object/apply:collections.OrderedDict\n- - - algo\n    - a2c\n"
    )
    for path in (run, run / f"{ENV_ID}.zip"):
        assert zoo_run(str(path)) == zoo_runs.ZooRun(folder=str(run), algo="a2c", env_id=ENV_ID)  # args.yml says
    assert zoo_run(str(tmp_path / "ppo")) is None and zoo_run(models["ppo"]) is None
    uuid = tmp_path / "sac" / f"{ENV_ID}_3_0f8fad5b-d9cb-469f-a165-70867728950e"
    (uuid / ENV_ID).mkdir(parents=True)
    assert zoo_run(str(uuid)) == zoo_runs.ZooRun(folder=str(uuid), algo="sac", env_id=ENV_ID)  # train --uuid


def test_a_zoo_runs_env_kwargs_are_args_yml_s_else_config_yml_s_as_rl_zoo_enjoy_reads_them(models, tmp_path):
    pairs = "!!python/object/apply:collections.OrderedDict\n- - - env_kwargs\n    - {}\n"
    config = pairs.format("frame_skip: 2")
    run = make_run(tmp_path / "config", "ppo", models["ppo"], config=config, args=pairs.format("null"))
    assert zoo_run(str(run)).env_kwargs() == {"frame_skip": 2}
    run = make_run(tmp_path / "both", "ppo", models["ppo"], config=config, args=pairs.format("{reset_noise_scale: 0}"))
    assert zoo_run(str(run)).env_kwargs() == {"reset_noise_scale": 0}  # --env-kwargs replace the config's
    assert zoo_run(str(make_run(tmp_path / "none", "ppo", models["ppo"]))).env_kwargs() == {}
    run = make_run(tmp_path / "bad", "ppo", models["ppo"], config=pairs.format("frame_skip"))
    with pytest.raises(ValueError, match=r"config.yml: env_kwargs is 'frame_skip', expected a mapping"):
        zoo_run(str(run)).env_kwargs()


@pytest.mark.parametrize("pyyaml", [True, False])
def test_read_zoo_file_reads_rl_zoos_pairs(tmp_path, monkeypatch, pyyaml):
    if not pyyaml:
        monkeypatch.setitem(sys.modules, "yaml", None)  # import yaml fails
    path = tmp_path / "config.yml"
    path.write_text(CONFIG.format(normalize="'{''norm_obs'': True, ''norm_reward'': False}'"))
    settings = read_zoo_file(str(path))
    assert settings["normalize"] == "{'norm_obs': True, 'norm_reward': False}" and settings["n_envs"] == 1
    assert settings["policy_kwargs"] == "dict(log_std_init=-2, ortho_init=False)"
    assert read_zoo_file(str(tmp_path / "missing.yml")) == {}


@pytest.mark.parametrize(
    ("setting", "normalizes"),
    [
        (True, True),
        (False, False),
        (None, False),
        ("true", True),
        ("False", False),
        ("{'norm_obs': True, 'norm_reward': False}", True),
        ("{'norm_obs': False, 'norm_reward': True}", False),
        ("dict(norm_obs=False, norm_reward=True)", False),
        ("dict(gamma=0.99)", True),
        ({"norm_reward": True}, True),
    ],
)
def test_normalizes_observations(setting, normalizes):
    assert normalizes_observations(setting) is normalizes


def test_model_file_of_a_folder(models, tmp_path):
    run = make_run(tmp_path, "ppo", models["ppo"])
    assert model_file(str(run), "SimpleHopperPeaked-v0") == str(run / f"{ENV_ID}.zip")  # the run's env, not --env
    (run / f"{ENV_ID}.zip").rename(run / "best_model.zip")
    assert model_file(str(run), ENV_ID) == str(run / "best_model.zip")
    (run / "best_model.zip").unlink()
    with pytest.raises(
        ValueError, match=re.escape(f"No model in the folder {str(run)!r}: looked for {run}/{ENV_ID}.zip")
    ):
        model_file(str(run), ENV_ID)
    assert model_file(models["ppo"], ENV_ID) == models["ppo"]


def save_statistics(path):
    venv = VecNormalize(DummyVecEnv([lambda: gym.make(ENV_ID)]))
    venv.save(str(path))
    return str(path)


@pytest.mark.parametrize(
    ("config", "args"),
    [
        (CONFIG.format(normalize="'{''norm_obs'': True, ''norm_reward'': False}'"), None),
        (CONFIG.format(normalize="true"), None),
        (None, "!!python/object/apply:collections.OrderedDict\n- - - hyperparams\n    - normalize: true\n"),
    ],
)
def test_missing_statistics_of_a_normalized_zoo_run_are_an_error(models, tmp_path, capsys, config, args):
    run = make_run(tmp_path, "ppo", models["ppo"], config=config, args=args)
    path = str(run / f"{ENV_ID}.zip")
    missing = run / ENV_ID / "vecnormalize.pkl"
    with pytest.raises(ValueError, match=re.escape(f"its VecNormalize statistics {str(missing)!r} are missing")):
        resolve_vecnormalize(path, ENV_ID, lambda: gym.make(ENV_ID))
    # --no-vecnormalize: raw observations, as asked, with a warning.
    assert resolve_vecnormalize(path, ENV_ID, lambda: gym.make(ENV_ID), search=False) == (None, None)
    assert "--no-vecnormalize evaluates it on raw observations" in capsys.readouterr().err
    # With the statistics where rl-zoo saves them: found.
    save_statistics(missing)
    found, statistics = resolve_vecnormalize(path, ENV_ID, lambda: gym.make(ENV_ID))
    assert found == str(missing) and isinstance(statistics, VecNormalize)


def test_a_zoo_run_without_normalize_is_evaluated_on_raw_observations_without_warning(models, tmp_path, capsys):
    run = make_run(tmp_path, "ppo", models["ppo"], config=CONFIG.format(normalize="false"))
    assert resolve_vecnormalize(str(run / f"{ENV_ID}.zip"), ENV_ID, lambda: gym.make(ENV_ID)) == (None, None)
    assert capsys.readouterr().err == ""


def test_a_bare_zip_without_statistics_gets_a_warning_naming_the_files_looked_for(models, tmp_path, capsys):
    path = shutil.copy(models["ppo"], tmp_path / "hopper.zip")
    assert resolve_vecnormalize(str(path), ENV_ID, lambda: gym.make(ENV_ID)) == (None, None)
    err = capsys.readouterr().err
    assert err.startswith(
        f"warning: no VecNormalize statistics for {str(path)!r} (looked for {tmp_path}/vecnormalize.pkl"
    )
    assert "it is evaluated on raw observations" in err
    resolve_vecnormalize(str(path), ENV_ID, lambda: gym.make(ENV_ID), search=False)  # --no-vecnormalize: silent
    assert capsys.readouterr().err == ""


def test_a_checkpoint_gets_its_own_statistics(models, tmp_path):
    run = make_run(tmp_path, "ppo", models["ppo"])
    checkpoint = shutil.copy(models["ppo"], run / "rl_model_64_steps.zip")
    final = save_statistics(run / ENV_ID / "vecnormalize.pkl")
    assert find_vecnormalize(str(checkpoint), ENV_ID) == final
    own = save_statistics(run / "rl_model_vecnormalize_64_steps.pkl")
    assert vecnormalize_candidates(str(checkpoint), ENV_ID)[0] == own
    assert find_vecnormalize(str(checkpoint), ENV_ID) == own
    assert find_vecnormalize(str(run / "best_model.zip"), "SimpleHopperPeaked-v0") == final  # the run's env


def test_a_bare_zip_whose_policy_normalizes_itself_gets_no_warning(tmp_path, capsys):
    # sb3-npg's policies record normalize_observations in their saved policy_kwargs; any SB3 zip may carry it
    path = tmp_path / "self_normalizing.zip"
    with zipfile.ZipFile(path, "w") as archive:
        archive.writestr("data", json.dumps({"policy_kwargs": {"normalize_observations": True}}))
    assert normalizes_inside(str(path))
    assert resolve_vecnormalize(str(path), ENV_ID, lambda: gym.make(ENV_ID)) == (None, None)
    assert capsys.readouterr().err == ""


def test_add_model_arguments_takes_one_value_or_one_per_model():
    single, many = argparse.ArgumentParser(), argparse.ArgumentParser()
    cli.add_model_arguments(single)
    cli.add_model_arguments(many, many=True)
    argv = ["--algo", "ppo", "--vecnormalize", "a.pkl"]
    assert vars(single.parse_args(argv)) == {"algo": "ppo", "vecnormalize": "a.pkl", "no_vecnormalize": False}
    parsed = many.parse_args([*argv, "b.pkl", "--no-vecnormalize"])
    assert vars(parsed) == {"algo": ["ppo"], "vecnormalize": ["a.pkl", "b.pkl"], "no_vecnormalize": True}
    without = argparse.ArgumentParser()
    cli.add_model_arguments(without, vecnormalize=False)
    assert vars(without.parse_args([])) == {"algo": None, "no_vecnormalize": False}
