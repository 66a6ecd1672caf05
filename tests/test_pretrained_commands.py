"""
Folding VecNormalize statistics into a policy, and the commands of ``python -m sb3_npg.pretrained``: ``add`` and
``gallery`` on briefly trained zoo runs, and the catalog folder every command reads.
"""

import dataclasses
import hashlib

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import VecNormalize

import sb3_npg.pretrained as pretrained
from sb3_npg import NPG
from sb3_npg.pretrained import catalog
from sb3_npg.pretrained.__main__ import main
from sb3_npg.pretrained.folding import fold_vecnormalize
from sb3_npg.pretrained.gallery import BEGIN, END, filmstrip_start
from simplepol_envs.vecnormalize import normalizes_inside

STOCK_ENV = "Hopper-v5"  # a stock env whose random episodes end early: cheap to measure


# -- folding VecNormalize statistics into the policy ----------------------------------------------------------------


@pytest.fixture(scope="module")
def zoo_models(tmp_path_factory):
    """A briefly trained NPG model of each kind in a VecNormalize (as the shipped zoo configs train), and its env."""
    trained = {}
    for policy in ("RFFPolicy", "LinearPolicy"):
        env = VecNormalize(make_vec_env(STOCK_ENV, n_envs=1, seed=0), norm_reward=False)
        model = NPG(policy, env, n_steps=512, seed=0, policy_kwargs={"log_std_init": -0.5})
        model.learn(1024)
        env.training = False
        trained[policy] = (model, env)
    return trained


def observations(env: VecNormalize, n: int = 100) -> np.ndarray:
    """:return: raw observations of the env's own episodes, and others at several scales of its statistics"""
    raw = gym.make(STOCK_ENV)
    seen = [raw.reset(seed=seed)[0] for seed in range(10)]
    rng = np.random.default_rng(0)
    std = np.sqrt(env.obs_rms.var)
    seen += [env.obs_rms.mean + std * rng.normal(size=std.shape) * scale for scale in np.linspace(0.1, 20, n)]
    return np.stack(seen).astype(np.float64)


@pytest.mark.parametrize("policy", ["RFFPolicy", "LinearPolicy"])
def test_a_folded_model_predicts_on_raw_observations_what_the_original_does_on_normalized_ones(
    zoo_models, policy, tmp_path
):
    model, env = zoo_models[policy]
    folded = fold_vecnormalize(model, env)
    assert folded.policy.normalize_observations and folded.policy_kwargs["normalize_observations"] is True
    assert not model.policy.normalize_observations  # the original is left as it was
    raw = observations(env)
    expected, _ = model.predict(env.normalize_obs(raw), deterministic=True)
    actions, _ = folded.predict(raw, deterministic=True)
    np.testing.assert_allclose(actions, expected, rtol=0, atol=1e-6)
    # One zip, nothing beside it: loaded again, it acts the same.
    folded.save(tmp_path / "folded.zip")
    assert normalizes_inside(str(tmp_path / "folded.zip"))
    again, _ = NPG.load(tmp_path / "folded.zip").predict(raw, deterministic=True)
    np.testing.assert_array_equal(again, actions)
    # The value function sees the same normalized observations too.
    as_tensor = folded.policy.obs_to_tensor(raw)[0]
    normalized = model.policy.obs_to_tensor(env.normalize_obs(raw))[0]
    np.testing.assert_allclose(
        folded.policy.predict_values(as_tensor).detach().numpy(),
        model.policy.predict_values(normalized).detach().numpy(),
        atol=1e-5,
    )


