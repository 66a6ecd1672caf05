"""
Fault injection: every fault ends either survived (training goes on and says so once, with a logger counter) or
stopped at once with an error that names the argument or file. Nothing finished is deleted.
"""

import json
import shutil
import signal
import warnings
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pandas as pd
import pytest
import torch as th
from gymnasium import spaces
from runner_helpers import (
    TABLE1_ARGS,
    TABLE1_RUNS,
    cli,
    hold_env,
    is_alive,
    start_runner,
    wait_for_held_training,
)
from stable_baselines3.common.logger import configure
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize
from torch.nn.utils import parameters_to_vector

import simplepol_envs
from sb3_npg import NPG
from sb3_npg.experiments.__main__ import main
from sb3_npg.experiments.grid import build_grid
from sb3_npg.experiments.layout import MARKER_FILE, model_path
from sb3_npg.experiments.resume import lock_runs, run_state
from simplepol_envs import play

PENDULUM = "Pendulum-v1"


# -- fault-injecting wrappers ----------------------------------------------------------------------------------------


class InjectFault(gym.Wrapper):
    """
    Corrupt the reward or the observation of steps ``start .. start + count - 1`` (counted over all episodes).

    :param env: the env
    :param what: ``"reward"``, ``"observation"`` or ``"reset"`` (the first observation of an episode)
    :param value: the value injected
    :param start: the first corrupted step (or reset)
    :param count: how many steps (or resets) are corrupted
    """

    def __init__(self, env: gym.Env, what: str, value: float = np.nan, start: int = 100, count: int = 20) -> None:
        super().__init__(env)
        self.what, self.value, self.start, self.count = what, value, start, count
        self.steps = self.resets = 0

    def _corrupt(self, observation: np.ndarray) -> np.ndarray:
        observation = observation.copy()
        observation[0] = self.value
        return observation

    def reset(self, **kwargs: Any) -> tuple[np.ndarray, dict[str, Any]]:
        observation, info = self.env.reset(**kwargs)
        self.resets += 1
        corrupt = self.what == "reset" and self.start <= self.resets < self.start + self.count
        return (self._corrupt(observation) if corrupt else observation), info

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        observation, reward, terminated, truncated, info = self.env.step(action)
        self.steps += 1
        if self.start <= self.steps < self.start + self.count:
            if self.what == "reward":
                reward = self.value
            elif self.what == "observation":
                observation = self._corrupt(observation)
        return observation, reward, terminated, truncated, info


def train_with_fault(tmp_path: Path, policy: str, fault: InjectFault, **kwargs: Any) -> tuple[NPG, pd.DataFrame, list]:
    """Train 8 iterations of 512 steps on the faulty env; return the model, its logged values and warnings."""
    model = NPG(policy, fault, n_steps=512, seed=0, **kwargs)
    model.set_logger(configure(str(tmp_path), ["csv"]))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        model.learn(8 * 512)
    told = [str(w.message) for w in caught if issubclass(w.category, RuntimeWarning) and "NPG:" in str(w.message)]
    return model, pd.read_csv(tmp_path / "progress.csv"), told


def all_finite(module: th.nn.Module) -> bool:
    tensors = [*module.parameters(), *(b for name, b in module.named_buffers() if name != "bandwidth")]
    return all(bool(th.isfinite(t).all()) for t in tensors)


# -- non-finite data: survived, said once, counted -------------------------------------------------------------------


@pytest.mark.parametrize("value_function", ["mlp", "quadratic"])
@pytest.mark.parametrize(
    ("what", "value"),
    [("reward", np.nan), ("reward", np.inf), ("reward", 3e38), ("observation", np.nan), ("observation", -np.inf)],
)
def test_non_finite_batch_is_dropped_and_training_goes_on(
    tmp_path: Path, what: str, value: float, value_function: str
) -> None:
    # 3e38 is finite, but two of them overflow the float32 returns: a non-finite value target.
    fault = InjectFault(gym.make(PENDULUM), what, value)
    model, log, told = train_with_fault(
        tmp_path, "LinearPolicy", fault, policy_kwargs={"value_function": value_function}
    )
    assert model.non_finite.dropped_batches == 1  # only the batch holding steps 100 .. 119
    assert model.n_skipped_steps == 0 and model._n_updates == 7  # every other batch took its step
    assert all_finite(model.policy)  # the value function never keeps non-finite weights
    assert len(told) == 1 and "train/dropped_batches" in told[0]
    assert log["train/dropped_batches"].max() == 1
    assert np.isfinite(log["train/value_loss"].dropna()).all()
    if what == "observation":
        assert model.non_finite.repaired_observations == 20 and log["train/repaired_observations"].max() == 20


