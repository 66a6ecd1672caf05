"""Push and turn perturbations on the simplepol_envs tasks and on the stock v5 envs."""

import re

import gymnasium as gym
import mujoco
import numpy as np
import pytest

import simplepol_envs  # noqa: F401  (registers the ids)
from simplepol_envs._utils import heading, wrap_angle
from simplepol_envs.perturbations import PushPerturbation, TurnPerturbation, can_turn, turn


def _torso_velocity(env):
    sim = env.unwrapped
    return sim.data.qvel[0]  # rootx slide of Hopper/Walker


def _run(env, n_steps, seed=0):
    env.reset(seed=seed)
    action = np.zeros(env.action_space.shape, dtype=np.float32)
    times, velocities, forces = [], [], []
    for _ in range(n_steps):
        times.append(env.unwrapped.data.time)
        _, _, _, _, info = env.step(action)
        velocities.append(_torso_velocity(env))
        forces.append(info.get("push_force", 0.0))
    return np.array(times), np.array(velocities), np.array(forces)


@pytest.mark.parametrize("force", [80.0, -80.0])
@pytest.mark.parametrize("env_id", ["SimpleHopperPeaked-v0", "Hopper-v5", "SimpleWalkerPeaked-v0"])
def test_push_changes_velocity_only_during_its_window(env_id, force):
    start, duration = 0.4, 0.5
    n_steps = 150  # 1.2 s with dt = 0.008
    times, reference, _ = _run(gym.make(env_id), n_steps)
    pushed_env = PushPerturbation(gym.make(env_id), force, start_time=start, duration=duration)
    _, pushed, forces = _run(pushed_env, n_steps)
    dt = pushed_env.unwrapped.dt
    before = times + dt <= start + 1e-9
    inside = (times >= start - 1e-9) & (times + dt <= start + duration + 1e-9)
    after = times >= start + duration - 1e-9

    # The force acts exactly in the window, with the exact impulse.
    assert np.all(forces[before] == 0) and np.all(forces[after] == 0)
    np.testing.assert_allclose(forces[inside], force)
    assert np.sum(forces) * dt == pytest.approx(force * duration)
    # Nothing changes before the push; during it the torso gains speed in the pushed direction, step
    # after step at first (later, contacts with the ground take some back).
    np.testing.assert_array_equal(pushed[before], reference[before])
    gain = np.sign(force) * (pushed - reference)
    assert np.all(np.diff(gain[inside][:20]) > 0)
    assert gain[inside][0] > 0 and gain[inside].max() > 1.0
    # After it no force is left on the body.
    assert not np.any(pushed_env.unwrapped.data.xfrc_applied)


def test_partial_step_overlap_keeps_the_impulse():
    env = PushPerturbation(gym.make("SimpleAntPeaked-v0"), 10.0, start_time=0.12, duration=0.33)
    _, _, forces = _run(env, 20)
    assert np.sum(forces) * env.unwrapped.dt == pytest.approx(10.0 * 0.33)
    assert 0 < forces[2] < 10.0  # the step [0.10, 0.15) is covered for 0.03 s only


def test_negative_push_slows_down_and_follows_desired_direction():
    env = PushPerturbation(gym.make("SimpleSwimmerPeaked-v0", desired_heading=np.pi / 2), -50.0, start_time=0.0)
    np.testing.assert_allclose(env.direction, [0.0, 1.0, 0.0], atol=1e-12)
    env.reset(seed=0)
    env.step(np.zeros(2, dtype=np.float32))
    torso = env.unwrapped.model.body("torso").id
    np.testing.assert_allclose(env.unwrapped.data.xfrc_applied[torso, :3], [0.0, -50.0, 0.0], atol=1e-9)


def test_stacked_pushes_add_up_and_reset_clears_them():
    env = gym.make("SimpleHopperPeaked-v0")
    env = PushPerturbation(PushPerturbation(env, 30.0, start_time=0.0), 20.0, start_time=0.0)
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.zeros(3, dtype=np.float32))
    assert info["push_force"] == pytest.approx(50.0)
    torso = env.unwrapped.model.body("torso").id
    assert env.unwrapped.data.xfrc_applied[torso, 0] == pytest.approx(50.0)
    env.reset(seed=0)
    assert not np.any(env.unwrapped.data.xfrc_applied)


