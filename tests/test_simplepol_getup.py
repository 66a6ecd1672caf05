"""The get-up evaluation: share of lying starts a policy gets up from, and its speed then against from standing."""

import math
import os

os.environ.setdefault("MUJOCO_GL", "egl")

import gymnasium as gym
import numpy as np
import pandas as pd
import pytest
from sb3_contrib import TRPO
from stable_baselines3 import PPO
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

import sb3_npg
import simplepol_envs
from simplepol_envs import getup
from simplepol_envs.loading import policy_fn

HOPPER = "SimpleHopperDiverse-v0"
WALKER = "SimpleWalkerDiverse-v0"


class ZeroPolicy:
    """No torque: lies where it starts, and falls from standing."""

    def __init__(self, n_actions: int = 3):
        self.n_actions = n_actions

    def predict(self, obs, deterministic=True):
        return np.zeros(self.n_actions, dtype=np.float32), None


class StiffPolicy:
    """PD control of the Hopper's three joints to 0 (obs: qpos[1:], then qvel): it stays standing."""

    def predict(self, obs, deterministic=True):
        return np.clip(-5.0 * obs[2:5] - 0.5 * obs[8:11], -1.0, 1.0).astype(np.float32), None


class ToyPolicy(ActorCriticPolicy):
    """A policy class of a package outside SB3 (this module), as sb3_npg's are."""


class NPG(PPO):
    """An algorithm that rl-zoo does not know, defined beside its policy class, as sb3_npg's NPG is."""

    policy_aliases = {"MlpPolicy": ToyPolicy}


class FlailPolicy:
    """Open-loop bang-bang torques: gets the Hopper up from some lying starts (a fresh one per episode)."""

    def __init__(self):
        self.step = 0

    def predict(self, obs, deterministic=True):
        self.step += 1
        return np.sign(np.sin(0.1 * self.step + np.arange(3))).astype(np.float32), None


def test_zero_torque_lies_and_falls():
    episodes = getup.evaluate_getup(ZeroPolicy(6), WALKER, n_episodes=2, within=0.5, max_episode_steps=100)
    assert list(episodes["start"]) == ["lying"] * 2 + ["standing"] * 2
    assert list(episodes["seed"]) == [0, 1, 0, 1]
    lying = episodes[episodes["start"] == "lying"]
    assert not lying["up"].any() and lying["time_to_up"].isna().all()
    assert (lying["length"] == 62).all()  # not up after 0.5 s = 62.5 steps of 8 ms: stopped there
    standing = episodes[episodes["start"] == "standing"]
    assert standing["up"].all() and (standing["time_to_up"] == 0).all() and (standing["length"] == 100).all()
    summary = getup.summarize(episodes)
    assert summary["episodes"] == 2 and summary["up_share"] == 0.0
    assert math.isnan(summary["time_to_up"]) and math.isnan(summary["speed_after_up"]) and math.isnan(summary["ratio"])


def test_healthy_height_is_read_from_the_env():
    assert getup.healthy_height(simplepol_envs.make(HOPPER)) == 0.7
    assert getup.healthy_height(simplepol_envs.make(WALKER)) == 0.8
    assert getup.healthy_height(simplepol_envs.make(HOPPER, healthy_z_range=(0.3, 9.0))) == 0.3


def test_stiff_policy_stays_up_from_standing():
    env = getup.make_env(HOPPER, "standing", max_episode_steps=250)
    for seed in range(2):
        act = policy_fn(StiffPolicy(), None, deterministic=True)
        heights = []
        obs, _ = env.reset(seed=seed)
        for _ in range(250):
            obs, _, _, _, info = env.step(act(obs))
            heights.append(info["z_position"])
        assert min(heights) > 1.1
    summary = getup.summarize(getup.evaluate_getup(StiffPolicy(), HOPPER, n_episodes=2, max_episode_steps=250))
    assert summary["up_share"] == 0.0 and abs(summary["speed_standing"]) < 0.05


def _replay_x(seed: int, steps: int) -> list[float]:
    """x of the torso after reset and after each step of a fresh FlailPolicy, read from qpos."""
    env = getup.make_env(HOPPER, "lying", max_episode_steps=300)
    policy = FlailPolicy()
    obs, _ = env.reset(seed=seed)
    xs = [float(env.unwrapped.data.qpos[0])]
    for _ in range(steps):
        obs, _, _, _, info = env.step(policy.predict(obs)[0])
        assert info["x_position"] == env.unwrapped.data.qpos[0]
        xs.append(float(info["x_position"]))
    return xs


