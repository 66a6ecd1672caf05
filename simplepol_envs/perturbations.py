"""
Perturbations used to test robustness (paper Section 4, Figure 5), as gymnasium wrappers that work
on the simplepol_envs tasks and on the stock MuJoCo v5 envs.

- :class:`PushPerturbation`: an external force on the torso along the axis of movement, for a
  duration of simulated time (0.5 s in Figure 5), through ``data.xfrc_applied``.
- :class:`TurnPerturbation`: the body's heading changed by an angle in [-pi/2, pi/2] at a chosen
  time (Swimmer, Ant), by rotating the root about the vertical.

Several wrappers can be stacked to script a sequence of perturbations.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np

from simplepol_envs._utils import forward_direction, is_number, quat_yaw_rotation, torso_id, yaw_matrix

# Tolerance on simulated time, which MuJoCo accumulates in floating point.
_TIME_EPS = 1e-9
#: How far outside [-pi/2, pi/2] a turn angle may be and still mean +-pi/2: so that 1.5708, pi/2 to 4 decimals,
#: is a quarter turn and not an error.
_ANGLE_ROUNDING = 1e-4


def checked_turn_angle(angle: float) -> float:
    """
    :param angle: a heading change in radians
    :return: ``angle``, or +-pi/2 where it is within 1e-4 of it (pi/2 written to 4 decimals)
    :raises ValueError: if the angle is not finite or is outside [-pi/2, pi/2]
    """
    half_turn = np.pi / 2
    if not (is_number(angle) and np.isfinite(angle) and abs(angle) <= half_turn + _ANGLE_ROUNDING):
        raise ValueError(f"Turn angle must be in [-pi/2, pi/2] = [-{half_turn:.6f}, {half_turn:.6f}], got {angle}")
    return float(np.clip(angle, -half_turn, half_turn))


class PushPerturbation(gym.Wrapper):
    """
    Push the torso with a constant external force during ``[start_time, start_time + duration)`` of
    simulated time (``data.time``, which ``reset`` sets to 0).

    The force is set before each env step for the whole step; a step that only partly overlaps the
    window gets the force scaled by the overlapping fraction, so the impulse is exactly
    ``magnitude * duration`` whatever the step length. ``info["push_force"]`` is the force (N) applied
    during the step (summed over stacked push wrappers).

    :param env: a gymnasium MuJoCo env
    :param magnitude: force in newtons; its sign picks forwards (+) or backwards (-)
    :param start_time: when the push starts (s of simulated time since reset)
    :param duration: how long it lasts (s)
    :param direction: world direction of the force, 2 or 3 components; ``None`` is the task's axis of
        movement (its ``desired_direction``, else +x)
    :param body_name: the body pushed; ``None`` is the torso
    """

    def __init__(
        self,
        env: gym.Env,
        magnitude: float,
        start_time: float = 1.0,
        duration: float = 0.5,
        direction: Sequence[float] | None = None,
        body_name: str | None = None,
    ):
        super().__init__(env)
        if not (is_number(duration) and np.isfinite(duration) and duration >= 0):
            raise ValueError(f"Push duration must be non-negative and finite (s), got duration={duration!r}")
        if not (is_number(start_time) and np.isfinite(start_time) and start_time >= 0):
            raise ValueError(f"Push start time must be non-negative and finite (s), got start_time={start_time!r}")
        if not (is_number(magnitude) and np.isfinite(magnitude)):
            raise ValueError(f"Push magnitude must be finite (N), got magnitude={magnitude!r}")
        vector = np.zeros(3)
        try:
            given = forward_direction(env) if direction is None else np.asarray(direction, dtype=np.float64)
        except (TypeError, ValueError):
            given = np.zeros(0)
        if given.shape not in ((2,), (3,)) or not np.isfinite(given).all() or np.linalg.norm(given) == 0:
            raise ValueError(f"Push direction must be a finite, non-zero 2- or 3-vector, got direction={direction!r}")
        vector[: given.size] = given / np.linalg.norm(given)
        self.magnitude = float(magnitude)
        self.start_time = float(start_time)
        self.duration = float(duration)
        self.direction = vector
        self.body_id = torso_id(env.unwrapped.model, body_name)
        self._applied = np.zeros(3)

    def window_fraction(self, time: float, dt: float) -> float:
        """
        Fraction of the step ``[time, time + dt)`` that lies inside the push window.

        :param time: simulated time at the start of the step
        :param dt: step length
        :return: a number in [0, 1]
        """
        overlap = min(time + dt, self.start_time + self.duration) - max(time, self.start_time)
        return float(np.clip(overlap / dt, 0.0, 1.0)) if overlap > _TIME_EPS else 0.0

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        obs, info = self.env.reset(**kwargs)
        self._applied = np.zeros(3)  # mj_resetData cleared xfrc_applied
        info["push_force"] = info.get("push_force", 0.0)
        return obs, info

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        env = self.env.unwrapped
        force = self.magnitude * self.window_fraction(env.data.time, env.dt)
        wanted = force * self.direction
        # Add our change only, so that stacked pushes and viewer perturbations add up.
        env.data.xfrc_applied[self.body_id, :3] += wanted - self._applied
        self._applied = wanted
        obs, reward, terminated, truncated, info = self.env.step(action)
        info["push_force"] = info.get("push_force", 0.0) + force
        return obs, reward, terminated, truncated, info


def _turn_joints(model: mujoco.MjModel, body_id: int) -> tuple[str, int, list[int]]:
    """
    How the root of a body turns about the vertical.

    :param model: the MuJoCo model
    :param body_id: the root body
    :return: ``("free", qpos address, [linear dof addresses])`` for a free joint, or ``("planar",
        hinge qpos address, [x slide dof, y slide dof])`` for an x/y slide plus z hinge root
    """
    joints = [j for j in range(model.njnt) if model.jnt_bodyid[j] == body_id]
    for joint in joints:
        if model.jnt_type[joint] == mujoco.mjtJoint.mjJNT_FREE:
            dof = model.jnt_dofadr[joint]
            return "free", int(model.jnt_qposadr[joint]), [dof, dof + 1, dof + 2]
    slides = {}
    hinge = None
    for joint in joints:
        axis = np.round(model.jnt_axis[joint], 6)
        if model.jnt_type[joint] == mujoco.mjtJoint.mjJNT_SLIDE:
            for index, unit in enumerate(np.eye(3)[:2]):
                if np.allclose(axis, unit):
                    slides[index] = int(model.jnt_dofadr[joint])
        elif model.jnt_type[joint] == mujoco.mjtJoint.mjJNT_HINGE and np.allclose(np.abs(axis), [0, 0, 1]):
            hinge = joint
    if hinge is not None and len(slides) == 2:
        sign = float(np.sign(model.jnt_axis[hinge][2]))
        return ("planar" if sign > 0 else "planar-flipped"), int(model.jnt_qposadr[hinge]), [slides[0], slides[1]]
    raise ValueError(
        "A turn needs a body that can rotate about the vertical (a free root joint as the Ant's, or x/y "
        f"slides with a z hinge as the Swimmer's); the root body {mujoco.mj_id2name(model, 1, body_id)!r} "
        "has neither (a planar Hopper or Walker cannot turn)"
    )


def can_turn(env: gym.Env) -> bool:
    """
    Whether the env's body can be turned (Swimmer, Ant) or only pushed (Hopper, Walker).

    :param env: a gymnasium MuJoCo env
    :return: ``True`` when :class:`~simplepol_envs.perturbations.TurnPerturbation` applies
    """
    model = env.unwrapped.model
    try:
        _turn_joints(model, torso_id(model))
    except ValueError:
        return False
    return True


def turn(env: gym.Env, angle: float, body_name: str | None = None) -> None:
    """
    Rotate the whole body about the vertical through its root by ``angle``, velocities included, so
    that its heading changes by exactly ``angle``.

    :param env: a gymnasium MuJoCo env (Swimmer or Ant kind)
    :param angle: rotation in radians, counter-clockwise seen from above
    :param body_name: the root body; ``None`` is the torso
    """
    model, data = env.unwrapped.model, env.unwrapped.data
    kind, address, dofs = _turn_joints(model, torso_id(model, body_name))
    rotation = yaw_matrix(angle)
    if kind == "free":
        rotated = np.zeros(4)
        mujoco.mju_mulQuat(rotated, quat_yaw_rotation(angle), data.qpos[address + 3 : address + 7].copy())
        data.qpos[address + 3 : address + 7] = rotated
        data.qvel[dofs] = rotation @ data.qvel[dofs]  # world-frame linear velocity; angular is local
    else:
        data.qpos[address] += angle if kind == "planar" else -angle
        data.qvel[dofs] = rotation[:2, :2] @ data.qvel[dofs]
    mujoco.mj_forward(model, data)


class TurnPerturbation(gym.Wrapper):
    """
    Change the body's heading by ``angle`` at a chosen simulated time (before the first step that
    starts at or after it). ``info["turned"]`` is ``True`` on the step that follows the turn.

    :param env: a gymnasium MuJoCo env whose root can turn (Swimmer, Ant)
    :param angle: heading change in radians, in [-pi/2, pi/2] (counter-clockwise seen from above)
    :param time: when to turn (s of simulated time since reset)
    :param body_name: the root body; ``None`` is the torso
    """

    def __init__(self, env: gym.Env, angle: float, time: float = 1.0, body_name: str | None = None):
        super().__init__(env)
        angle = checked_turn_angle(angle)
        if not (is_number(time) and np.isfinite(time) and time >= 0):
            raise ValueError(f"Turn time must be non-negative and finite (s), got time={time!r}")
        _turn_joints(env.unwrapped.model, torso_id(env.unwrapped.model, body_name))  # fails early
        self.angle = angle
        self.time = float(time)
        self.body_name = body_name
        self._done = False

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        self._done = False
        obs, info = self.env.reset(**kwargs)
        info["turned"] = info.get("turned", False)
        return obs, info

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        turned = False
        if not self._done and self.env.unwrapped.data.time >= self.time - _TIME_EPS:
            turn(self.env, self.angle, self.body_name)
            self._done = turned = True
        obs, reward, terminated, truncated, info = self.env.step(action)
        info["turned"] = info.get("turned", False) or turned
        return obs, reward, terminated, truncated, info