def test_push_bad_arguments():
    env = gym.make("SimpleHopperPeaked-v0")
    with pytest.raises(ValueError, match="duration must be non-negative"):
        PushPerturbation(env, 10.0, duration=-0.5)
    with pytest.raises(ValueError, match="start time must be non-negative"):
        PushPerturbation(env, 10.0, start_time=-1.0)
    with pytest.raises(ValueError, match="direction"):
        PushPerturbation(env, 10.0, direction=(0.0, 0.0))
    with pytest.raises(ValueError, match="no body named 'head'"):
        PushPerturbation(env, 10.0, body_name="head")


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"duration": float("nan")}, "duration must be non-negative and finite (s), got duration=nan"),
        ({"duration": float("inf")}, "duration must be non-negative and finite (s), got duration=inf"),
        ({"start_time": float("nan")}, "start time must be non-negative and finite (s), got start_time=nan"),
        ({"start_time": "1"}, "start time must be non-negative and finite (s), got start_time='1'"),
        ({"direction": (float("nan"), 0.0, 0.0)}, "got direction=(nan, 0.0, 0.0)"),
        ({"direction": (1.0, float("inf"))}, "got direction=(1.0, inf)"),
        ({"direction": "x"}, "got direction='x'"),
        ({"magnitude": float("nan")}, "magnitude must be finite (N), got magnitude=nan"),
    ],
)
def test_push_non_finite_arguments_fail_naming_them(kwargs, message):
    with pytest.raises(ValueError, match=re.escape(message)):
        PushPerturbation(gym.make("SimpleHopperPeaked-v0"), **{"magnitude": 10.0, **kwargs})


@pytest.mark.parametrize("env_id", ["SimpleSwimmerPeaked-v0", "Swimmer-v5", "SimpleAntPeaked-v0", "Ant-v5"])
@pytest.mark.parametrize("angle", [-np.pi / 2, -0.7, 0.3, np.pi / 2])
def test_turn_changes_heading_by_the_angle(env_id, angle):
    env = gym.make(env_id)
    sim = env.unwrapped
    env.reset(seed=0)
    for _ in range(3):
        env.step(env.action_space.sample())
    mujoco.mj_kinematics(sim.model, sim.data)  # orientations of the current qpos
    before = heading(sim.model, sim.data)
    velocity = sim.data.qvel[:2].copy()
    turn(env, angle)
    assert wrap_angle(heading(sim.model, sim.data) - before) == pytest.approx(angle, abs=1e-9)
    # The velocity turns with the body.
    c, s = np.cos(angle), np.sin(angle)
    np.testing.assert_allclose(
        sim.data.qvel[:2], [c * velocity[0] - s * velocity[1], s * velocity[0] + c * velocity[1]]
    )


@pytest.mark.parametrize("env_id", ["SimpleSwimmerPeaked-v0", "SimpleAntPeaked-v0"])
def test_turn_wrapper_rotates_the_trajectory(env_id):
    angle, when = 1.2, 0.4
    reference, turned = gym.make(env_id), TurnPerturbation(gym.make(env_id), angle, time=when)
    reference.reset(seed=0)
    turned.reset(seed=0)
    action = np.full(reference.action_space.shape, 0.3, dtype=np.float32)
    flags = []
    for _ in range(20):
        time = turned.unwrapped.data.time
        reference.step(action)
        _, _, _, _, info = turned.step(action)
        flags.append(info["turned"])
        for env in (reference, turned):
            mujoco.mj_kinematics(env.unwrapped.model, env.unwrapped.data)
        difference = wrap_angle(
            heading(turned.unwrapped.model, turned.unwrapped.data)
            - heading(reference.unwrapped.model, reference.unwrapped.data)
        )
        # Flat ground and isotropic fluid: the turned run is the reference run rotated by the angle.
        assert difference == pytest.approx(angle if time >= when - 1e-9 else 0.0, abs=1e-6)
    assert sum(flags) == 1


def test_turn_bad_arguments():
    swimmer = gym.make("SimpleSwimmerPeaked-v0")
    with pytest.raises(ValueError, match=r"angle must be in \[-pi/2, pi/2\]"):
        TurnPerturbation(swimmer, 2.0)
    with pytest.raises(ValueError, match=r"= \[-1.570796, 1.570796\], got 1.5709"):
        TurnPerturbation(swimmer, 1.5709)
    assert TurnPerturbation(swimmer, 1.5708).angle == np.pi / 2  # pi/2 to 4 decimals is a quarter turn
    assert TurnPerturbation(swimmer, -1.5708).angle == -np.pi / 2
    with pytest.raises(ValueError, match="time must be non-negative"):
        TurnPerturbation(swimmer, 0.5, time=-1.0)
    for time in (float("nan"), float("inf"), None):
        message = f"Turn time must be non-negative and finite (s), got time={time}"
        with pytest.raises(ValueError, match=re.escape(message)):
            TurnPerturbation(swimmer, 0.5, time=time)
    hopper = gym.make("SimpleHopperPeaked-v0")
    assert can_turn(swimmer) and not can_turn(hopper)
    with pytest.raises(ValueError, match="cannot turn"):
        TurnPerturbation(hopper, 0.5)