def test_folding_refuses_statistics_the_policy_normalizer_would_apply_otherwise(zoo_models):
    model, env = zoo_models["LinearPolicy"]
    for name, value in (("clip_obs", 5.0), ("epsilon", 1e-4)):
        changed = VecNormalize(make_vec_env(STOCK_ENV, n_envs=1), norm_reward=False, **{name: value})
        with pytest.raises(ValueError, match=rf"have {name}={value!r}, the policy's normalizer"):
            fold_vecnormalize(model, changed)
    unnormalized = VecNormalize(make_vec_env(STOCK_ENV, n_envs=1), norm_obs=False)
    with pytest.raises(ValueError, match=r"normalize no observations \(norm_obs=False\)"):
        fold_vecnormalize(model, unnormalized)
    other = VecNormalize(make_vec_env("Pendulum-v1", n_envs=1), norm_reward=False)
    with pytest.raises(ValueError, match=r"observations of shape \(3,\), the policy takes 11"):
        fold_vecnormalize(model, other)
    with pytest.raises(ValueError, match="already normalizes its observations"):
        fold_vecnormalize(fold_vecnormalize(model, env), env)


# -- the commands ---------------------------------------------------------------------------------------------------

ZOO_CONFIG = """!!python/object/apply:collections.OrderedDict
- - - normalize
    - '{''norm_obs'': True, ''norm_reward'': False}'
  - - policy
    - RFFPolicy
"""
TRAINING = ["--seed", "0", "--commit", "abcdef1", "--command", "sb3-npg-zoo train --algo npg --env Hopper-v5"]
QUICK = ["--episodes", "2", "--check-episodes", "1", "--getup-episodes", "1", "--turn-episodes", "1"]


def zoo_run(tmp_path, zoo_models, statistics=True):
    """:return: an rl-zoo run folder of the RFF model: ``<env>.zip``, ``<env>/config.yml`` and its statistics"""
    model, env = zoo_models["RFFPolicy"]
    run = tmp_path / "logs" / "npg" / f"{STOCK_ENV}_1"
    (run / STOCK_ENV).mkdir(parents=True)
    model.save(run / f"{STOCK_ENV}.zip")
    (run / STOCK_ENV / "config.yml").write_text(ZOO_CONFIG)
    if statistics:
        env.save(str(run / STOCK_ENV / "vecnormalize.pkl"))
    return run


def usage_error(argv, capsys) -> str:
    """:return: the message of a command line that must stop with a usage error (exit status 2)"""
    with pytest.raises(SystemExit) as stopped:
        main(argv)
    assert stopped.value.code == 2
    return capsys.readouterr().err


@pytest.mark.slow
def test_add_folds_a_zoo_runs_statistics_into_one_measured_zip(tmp_path, zoo_models, capsys):
    run = zoo_run(tmp_path, zoo_models)
    folder = tmp_path / "catalog"
    argv = ["add", "--dir", str(folder), "--model", str(run), "--env", STOCK_ENV, *TRAINING, *QUICK]
    assert main(argv) == 0
    assert "with " in capsys.readouterr().out  # says what it folded
    (entry,) = catalog.read_catalog(folder)
    model, env = zoo_models["RFFPolicy"]
    assert (entry.env_id, entry.policy, entry.file, entry.seed, entry.commit) == (
        STOCK_ENV,
        "rff",
        f"{STOCK_ENV}_rff.zip",
        0,
        "abcdef1",
    )
    assert entry.steps == entry.num_timesteps == model.num_timesteps and entry.getup is None  # no lying starts
    # every window as tight: the longest, whole episodes
    assert (entry.evaluation.episodes, entry.check.episodes, entry.check.seeds, entry.check.steps) == (2, 1, [0], 1000)
    shipped = folder / catalog.MODELS_FOLDER / entry.file
    assert hashlib.sha256(shipped.read_bytes()).hexdigest() == entry.sha256 and normalizes_inside(str(shipped))
    raw = observations(env, 10)
    expected, _ = model.predict(env.normalize_obs(raw), deterministic=True)
    np.testing.assert_allclose(NPG.load(shipped).predict(raw, deterministic=True)[0], expected, atol=1e-6)
    # The check, as a fresh install repeats it; a figure it does not meet fails it.
    assert main(["check", "--dir", str(folder)]) == 0
    assert f"{STOCK_ENV} rff: " in capsys.readouterr().out
    off = dataclasses.replace(
        entry.check, returns=tuple(2 * value + 100 for value in entry.check.returns), rel_tol=0.01
    )
    catalog.write_catalog(folder, [dataclasses.replace(entry, check=off)])
    assert main(["check", "--dir", str(folder), "--env", STOCK_ENV, "--policy", "rff"]) == 1
    assert "FAILED" in capsys.readouterr().out
    catalog.write_catalog(folder, [entry])
    assert main(["list", "--dir", str(folder)]) == 0
    assert capsys.readouterr().out.startswith(f"{STOCK_ENV} rff: return ")
    # A second model of that env and kind replaces the first only when asked to.
    message = usage_error(argv, capsys)
    assert f"already ships a rff policy for {STOCK_ENV} (seed 0, commit abcdef1): pass --replace" in message
    assert main([*argv, "--replace", "--steps", "1000"]) == 0
    assert [item.steps for item in catalog.read_catalog(folder)] == [1000]