@pytest.mark.parametrize("policy", [pytest.param("MlpPolicy", marks=pytest.mark.slow), "RFFPolicy"])
def test_non_finite_observations_do_not_crash_the_other_policies(tmp_path: Path, policy: str) -> None:
    # MlpPolicy acts through SB3's loop, where a NaN observation used to fail torch's distribution check.
    model, _, told = train_with_fault(tmp_path, policy, InjectFault(gym.make(PENDULUM), "observation", start=10))
    assert model.non_finite.dropped_batches == 1 and len(told) == 1 and all_finite(model.policy)


def test_non_finite_reset_observation_is_repaired(tmp_path: Path) -> None:
    # The first reset, done by learn() before the first rollout.
    model, _, told = train_with_fault(
        tmp_path, "LinearPolicy", InjectFault(gym.make(PENDULUM), "reset", start=1, count=1)
    )
    assert model.non_finite.dropped_batches == 1 and model.non_finite.repaired_observations == 1
    assert len(told) == 1 and all_finite(model.policy)


def test_non_finite_observation_below_vec_normalize_stops_with_a_clear_error() -> None:
    # Inside the env, below VecNormalize, a NaN observation poisons the running statistics: NPG cannot repair that.
    env = VecNormalize(DummyVecEnv([lambda: InjectFault(gym.make(PENDULUM), "observation")]))
    model = NPG("LinearPolicy", env, n_steps=512, seed=0)
    stopped = pytest.raises(ValueError, match="VecNormalize's running statistics are non-finite")
    with pytest.warns(RuntimeWarning, match="dropped a batch with non-finite data in observations"), stopped:
        model.learn(4 * 512)
    assert model.num_timesteps == 512  # stopped at the next rollout


def test_finite_data_drops_nothing(tmp_path: Path) -> None:
    model, log, told = train_with_fault(tmp_path, "LinearPolicy", InjectFault(gym.make(PENDULUM), "reward", count=0))
    assert model.non_finite.dropped_batches == 0 and not told
    assert (log["train/dropped_batches"].dropna() == 0).all()


# -- hyperparameters and policy arguments: a ValueError that names them --------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"cg_max_steps": True}, "cg_max_steps"),
        ({"n_steps": True}, "n_steps"),
        ({"delta": True}, "delta"),
        ({"gamma": float("nan")}, "gamma"),
        ({"learning_rate": -1.0}, "learning_rate"),
        ({"normalize_advantage": 1}, "normalize_advantage"),
        ({"policy_kwargs": {"log_std_init": 100.0}}, "log_std_init"),
        ({"policy_kwargs": {"log_std_init": -30.0}}, "log_std_init"),
        ({"policy_kwargs": {"log_std_init": float("nan")}}, "log_std_init"),
        ({"policy_kwargs": {"n_features": 2.5}}, "n_features"),
        ({"policy_kwargs": {"n_features": True}}, "n_features"),
        ({"policy_kwargs": {"bandwidth": "1"}}, "bandwidth"),
        ({"policy_kwargs": {"bandwidth": -1.0}}, "bandwidth"),
        ({"policy_kwargs": {"bandwidth": float("nan")}}, "bandwidth"),
        ({"policy": "MlpPolicy", "policy_kwargs": {"net_arch": [0]}}, "net_arch"),
        ({"policy": "MlpPolicy", "policy_kwargs": {"net_arch": [-3]}}, "net_arch"),
        ({"policy": "MlpPolicy", "policy_kwargs": {"net_arch": [2.5]}}, "net_arch"),
        ({"policy_kwargs": {"value_net_arch": [0]}}, "value_net_arch"),
    ],
)
def test_bad_arguments_are_named(kwargs: dict[str, Any], match: str) -> None:
    kwargs = dict(kwargs)
    policy = kwargs.pop("policy", "RFFPolicy")
    with pytest.raises(ValueError, match=match):
        NPG(policy, PENDULUM, **kwargs)