def test_speed_arithmetic_against_x_positions():
    env = getup.make_env(HOPPER, "lying", max_episode_steps=300)
    dt = env.unwrapped.dt
    results = {}
    for seed in (0, 2, 4):
        policy = FlailPolicy()
        results[seed] = getup.run_episode(env, lambda obs, p=policy: p.predict(obs)[0], seed, 0.7, within=2.0)
    up, not_up = results[2], results[4]
    assert up["up"] and not not_up["up"]
    xs = _replay_x(2, 300)
    up_step = round(up["time_to_up"] / dt)
    assert 0 < up_step <= 250 and up["length"] == 300 and up["duration"] == pytest.approx(300 * dt)
    assert (up["x_start"], up["x_up"], up["x_end"]) == (xs[0], xs[up_step], xs[300])
    assert up["speed_after_up"] == pytest.approx((xs[300] - xs[up_step]) / ((300 - up_step) * dt))
    assert up["speed"] == pytest.approx((xs[300] - xs[0]) / (300 * dt))
    assert not_up["length"] == 250 and math.isnan(not_up["speed_after_up"])  # stopped after 2 s
    # The ratio and the means over the episodes that got up.
    episodes = pd.DataFrame(
        [{"start": "lying", **row} for row in results.values()]
        + [{"start": "standing", "speed": speed, "up": True} for speed in (0.5, 1.5)]
    )
    summary = getup.summarize(episodes)
    got_up = [row for row in results.values() if row["up"]]
    assert summary["up_share"] == pytest.approx(len(got_up) / 3)
    assert summary["time_to_up"] == pytest.approx(np.mean([row["time_to_up"] for row in got_up]))
    assert summary["speed_standing"] == 1.0
    assert summary["ratio"] == pytest.approx(np.mean([row["speed_after_up"] for row in got_up]))


def test_seeded_episodes_are_deterministic():
    first = getup.evaluate_getup(StiffPolicy(), HOPPER, n_episodes=2, seed=5, max_episode_steps=40)
    again = getup.evaluate_getup(StiffPolicy(), HOPPER, n_episodes=2, seed=5, max_episode_steps=40)
    pd.testing.assert_frame_equal(first, again)
    assert list(first["seed"]) == [5, 6, 5, 6]


@pytest.fixture(scope="module")
def zoo_run(tmp_path_factory):
    """An untrained PPO model with VecNormalize statistics, laid out as a zoo run folder."""
    folder = tmp_path_factory.mktemp("logs") / "ppo" / f"{HOPPER}_1"
    (folder / HOPPER).mkdir(parents=True)
    env = VecNormalize(DummyVecEnv([lambda: gym.make(HOPPER)]), norm_reward=False)
    PPO("MlpPolicy", env, n_steps=64, seed=0, device="cpu").save(folder / f"{HOPPER}.zip")
    env.save(str(folder / HOPPER / "vecnormalize.pkl"))
    return folder


def test_command_on_zoo_run_folder_and_zip(zoo_run, tmp_path, capsys):
    out = tmp_path / "tables"
    models = [str(zoo_run), str(zoo_run / f"{HOPPER}.zip")]
    args = ["--model", *models, "--env", HOPPER, "--episodes", "2", "--within", "0.1", "--max-episode-steps", "30"]
    getup.main([*args, "--out", str(out)])
    printed = capsys.readouterr()
    assert f"VecNormalize: {zoo_run / HOPPER / 'vecnormalize.pkl'}" in printed.out and "speed_after_up" in printed.out
    assert f"wrote {out / 'getup.csv'}" in printed.out and "deprecated" not in printed.err
    table = pd.read_csv(out / "getup.csv")
    assert list(table.columns) == list(getup.COLUMNS)
    assert list(table["model"]) == models and (table["env"] == HOPPER).all() and (table["episodes"] == 2).all()
    # The same model, seeds and statistics give the same numbers.
    pd.testing.assert_frame_equal(table.iloc[[0], 2:], table.iloc[[1], 2:].reset_index(drop=True))
    assert table.loc[0, "up_share"] == 0.0  # an untrained policy does not get up in 0.1 s


def test_command_with_one_statistics_file_per_model_and_the_old_out_file(zoo_run, tmp_path, capsys):
    statistics = zoo_run / HOPPER / "vecnormalize.pkl"
    model = str(zoo_run / f"{HOPPER}.zip")
    out = tmp_path / "old" / "table.csv"
    args = ["--model", model, model, "--vecnormalize", str(statistics), str(statistics), "--env", HOPPER]
    args += ["--episodes", "1", "--within", "0.1", "--env-kwargs", "max_episode_steps:10", "--out", str(out)]
    table = getup.run(args)
    printed = capsys.readouterr()
    assert printed.out.count(f"VecNormalize: {statistics}") == 2
    assert f"--out {out} (a file) is deprecated" in printed.err  # the old spelling still writes that file
    pd.testing.assert_frame_equal(pd.read_csv(out), table)


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--episodes", "0"], "argument --episodes: must be an integer >= 1, got '0'"),
        (["--within", "0"], "argument --within: must be a finite number > 0, got '0'"),
        (["--within", "-1"], "argument --within: must be a finite number > 0, got '-1'"),
        (["--within", "nan"], "argument --within: must be a finite number, got 'nan'"),
        (["--max-episode-steps", "0"], "argument --max-episode-steps: must be an integer >= 1, got '0'"),
        (["--env-kwargs", "prone_fraction:half"], "argument --env-kwargs: the value of 'prone_fraction', 'half'"),
    ],
)
def test_bad_numbers_are_usage_errors(extra, message, tmp_path, capsys):
    with pytest.raises(SystemExit) as stopped:
        getup.run(["--model", str(tmp_path / "missing.zip"), "--env", HOPPER, *extra])
    assert stopped.value.code == 2 and message in capsys.readouterr().err


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--env", "SimpleSwimmerDiverse-v0"], "has no lying starts"),
        (["--env", "SimpleAntDiverse-v0"], "has no lying starts"),
        (["--env-kwargs", "prone_fraction:0.5"], "prone_fraction is set by the evaluation"),
        (["--env-kwargs", '{"prone_fraction": 0.5}'], "prone_fraction is set by the evaluation"),  # old JSON form
        (["--env", "NoSuchEnv-v0"], "Unknown environment"),
    ],
)
def test_argument_errors(extra, message, tmp_path):
    args = ["--model", str(tmp_path / "missing.zip"), "--env", HOPPER, *extra]
    with pytest.raises(ValueError, match=message):
        getup.run(args)


