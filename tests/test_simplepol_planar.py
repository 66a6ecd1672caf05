"""
SimpleHopper and SimpleWalker, the planar get-up tasks (``simplepol_envs/_planar.py``): Table 3 reward
from the simulator state, termination rules, prone starts. The no-termination check of the ``Diverse``
and ``Peaked`` configurations is in test_simplepol_envs.py, with the other tasks'.
"""

import gymnasium as gym
import mujoco
import numpy as np
import pytest

import simplepol_envs  # noqa: F401  (registers the ids)
from simplepol_envs._utils import lowest_point

# task id prefix -> (stock gymnasium id, reset seed of the reward test)
TASKS = {"SimpleHopper": ("Hopper-v5", 1), "SimpleWalker": ("Walker2d-v5", 2)}
over_tasks = pytest.mark.parametrize("task", list(TASKS))


@over_tasks
def test_reward_matches_table_3(task):
    env = gym.make(f"{task}Diverse-v0")
    sim = env.unwrapped
    env.reset(seed=TASKS[task][1])
    rng = np.random.default_rng(0)
    for _ in range(200):
        action = rng.uniform(-1, 1, size=env.action_space.shape).astype(np.float32)
        mujoco.mj_kinematics(sim.model, sim.data)  # body positions of the current qpos
        x_before = sim.data.body("torso").xpos[0]
        _, reward, _, _, info = env.step(action)
        mujoco.mj_kinematics(sim.model, sim.data)
        torso = sim.data.body("torso").xpos
        v_x = (torso[0] - x_before) / sim.dt
        expected = v_x - 3.0 * (torso[2] - 1.25) ** 2 - 0.1 * np.sum(np.square(action))
        assert reward == pytest.approx(expected, rel=1e-9, abs=1e-9)
        assert info["reward_forward"] + info["reward_height"] + info["reward_ctrl"] == pytest.approx(reward)
        assert info["reward_survive"] == 0.0
        assert info["x_position"] == pytest.approx(torso[0])
        assert info["y_position"] == 0.0


@over_tasks
def test_terminate_configuration_terminates(task):
    env = gym.make(f"{task}Terminate-v0")
    env.action_space.seed(0)
    for episode in range(3):
        env.reset(seed=episode)
        length, terminated, truncated = 0, False, False
        while not (terminated or truncated):
            _, _, terminated, truncated, _ = env.step(env.action_space.sample())
            length += 1
        assert terminated and length < 1000
        assert not env.unwrapped.is_healthy


def _survival_bonus_per_step(env_id, seed):
    """Random-action episode: (reward_survive, healthy after the step, reward minus the Table 3 terms)."""
    env = gym.make(env_id)
    env.reset(seed=seed)
    env.action_space.seed(seed)
    rows, done = [], False
    while not done and len(rows) < 300:
        _, reward, terminated, truncated, info = env.step(env.action_space.sample())
        table_3 = info["reward_forward"] + info["reward_height"] + info["reward_ctrl"]
        rows.append((info["reward_survive"], env.unwrapped.is_healthy, reward - table_3))
        done = terminated or truncated
    return np.array(rows, dtype=np.float64)


@over_tasks
def test_terminate_configuration_pays_the_survival_bonus(task):
    # Gymnasium's Hopper-v5 / Walker2d-v5 bonus: 1 per healthy step, so ending the episode is no shortcut.
    assert gym.spec(f"{task}Terminate-v0").kwargs["healthy_reward"] == 1.0
    rows = _survival_bonus_per_step(f"{task}Terminate-v0", seed=0)
    survive, healthy, extra = rows.T
    np.testing.assert_array_equal(survive, healthy)  # 1.0 while healthy, 0.0 on the step that ends it
    np.testing.assert_allclose(extra, survive, atol=1e-9)
    assert survive[:-1].all() and survive[-1] == 0.0 and len(survive) < 300


@over_tasks
@pytest.mark.parametrize("configuration", ["Diverse", "Peaked"])
def test_diverse_and_peaked_pay_no_survival_bonus(task, configuration):
    # Episodes from several seeds, so that Diverse has standing starts too.
    rows = np.concatenate([_survival_bonus_per_step(f"{task}{configuration}-v0", seed) for seed in range(4)])
    survive, healthy, extra = rows.T
    assert healthy.any()  # there were healthy steps that the Terminate configuration would pay
    np.testing.assert_array_equal(survive, 0.0)
    np.testing.assert_allclose(extra, 0.0, atol=1e-9)


def _starts(env_id, n):
    env = gym.make(env_id).unwrapped
    poses, lowest = [], []
    for seed in range(n):
        env.reset(seed=seed)
        poses.append(env.data.qpos.copy())
        lowest.append(lowest_point(env.model, env.data))
    return np.array(poses), np.array(lowest)


@over_tasks
def test_diverse_starts_include_a_share_lying_on_the_ground(task):
    qpos, lowest = _starts(f"{task}Diverse-v0", 300)
    prone = (np.abs(qpos[:, 2]) > 1.0) & (qpos[:, 1] < 0.9)
    standing = (np.abs(qpos[:, 2]) < 0.01) & (np.abs(qpos[:, 1] - 1.25) < 0.01)
    assert np.all(prone | standing)
    assert 0.4 < prone.mean() < 0.6  # prone_fraction = 0.5
    # Both ways round, resting just above the floor.
    assert (qpos[prone, 2] > 0).mean() == pytest.approx(0.5, abs=0.15)
    np.testing.assert_allclose(lowest[prone], 0.01, atol=1e-9)
    assert np.all(np.abs(qpos[prone, 2]) >= 1.3) and np.all(np.abs(qpos[prone, 2]) <= 1.6)


@over_tasks
def test_peaked_starts_are_narrow(task):
    qpos, _ = _starts(f"{task}Peaked-v0", 100)
    stock = gym.make(TASKS[task][0]).unwrapped.init_qpos
    assert np.max(np.abs(qpos - stock)) <= 5e-3 + 1e-12


def test_hopper_lying_start_stays_down_without_actions():
    env = gym.make("SimpleHopperDiverse-v0", prone_fraction=1.0)
    env.reset(seed=3)
    for _ in range(100):
        _, reward, *_ = env.step(np.zeros(3))
    assert env.unwrapped.data.qpos[1] < 0.5
    assert reward < -2.0  # the height term: get up to stop paying