class ImageEnv(gym.Env):
    """A uint8 image observation, as Atari's."""

    observation_space = spaces.Box(0, 255, (16, 16, 3), np.uint8)
    action_space = spaces.Box(-1.0, 1.0, (1,), np.float32)

    def reset(self, **kwargs: Any) -> tuple[np.ndarray, dict[str, Any]]:
        return self.observation_space.sample(), {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        return self.observation_space.sample(), 0.0, False, False, {}


@pytest.mark.parametrize("policy", ["LinearPolicy", "RFFPolicy", "MlpPolicy"])
def test_image_observations_are_rejected(policy: str) -> None:
    with pytest.raises(ValueError, match="image space"):
        NPG(policy, ImageEnv())


@pytest.fixture(scope="module")
def saved_model(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("model") / "npg.zip"
    NPG("LinearPolicy", PENDULUM, n_steps=64, seed=0).save(path)
    return path


@pytest.mark.parametrize(
    "how",
    [
        {"custom_objects": {"delta": -1.0, "gamma": 5.0}},
        {"delta": -1},
        {"cg_max_steps": True},
        {"custom_objects": {"gae_lambda": float("nan")}},
    ],
)
def test_load_checks_the_hyperparameters_it_sets(saved_model: Path, how: dict[str, Any]) -> None:
    name = next(iter(how.get("custom_objects", how)))
    with pytest.raises(ValueError, match=name):
        NPG.load(saved_model, **how)
    NPG.load(saved_model, custom_objects={"delta": 0.1})  # a valid override still loads


def test_truncated_model_zip_is_named(saved_model: Path, tmp_path: Path) -> None:
    truncated = tmp_path / "truncated.zip"
    truncated.write_bytes(saved_model.read_bytes()[:1000])
    with pytest.raises(ValueError, match=r"truncated\.zip is not an intact model zip"):
        NPG.load(truncated)
    model = NPG.load(saved_model)
    with pytest.raises(ValueError, match=r"truncated\.zip"):
        model.set_parameters(str(truncated))


def test_set_parameters_refuses_non_finite_weights(saved_model: Path) -> None:
    model = NPG.load(saved_model)
    before = parameters_to_vector(model.policy.parameters()).detach().clone()
    params = model.get_parameters()
    params["policy"]["actor.log_std"] = th.full_like(params["policy"]["actor.log_std"], float("nan"))
    with pytest.raises(ValueError, match=r"actor\.log_std"):
        model.set_parameters(params)
    assert th.equal(before, parameters_to_vector(model.policy.parameters()).detach())


@pytest.mark.parametrize(
    ("name", "value", "match"),
    [
        ("actor_features.projection", float("nan"), r"non-finite values in the buffer actor_features\.projection"),
        ("actor_features.phase", float("inf"), r"non-finite values in the buffer actor_features\.phase"),
        ("actor_features.bandwidth", -2.0, r"actor_features\.bandwidth = -2\.0"),
        ("actor_features.bandwidth", float("inf"), r"actor_features\.bandwidth = inf"),
        ("actor_features.bandwidth", float("nan"), "unfitted feature map"),
        ("actor.log_std", 100.0, r"log_std outside \[-20\.0, 2\.0\]"),
        ("observation_normalizer.var", -1.0, "negative observation variance"),
        ("observation_normalizer.count", 0.0, "observation count"),
    ],
)
def test_set_parameters_refuses_weights_and_buffers_a_policy_cannot_act_with(name, value, match):
    model = NPG("RFFPolicy", PENDULUM, n_steps=64, seed=0, policy_kwargs={"n_features": 8, "bandwidth": 1.0})
    with th.no_grad():
        model.policy.actor.action_net.weight.fill_(0.5)  # trained weights
    before = {key: tensor.clone() for key, tensor in model.policy.state_dict().items()}
    params = model.get_parameters()
    params["policy"][name] = th.full_like(params["policy"][name], value)
    with pytest.raises(ValueError, match=match):
        model.set_parameters(params)
    for key, tensor in model.policy.state_dict().items():
        assert th.equal(tensor, before[key]), key  # left unchanged


def test_load_refuses_an_unknown_keyword(saved_model: Path) -> None:
    with pytest.raises(ValueError, match=r"unknown keyword argument\(s\) \['bogus'\]"):
        NPG.load(saved_model, bogus=1)
    assert NPG.load(saved_model, n_workers=1).n_workers == 1


@pytest.mark.parametrize("member", ["data", "policy.pth"])
def test_a_damaged_member_of_a_model_zip_is_named_with_its_file(saved_model: Path, tmp_path: Path, member: str) -> None:
    import zipfile

    damaged = tmp_path / "damaged.zip"
    with zipfile.ZipFile(saved_model) as source, zipfile.ZipFile(damaged, "w") as target:
        for item in source.namelist():
            content = source.read(item)
            target.writestr(item, content[: len(content) // 3] if item == member else content)
    with pytest.raises(ValueError, match=r"damaged\.zip"):
        NPG.load(damaged)


class ListObservationEnv(gym.Env):
    """Pendulum-like spaces; observations returned as Python lists (SB3's VecEnv turns them into arrays)."""

    observation_space = spaces.Box(-10.0, 10.0, (3,), np.float32)
    action_space = spaces.Box(-2.0, 2.0, (1,), np.float32)

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[list[float], dict]:
        super().reset(seed=seed)
        self.t = 0
        return [0.0, 1.0, 0.0], {}

    def step(self, action: np.ndarray) -> tuple[list[float], float, bool, bool, dict]:
        self.t += 1
        return [float(self.t % 3), 1.0, float(action[0])], -float(action[0] ** 2), self.t >= 7, False, {}


def test_an_env_returning_list_observations_trains():
    model = NPG("LinearPolicy", DummyVecEnv([ListObservationEnv]), n_steps=32, seed=0)
    model.learn(64)
    assert model.num_timesteps == 64 and model.n_episodes == 9


# -- env arguments: checked in the constructor ---------------------------------------------------------------------


@pytest.mark.parametrize(
    ("env_id", "kwargs", "match"),
    [
        ("SimpleHopperDiverse-v0", {"prone_clearance": -5.0}, "prone_clearance"),
        ("SimpleWalkerDiverse-v0", {"prone_clearance": float("nan")}, "prone_clearance"),
        ("SimpleHopperDiverse-v0", {"reset_noise_scale": float("nan")}, "reset_noise_scale"),
        ("SimpleWalkerDiverse-v0", {"reset_noise_scale": -1.0}, "reset_noise_scale"),
        ("SimpleSwimmerDiverse-v0", {"reset_noise_scale": -1.0}, "reset_noise_scale"),
        ("SimpleAntDiverse-v0", {"reset_noise_scale": float("nan")}, "reset_noise_scale"),
        ("SimpleHopperDiverse-v0", {"prone_pitch_range": (1.6, 1.3)}, "prone_pitch_range"),
        ("SimpleHopperDiverse-v0", {"healthy_z_range": (2.0, 0.5)}, "healthy_z_range"),
        ("SimpleSwimmerDiverse-v0", {"init_heading_range": (1.0, -1.0)}, "init_heading_range"),
        ("SimpleAntDiverse-v0", {"init_heading_range": (0.0, float("nan"))}, "init_heading_range"),
        ("SimpleHopperDiverse-v0", {"height_cost_weight": float("nan")}, "height_cost_weight"),
        ("SimpleWalkerDiverse-v0", {"ctrl_cost_weight": float("nan")}, "ctrl_cost_weight"),
        ("SimpleSwimmerDiverse-v0", {"heading_cost_weight": float("inf")}, "heading_cost_weight"),
        ("SimpleAntDiverse-v0", {"desired_height": float("nan")}, "desired_height"),
        ("SimpleHopperDiverse-v0", {"prone_fraction": float("nan")}, "prone_fraction"),
    ],
)
def test_env_arguments_are_checked_in_the_constructor(env_id: str, kwargs: dict[str, Any], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        simplepol_envs.make(env_id, **kwargs)


# -- the runner's and play's command lines: every number checked, --only that matches nothing fails -----------------


@pytest.mark.parametrize(
    ("args", "match"),
    [
        (["--budget", "nan"], "--budget"),
        (["--budget", "inf"], "--budget"),
        (["--budget", "0"], "--budget"),
        (["--eval-episodes", "0"], "--eval-episodes"),
        (["--seeds", "-1"], "--seeds"),
        (["--robustness-episodes", "0"], "--robustness-episodes"),
        (["--workers", "0"], "--workers"),
    ],
)
def test_runner_numbers_are_checked(args: list[str], match: str, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    with pytest.raises(SystemExit) as stopped:
        main(["run", "table1", *args, "--out", str(tmp_path)])
    assert stopped.value.code == 2 and match in capsys.readouterr().err
    assert not any(tmp_path.iterdir())  # nothing started


def test_only_matching_nothing_fails(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    for command in ("run", "list"):
        assert main([command, "table1", "--only", "linear__Hopper-v5__*", "linaer*", "--out", str(tmp_path)]) == 2
        assert "'linaer*' match no run of table1" in capsys.readouterr().err
    assert not any(tmp_path.iterdir())


def test_report_of_a_missing_folder_fails(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    assert main(["report", "table1", "--out", str(tmp_path / "nowhere")]) == 2
    assert "No runs folder" in capsys.readouterr().err and not (tmp_path / "nowhere").exists()
    (tmp_path / "empty" / "table1").mkdir(parents=True)
    assert main(["report", "table1", "--out", str(tmp_path / "empty")]) == 2
    assert "No finished runs" in capsys.readouterr().err


def test_play_numbers_are_checked(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    model, video = tmp_path / "swimmer.zip", str(tmp_path / "play.mp4")
    NPG("LinearPolicy", "SimpleSwimmerPeaked-v0", n_steps=64, seed=0).save(model)
    base = ["--model", str(model), "--algo", "sb3_npg:NPG", "--env", "SimpleSwimmerPeaked-v0", "--out", str(tmp_path)]
    for extra, message in (
        (("--fps", "0"), "--fps: must be a finite number > 0"),
        (("--max-episode-steps", "0"), "--max-episode-steps: must be an integer >= 1"),
        (("--push", "nan@1"), "magnitude must be finite"),
    ):
        with pytest.raises(SystemExit) as stopped:
            play.main([*base, *extra])
        assert stopped.value.code == 2 and message in capsys.readouterr().err
    truncated = tmp_path / "truncated.zip"
    truncated.write_bytes(model.read_bytes()[:1000])
    with pytest.raises(ValueError, match="not an intact SB3 model zip"):
        play.main([*base[:1], str(truncated), *base[2:]])
    # 10 steps of 0.04 s end before the default turn at 2 s: said, not recorded.
    with pytest.raises(ValueError, match=r"--max-episode-steps 10 ends an episode after 0.4 s, before the turn at 2 s"):
        play.main([*base, "--max-episode-steps", "10"])
    assert not Path(video).exists()


# -- the experiment runner: a lock, signals that stop the trainings, damaged runs kept -------------------------------


@pytest.mark.slow
def test_second_runner_is_refused_and_sigterm_stops_the_training(tmp_path: Path) -> None:
    out, hold = tmp_path / "results", tmp_path / "hold"
    args = ["run", *TABLE1_ARGS, "--workers", "1", "--out", str(out)]
    first = start_runner(*args, env=hold_env(hold))
    try:
        training = wait_for_held_training(hold, first)
        second = cli(*args)  # while the first one trains
        assert second.returncode == 2 and "Another runner is using" in second.stderr, second.stdout + second.stderr
        assert "to run" not in second.stdout  # refused before looking at any run
        first.send_signal(signal.SIGTERM)
        output, _ = first.communicate(timeout=120)
    finally:
        if first.poll() is None:
            first.kill()
    assert first.returncode == 128 + signal.SIGTERM and "stopped by SIGTERM" in output, output
    assert not is_alive(training)  # no orphan left writing into the run folder
    assert not any(out.glob(f"table1/*/{MARKER_FILE}"))
    # The lock went with the runner: the next one may take it (lock_runs raises RunnerBusy while another holds it).
    with lock_runs(out / "table1"):
        pass


def _copy_run(table1_out: Path, out: Path, run_id: str) -> Path:
    shutil.copytree(table1_out / "table1" / run_id, out / "table1" / run_id)
    return out / "table1" / run_id


@pytest.mark.slow
def test_damaged_marker_keeps_the_finished_run(table1_out: Path, tmp_path: Path) -> None:
    out = tmp_path / "results"
    run_dir = _copy_run(table1_out, out, TABLE1_RUNS[0])
    marker = run_dir / MARKER_FILE
    damaged = marker.read_text()[:50]
    marker.write_text(damaged)
    (spec,) = build_grid("table1", budget=1e-4, only=TABLE1_RUNS[:1], extra_params={"n_steps": "1000"}, seeds=1)
    model = model_path(run_dir, spec).read_bytes()
    args = ["run", *TABLE1_ARGS[:-1], "--workers", "1", "--out", str(out)]  # the damaged run only

    refused = cli(*args)
    assert refused.returncode == 2 and "damaged" in refused.stderr and str(run_dir) in refused.stderr
    assert model_path(run_dir, spec).read_bytes() == model and marker.read_text() == damaged

    # Asked to redo it: the damaged folder is moved aside whole, then the run starts again (stopped here).
    hold = tmp_path / "hold"
    runner = start_runner(*args, "--redo-damaged", env=hold_env(hold))
    wait_for_held_training(hold, runner)
    runner.send_signal(signal.SIGINT)
    output, _ = runner.communicate(timeout=120)
    assert runner.returncode == 130 and "moved the damaged run" in output, output
    (moved,) = (out / "table1" / "damaged").iterdir()
    assert model_path(moved, spec).read_bytes() == model and (moved / MARKER_FILE).read_text() == damaged
    assert run_state(spec, out) == "incomplete"


@pytest.mark.slow
def test_report_leaves_out_a_marker_with_unexpected_content(table1_out: Path, tmp_path: Path) -> None:
    out = tmp_path / "results"
    for run_id in TABLE1_RUNS:
        _copy_run(table1_out, out, run_id)
    (out / "table1" / TABLE1_RUNS[1] / MARKER_FILE).write_text(json.dumps({"spec": {"seed": 0}}))
    with pytest.warns(UserWarning, match=f"{TABLE1_RUNS[1]}/{MARKER_FILE} is damaged"):
        assert main(["report", "table1", "--out", str(out)]) == 0
    assert set(pd.read_csv(out / "report" / "table1.csv")["variant"]) == {"linear"}


# -- what an env returns that its spaces do not hold: the env is named -------------------------------------------


class MisfitEnv(gym.Env):
    """Pendulum-like spaces; its observations may have another shape, its reward may not be a number."""

    observation_space = spaces.Box(-1.0, 1.0, (3,), np.float32)
    action_space = spaces.Box(-1.0, 1.0, (1,), np.float32)

    def __init__(self, reset_shape: tuple[int, ...] = (3,), step_shape: tuple[int, ...] = (3,), reward: Any = 0.0):
        self.reset_shape, self.step_shape, self.reward = reset_shape, step_shape, reward

    def reset(self, **kwargs: Any) -> tuple[np.ndarray, dict[str, Any]]:
        return np.zeros(self.reset_shape, np.float32), {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, Any, bool, bool, dict[str, Any]]:
        return np.zeros(self.step_shape, np.float32), self.reward, False, False, {}


@pytest.mark.parametrize(
    ("env", "call"), [(MisfitEnv(step_shape=(4,)), "step"), (MisfitEnv(reset_shape=(5,)), "reset")]
)
def test_an_observation_of_another_shape_than_the_space_is_blamed_on_the_env(env: MisfitEnv, call: str) -> None:
    shape = env.step_shape if call == "step" else env.reset_shape
    with pytest.raises(
        ValueError,
        match=rf"NPG: the env MisfitEnv returned, from {call}\(\), an observation whose shape is not its "
        rf"observation_space's \(3,\) .*from shape \({shape[0]},\) into shape \(3,\)",
    ):
        NPG("LinearPolicy", env, n_steps=8).learn(8)


@pytest.mark.parametrize("reward", [None, "1.0x"])
def test_a_reward_that_is_not_a_number_is_blamed_on_the_env(reward: Any) -> None:
    with pytest.raises(
        ValueError, match=r"NPG: the env MisfitEnv returned, from step\(\), a reward that is not a number"
    ):
        NPG("LinearPolicy", MisfitEnv(reward=reward), n_steps=8).learn(8)


def test_a_reward_scale_that_overflows_float32_statistics_drops_the_batch_naming_the_scale() -> None:
    class HugeReward(gym.Wrapper):
        def step(self, action: np.ndarray) -> tuple[Any, float, bool, bool, dict[str, Any]]:
            observation, _, terminated, truncated, info = self.env.step(action)
            return observation, 1e30, terminated, truncated, info

    model = NPG("LinearPolicy", HugeReward(gym.make(PENDULUM)), n_steps=256, seed=0)
    before = parameters_to_vector(model.policy.parameters()).clone()
    with pytest.warns(
        RuntimeWarning, match=r"dropped a batch with rewards \(\|x\| up to 1e\+30\), returns .* too large"
    ):
        model.learn(512)
    assert model.non_finite.dropped_batches == 2
    assert th.equal(parameters_to_vector(model.policy.parameters()), before)