@pytest.fixture(scope="module")
def swimmer_zip(tmp_path_factory):
    """An NPG model of the Diverse Swimmer trained one iteration, saved."""
    path = tmp_path_factory.mktemp("swimmer") / "swimmer.zip"
    NPG("LinearPolicy", "SimpleSwimmerDiverse-v0", n_steps=64, seed=0).learn(64).save(path)
    return path


def expected_turn_back(path, episodes):
    """:return: the distances along +x of Figure 5's turn test on the Peaked Swimmer: unturned, turned by +-pi/2"""
    from simplepol_envs.robustness import evaluate_robustness

    model = NPG.load(path, device="cpu")
    rows = evaluate_robustness(
        model, "SimpleSwimmerPeaked-v0", [0.0, np.pi / 2, -np.pi / 2], "turn", n_episodes=episodes, seed=10000
    )
    distances = [rows.loc[rows["magnitude"] == angle, "distance"] for angle in (0.0, np.pi / 2, -np.pi / 2)]
    assert all(len(angle) == episodes for angle in distances)
    return distances[0].mean(), (distances[1].mean() + distances[2].mean()) / 2


@pytest.mark.slow
def test_add_measures_the_turn_back_of_a_diverse_swimmer(tmp_path, swimmer_zip, capsys):
    folder = tmp_path / "catalog"
    argv = ["add", "--dir", str(folder), "--model", str(swimmer_zip), "--env", "SimpleSwimmerDiverse-v0", *TRAINING]
    assert main([*argv, *QUICK, "--episodes", "1", "--no-vecnormalize"]) == 0
    (entry,) = catalog.read_catalog(folder)
    assert entry.getup is None and (entry.turn.episodes, entry.turn.seed, entry.turn.angle) == (1, 10000, np.pi / 2)
    unturned, turned = expected_turn_back(folder / catalog.MODELS_FOLDER / entry.file, 1)
    assert entry.turn.distance_unturned == pytest.approx(unturned, rel=1e-9)
    assert entry.turn.distance_turned == pytest.approx(turned, rel=1e-9)
    # The share of the unturned distance, where it went forward unturned (this barely trained one may not).
    ratio = turned / unturned if unturned > 0 else np.nan
    assert entry.turn.ratio == pytest.approx(ratio, rel=1e-9, nan_ok=True)
    assert "after a +-pi/2 turn " in capsys.readouterr().out


