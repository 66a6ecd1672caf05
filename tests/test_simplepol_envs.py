"""Registration, API checks and rendering of every simplepol_envs task."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import pickle
import re

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import simplepol_envs

EXPECTED_IDS = {
    "SimpleSwimmerDiverse-v0",
    "SimpleSwimmerPeaked-v0",
    "SimpleHopperDiverse-v0",
    "SimpleHopperPeaked-v0",
    "SimpleHopperTerminate-v0",
    "SimpleWalkerDiverse-v0",
    "SimpleWalkerPeaked-v0",
    "SimpleWalkerTerminate-v0",
    "SimpleAntDiverse-v0",
    "SimpleAntPeaked-v0",
    "SimpleAntTerminate-v0",
}


def test_registered_ids():
    assert set(simplepol_envs.ENV_IDS) == EXPECTED_IDS
    for env_id in EXPECTED_IDS:
        assert env_id in gym.registry
        assert gym.spec(env_id).max_episode_steps == 1000


# MuJoCo's observations are unbounded by design; the checker warns of every infinite bound.
@pytest.mark.filterwarnings("ignore:.*A Box observation space (minimum|maximum) value is -?infinity")
@pytest.mark.parametrize("env_id", sorted(EXPECTED_IDS))
def test_check_env(env_id):
    env = gym.make(env_id)
    # The render check opens a "human" window, impossible headless; rendering is tested below.
    gym_check_env(env.unwrapped, skip_render_check=True)
    sb3_check_env(env.unwrapped, warn=False)
    env.close()


@pytest.mark.parametrize("env_id", sorted(i for i in EXPECTED_IDS if not i.endswith("Terminate-v0")))
def test_no_termination_for_1000_random_steps(env_id):
    env = gym.make(env_id)
    env.reset(seed=0)
    env.action_space.seed(0)
    for step in range(1000):
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        assert not terminated
        assert truncated == (step == 999)


def test_make_with_module_prefix_and_time_limit():
    env = gym.make("simplepol_envs:SimpleHopperDiverse-v0")
    assert isinstance(env.unwrapped, simplepol_envs.SimpleHopperEnv)
    env.reset(seed=0)
    steps, truncated = 0, False
    while not truncated:
        _, _, terminated, truncated, _ = env.step(np.zeros(3))
        assert not terminated
        steps += 1
    assert steps == 1000


def test_configurations_share_spaces_and_physics():
    for task in simplepol_envs.TASKS:
        envs = [gym.make(simplepol_envs.env_id(task, config)).unwrapped for config in simplepol_envs.TASKS[task][1]]
        first = envs[0]
        for env in envs[1:]:
            assert env.observation_space == first.observation_space
            assert env.action_space == first.action_space
            np.testing.assert_array_equal(env.model.actuator_gear, first.model.actuator_gear)
            np.testing.assert_array_equal(env.model.body_mass, first.model.body_mass)


def test_env_id_and_unknown_names():
    assert simplepol_envs.env_id("hopper", "peaked") == "SimpleHopperPeaked-v0"
    assert simplepol_envs.env_id("Walker") == "SimpleWalkerDiverse-v0"
    with pytest.raises(ValueError, match="Unknown task 'Cheetah'"):
        simplepol_envs.env_id("Cheetah")
    with pytest.raises(ValueError, match="no configuration 'terminate'"):
        simplepol_envs.env_id("swimmer", "terminate")
    with pytest.raises(ValueError, match="Unknown environment 'SimpleCheetahDiverse-v0'"):
        simplepol_envs.make("SimpleCheetahDiverse-v0")


def test_split_env_id_inverts_env_id():
    for env_id in simplepol_envs.ENV_IDS:
        assert simplepol_envs.env_id(*simplepol_envs.split_env_id(env_id)) == env_id
    assert simplepol_envs.split_env_id("SimpleHopperPeaked-v0") == ("Hopper", "Peaked")
    for name in ("Hopper-v5", "SimpleSwimmerTerminate-v0", "SimpleHopperpeaked-v0"):
        with pytest.raises(ValueError, match=f"'{name}' is not a simplepol_envs id: expected one of"):
            simplepol_envs.split_env_id(name)


def test_physics_changes_against_stock():
    pairs = {
        "SimpleHopperDiverse-v0": ("Hopper-v5", {"gear": 100.0}),
        "SimpleWalkerDiverse-v0": ("Walker2d-v5", {"gear": 60.0, "torso": 5.0}),
        "SimpleAntDiverse-v0": ("Ant-v5", {"gear": 50.0, "torso": 1.0}),
        "SimpleSwimmerDiverse-v0": ("Swimmer-v5", {"gear": 150.0}),
    }
    for simple_id, (stock_id, changes) in pairs.items():
        simple, stock = gym.make(simple_id).unwrapped.model, gym.make(stock_id).unwrapped.model
        np.testing.assert_allclose(simple.actuator_gear[:, 0], changes["gear"])
        torso = simple.body("torso").id
        expected_mass = stock.body_mass.copy()
        expected_mass[torso] = changes.get("torso", stock.body_mass[torso])
        np.testing.assert_allclose(simple.body_mass, expected_mass, rtol=1e-6)
        # Geometry (and so the observation layout) is unchanged.
        assert (simple.nq, simple.nv, simple.nu) == (stock.nq, stock.nv, stock.nu)
        np.testing.assert_allclose(simple.geom_size, stock.geom_size)


def test_stock_xml_file_option():
    env = gym.make("SimpleHopperDiverse-v0", xml_file="hopper.xml").unwrapped
    np.testing.assert_allclose(env.model.actuator_gear[:, 0], 200.0)


def test_pickle_keeps_arguments():
    env = gym.make("SimpleHopperPeaked-v0", desired_height=1.1).unwrapped
    clone = pickle.loads(pickle.dumps(env))
    assert clone._desired_height == 1.1
    assert clone._prone_fraction == 0.0
    np.testing.assert_allclose(clone.model.actuator_gear[:, 0], 100.0)


def test_bad_prone_fraction():
    with pytest.raises(ValueError, match="prone_fraction"):
        gym.make("SimpleWalkerDiverse-v0", prone_fraction=1.5)


@pytest.mark.parametrize("env_id", ["SimpleSwimmerDiverse-v0", "SimpleHopperDiverse-v0", "SimpleAntDiverse-v0"])
def test_render_rgb_array(env_id):
    env = gym.make(env_id, render_mode="rgb_array", width=64, height=48)
    env.reset(seed=0)
    env.step(env.action_space.sample())
    frame = env.render()
    assert frame.shape == (48, 64, 3)
    assert frame.std() > 0  # not a blank image
    env.close()


TASK_IDS = ["SimpleSwimmerDiverse-v0", "SimpleHopperDiverse-v0", "SimpleWalkerDiverse-v0", "SimpleAntDiverse-v0"]


@pytest.mark.parametrize("env_id", TASK_IDS)
@pytest.mark.parametrize("frame_skip", [-1, 0, 2.5, True, "4"])
def test_bad_frame_skip_fails_in_make_naming_it(env_id, frame_skip):
    with pytest.raises(ValueError, match=rf"frame_skip must be an integer >= 1, got {re.escape(repr(frame_skip))}"):
        gym.make(env_id, frame_skip=frame_skip)


@pytest.mark.parametrize("env_id", TASK_IDS)
def test_frame_skip_sets_the_step_length(env_id):
    env = gym.make(env_id, frame_skip=np.int64(2)).unwrapped
    assert env.dt == pytest.approx(2 * env.model.opt.timestep)


@pytest.mark.parametrize("env_id", [i for i in TASK_IDS if "Swimmer" not in i])
@pytest.mark.parametrize("value", ["yes", 1, None])
def test_non_bool_terminate_when_unhealthy_fails_in_make_naming_it(env_id, value):
    with pytest.raises(ValueError, match=rf"terminate_when_unhealthy must be True or False, got {value!r}"):
        gym.make(env_id, terminate_when_unhealthy=value)
    assert gym.make(env_id, terminate_when_unhealthy=np.bool_(True)).unwrapped._terminate_when_unhealthy


@pytest.mark.parametrize("env_id", TASK_IDS)
def test_non_bool_observation_switch_fails_in_make_naming_it(env_id):
    with pytest.raises(ValueError, match="exclude_current_positions_from_observation must be True or False, got 'no'"):
        gym.make(env_id, exclude_current_positions_from_observation="no")


@pytest.mark.parametrize("env_id", [i for i in TASK_IDS if "Swimmer" not in i])
def test_non_finite_healthy_reward_fails_in_make_naming_it(env_id):
    with pytest.raises(ValueError, match="healthy_reward must be a finite number, got nan"):
        gym.make(env_id, healthy_reward=float("nan"))


def test_mujoco_warnings_leave_no_log_file_in_the_working_directory(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    env = gym.make("SimpleHopperPeaked-v0").unwrapped
    env.reset(seed=0)
    env.step(np.full(3, np.nan, dtype=np.float32))
    assert env.data.warning[mujoco.mjtWarning.mjWARN_BADCTRL].number > 0  # MuJoCo did warn (on stderr)
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()