def test_library_argument_errors():
    with pytest.raises(ValueError, match="n_episodes must be at least 1"):
        getup.evaluate_getup(ZeroPolicy(), HOPPER, n_episodes=0)
    with pytest.raises(ValueError, match="within must be positive"):
        getup.evaluate_getup(ZeroPolicy(), HOPPER, within=0.0)
    with pytest.raises(ValueError, match="Observation space mismatch"):
        getup.evaluate_getup(PPO("MlpPolicy", "Pendulum-v1", device="cpu"), HOPPER, n_episodes=1)


def test_command_infers_the_algorithm_of_a_zoo_run_folder_of_a_name_rl_zoo_does_not_know(tmp_path, capsys):
    run = tmp_path / "logs" / "npg" / f"{HOPPER}_1"
    (run / HOPPER).mkdir(parents=True)
    NPG("MlpPolicy", HOPPER, n_steps=64, batch_size=64, seed=0, device="cpu").save(run / f"{HOPPER}.zip")
    args = ["--model", str(run), "--env", HOPPER, "--episodes", "1", "--within", "0.1", "--max-episode-steps", "5"]
    table = getup.run(args)  # no --algo
    assert list(table["model"]) == [str(run)]
    printed = capsys.readouterr()
    assert f"{run}: {run / HOPPER}.zip (NPG), VecNormalize: None" in printed.out
    assert "warning: no VecNormalize statistics" in printed.err  # the run has no config.yml to say


def test_command_evaluates_a_trpo_zoo_run_as_an_npg_zip(tmp_path, capsys):
    """
    The baseline's zoo run (sb3-contrib TRPO with VecNormalize statistics) and NPG's zip alone (its policy normalizes
    its own observations) go through the same command; each row is what :func:`getup.evaluate_getup` gives the
    loaded model with its statistics on the same seeded starts.
    """
    trpo_run = tmp_path / "logs" / "trpo" / f"{HOPPER}_1"
    (trpo_run / HOPPER).mkdir(parents=True)
    env = VecNormalize(DummyVecEnv([lambda: gym.make(HOPPER)]), norm_reward=False)
    trpo = TRPO("MlpPolicy", env, n_steps=64, batch_size=64, seed=0, device="cpu").learn(64)
    trpo.save(trpo_run / f"{HOPPER}.zip")
    env.save(str(trpo_run / HOPPER / "vecnormalize.pkl"))
    npg_zip = tmp_path / "npg.zip"
    npg = sb3_npg.NPG("RFFPolicy", HOPPER, n_steps=64, seed=0).learn(64)
    npg.save(npg_zip)
    common = ["--env", HOPPER, "--episodes", "2", "--within", "0.2", "--max-episode-steps", "20", "--seed", "3"]
    table = pd.concat(
        [
            getup.run(["--model", str(trpo_run), "--algo", "trpo", *common]),
            getup.run(["--model", str(npg_zip), "--algo", "sb3_npg:NPG", *common]),
        ],
        ignore_index=True,
    )
    printed = capsys.readouterr().out
    assert f"VecNormalize: {trpo_run / HOPPER / 'vecnormalize.pkl'}" in printed and "VecNormalize: None" in printed
    assert list(table["model"]) == [str(trpo_run), str(npg_zip)] and list(table.columns) == list(getup.COLUMNS)
    statistics = VecNormalize.load(str(trpo_run / HOPPER / "vecnormalize.pkl"), DummyVecEnv([lambda: gym.make(HOPPER)]))
    models = [(TRPO.load(trpo_run / f"{HOPPER}.zip", device="cpu"), statistics), (sb3_npg.NPG.load(npg_zip), None)]
    for row, (model, vec_normalize) in zip(table.itertuples(), models, strict=True):
        episodes = getup.evaluate_getup(
            model, HOPPER, n_episodes=2, within=0.2, seed=3, vec_normalize=vec_normalize, max_episode_steps=20
        )
        expected = getup.summarize(episodes)
        assert {key: getattr(row, key) for key in expected} == pytest.approx(expected, nan_ok=True)