def test_add_refuses_what_would_not_act_on_raw_observations_or_does_not_fit(tmp_path, zoo_models, capsys):
    folder = str(tmp_path / "catalog")
    run = zoo_run(tmp_path, zoo_models, statistics=False)
    base = ["add", "--dir", folder, "--env", STOCK_ENV, *TRAINING, *QUICK]
    message = usage_error([*base, "--model", str(run)], capsys)
    assert "was trained on normalized observations" in message and "statistics are missing" in message
    bare = tmp_path / "bare.zip"
    zoo_models["LinearPolicy"][0].save(bare)
    message = usage_error([*base, "--model", str(bare)], capsys)
    assert "does not normalize its observations and has no VecNormalize statistics" in message
    assert "--no-vecnormalize if it was trained on raw observations" in message
    message = usage_error([*base, "--model", str(bare), "--policy", "rff", "--no-vecnormalize"], capsys)
    assert "argument --policy: the model's policy is a LinearPolicy, a linear policy, not rff" in message
    message = usage_error([*base, "--model", str(bare), "--vecnormalize", str(tmp_path / "none.pkl")], capsys)
    assert "none.pkl' does not exist" in message
    message = usage_error([*base, "--model", str(bare), "--no-vecnormalize", "--seed", "5"], capsys)
    assert "argument --seed: the model was trained with seed 0, not 5" in message
    message = usage_error([*base, "--model", str(bare), "--no-vecnormalize", "--steps", "2000000"], capsys)
    assert "argument --steps: the model counts 1,024 steps, fewer than 2,000,000" in message
    mismatched = ["add", "--dir", folder, "--env", "Pendulum-v1", *TRAINING, "--model", str(bare), "--no-vecnormalize"]
    assert "Observation space mismatch" in usage_error(mismatched, capsys)
    # A run whose env was made with env_kwargs plays on another env than the one a shipped policy is loaded for.
    (run / STOCK_ENV / "config.yml").write_text(ZOO_CONFIG + "  - - env_kwargs\n    - {frame_skip: 2}\n")
    message = usage_error([*base, "--model", str(run)], capsys)
    assert f"was trained on {STOCK_ENV} made with env_kwargs {{'frame_skip': 2}}" in message
    assert not (tmp_path / "catalog" / catalog.CATALOG_FILE).exists()


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (["--commit", "HEAD"], "argument --commit: expected a git commit"),
        (["--seed", "-1"], "argument --seed: must be an integer >= 0"),
        (["--steps", "0"], "argument --steps: must be an integer >= 1"),
        (["--command", " "], "argument --command: must not be empty"),
        (["--env", "Nope-v0"], "argument --env: 'Nope-v0' is not a registered gymnasium id"),
        (["--policy", "mlp"], "argument --policy: Unknown policy kind 'mlp'"),
        (["--episodes", "0"], "argument --episodes: must be an integer >= 1"),
        (["--turn-episodes", "0"], "argument --turn-episodes: must be an integer >= 1"),
        (["--vecnormalize", "a.pkl", "--no-vecnormalize"], "not allowed with argument --vecnormalize"),
    ],
)
def test_add_bad_values_are_usage_errors(change, message, capsys, tmp_path):
    argv = ["add", "--dir", str(tmp_path), "--model", "m.zip", "--env", STOCK_ENV, *TRAINING, *change]
    assert message in usage_error(argv, capsys)


def test_add_keeps_the_package_data_under_its_limit(tmp_path, zoo_models, capsys, monkeypatch):
    import sb3_npg.pretrained.shipping as shipping

    bare = tmp_path / "bare.zip"
    zoo_models["LinearPolicy"][0].save(bare)
    monkeypatch.setattr(shipping, "SIZE_LIMIT", 1000)
    argv = ["add", "--dir", str(tmp_path / "c"), "--model", str(bare), "--no-vecnormalize", "--env", STOCK_ENV]
    assert "over the limit of 1,000 that keeps the wheel small" in usage_error([*argv, *TRAINING], capsys)


@pytest.mark.slow
def test_gallery_measures_again_films_and_rewrites_the_readme_table(tmp_path, swimmer_zip, capsys):
    env_id = "SimpleHopperDiverse-v0"
    model = NPG("LinearPolicy", env_id, n_steps=64, seed=0)
    model.save(tmp_path / "untrained.zip")
    untrained = ["add", "--dir", str(tmp_path), "--model", str(tmp_path / "untrained.zip"), "--env", env_id, *TRAINING]
    assert "the model has not been trained (it counts 0 steps)" in usage_error(untrained, capsys)
    model.learn(64)  # one iteration: it barely moves
    model.save(tmp_path / "model.zip")
    folder = tmp_path / "catalog"
    argv = ["add", "--dir", str(folder), "--model", str(tmp_path / "model.zip"), "--env", env_id, *TRAINING, *QUICK]
    assert main(argv) == 0
    (added,) = catalog.read_catalog(folder)
    assert added.getup is not None and added.getup.episodes == 1 and added.turn is None
    swimmer = ["--model", str(swimmer_zip), "--env", "SimpleSwimmerDiverse-v0", "--no-vecnormalize"]
    assert main(["add", "--dir", str(folder), *swimmer, *TRAINING, *QUICK]) == 0
    readme = tmp_path / "README.md"
    readme.write_text(f"# Title\n\n{BEGIN}\nold table\n{END}\n\nthe rest\n")
    out = tmp_path / "docs" / "pretrained"
    gallery = ["gallery", "--dir", str(folder), "--readme", str(readme), "--out", str(out)]
    measuring = ["--episodes", "1", "--check-episodes", "2", "--check-steps", "30", "--getup-episodes", "2"]
    assert main([*gallery, *measuring, "--turn-episodes", "2"]) == 0
    entry, turning = catalog.read_catalog(folder)
    assert entry.evaluation.episodes == 1 and entry.getup.episodes == 2 and entry.sha256 == added.sha256
    assert entry.turn is None and turning.getup is None and turning.turn.episodes == 2
    unturned, turned = expected_turn_back(folder / catalog.MODELS_FOLDER / turning.file, 2)
    assert (turning.turn.distance_unturned, turning.turn.distance_turned) == pytest.approx((unturned, turned))
    assert (entry.check.episodes, entry.check.steps, len(entry.check.returns)) == (2, 30, 2)
    assert (out / f"{env_id}_linear.png").is_file()
    text = readme.read_text()
    assert text.startswith(f"# Title\n\n{BEGIN}\n| env | policy |") and text.endswith(f"{END}\n\nthe rest\n")
    assert "| speed from standing | after a +-pi/2 turn |" in text and "unturned" in text
    assert "old table" not in text and f'`load("{env_id}", policy="linear")`' in text
    assert f"](docs/pretrained/{env_id}_linear.png)" in text and "commit abcdef1" in text
    # A README without its markers stops before anything is measured.
    readme.write_text("no markers\n")
    assert f"must hold one line {BEGIN}" in usage_error(gallery, capsys)


def test_gallery_on_a_machine_that_cannot_render_stops_first_naming_mujoco_gl(tmp_path, capsys, monkeypatch):
    import mujoco

    import simplepol_envs.rendering

    make_render_env = simplepol_envs.rendering.make_render_env

    def without_opengl(*args, **kwargs):
        env = make_render_env(*args, **kwargs)

        def render():
            raise mujoco.FatalError("an OpenGL platform library has not been loaded into this process")

        env.render = render
        return env

    monkeypatch.setattr(simplepol_envs.rendering, "make_render_env", without_opengl)
    readme = tmp_path / "README.md"
    readme.write_text(f"{BEGIN}\nold table\n{END}\n")
    gallery = ["gallery", "--readme", str(readme), "--out", str(tmp_path / "docs")]  # the package's own catalog
    message = usage_error(gallery, capsys)
    first_filmed = next(entry.env_id for entry in pretrained.available() if filmstrip_start(entry) is not None)
    assert f"cannot render {first_filmed} for the filmstrips (FatalError: an OpenGL platform" in message
    assert "set MUJOCO_GL=egl" in message
    assert readme.read_text() == f"{BEGIN}\nold table\n{END}\n" and not (tmp_path / "docs").exists()


@pytest.mark.parametrize("command", ["list", "check", "gallery"])
def test_a_catalog_folder_that_is_missing_or_a_file_is_a_usage_error_saying_so(command: str, tmp_path, capsys) -> None:
    file = tmp_path / "file"
    file.write_text("")
    missing = tmp_path / "nope"
    for folder, message in ((missing, f"no folder {missing}"), (file, f"{file} is a file, not a catalog folder")):
        with pytest.raises(SystemExit) as stopped:
            main([command, "--dir", str(folder)])
        assert stopped.value.code == 2 and f"argument --dir: {message}" in capsys.readouterr().err
