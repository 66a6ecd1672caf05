"""Small helpers shared by the tasks, the perturbation wrappers and the evaluation scripts.

They work on any gymnasium MuJoCo env (``env.unwrapped.model`` / ``env.unwrapped.data``), so the
perturbations and the robustness evaluation also run on the stock v5 envs.
"""

from __future__ import annotations

import os
from typing import TYPE_CHECKING, Any

import mujoco
import numpy as np

from simplepol_envs.extras import import_extra

if TYPE_CHECKING:
    from gymnasium.envs.mujoco.mujoco_env import MujocoEnv

ASSETS_DIR = os.path.join(os.path.dirname(os.path.abspath(__file__)), "assets")


def asset_path(xml_file: str) -> str:
    """
    Resolve a model file name: a bare name shipped in ``simplepol_envs/assets`` becomes its absolute
    path; anything else is returned unchanged (gymnasium then looks in its own assets folder, so
    ``"hopper.xml"`` selects the stock model).

    :param xml_file: file name or path of a MuJoCo XML model
    :return: the path to hand to ``MujocoEnv``
    """
    candidate = os.path.join(ASSETS_DIR, xml_file)
    if os.path.basename(xml_file) == xml_file and os.path.exists(candidate):
        return candidate
    return xml_file


def wrap_angle(angle: float | np.ndarray) -> float | np.ndarray:
    """
    Wrap an angle to [-pi, pi).

    :param angle: angle in radians
    :return: the same angle in [-pi, pi)
    """
    return (np.asarray(angle) + np.pi) % (2.0 * np.pi) - np.pi


def torso_id(model: mujoco.MjModel, body_name: str | None = None) -> int:
    """
    Index of the body that perturbations act on and whose position measures progress.

    :param model: the MuJoCo model
    :param body_name: a body name; ``None`` picks ``"torso"`` when the model has one, else body 1
    :return: the body index
    """
    if body_name is None:
        body_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "torso")
        return body_id if body_id >= 0 else 1
    body_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, body_name)
    if body_id < 0:
        raise ValueError(f"The model has no body named {body_name!r}")
    return body_id


def check_body(model: mujoco.MjModel, name: str, body: object) -> None:
    """
    Check a constructor argument that names a body of the robot, by name or index (the stock ``main_body``).

    :param model: the MuJoCo model
    :param name: the argument's name, for the message
    :param body: its value: a body name, or an index in ``[1, nbody)`` (0 is the world)
    :raise ValueError: naming the argument, its value and the model's bodies
    """
    names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, index) for index in range(1, model.nbody)]
    names = [body_name for body_name in names if body_name]  # some bodies have no name
    if isinstance(body, str):
        found = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, body) >= 1
    else:
        found = is_integer(body) and 1 <= body < model.nbody
    if found:
        return
    raise ValueError(
        f"{name} must be the name of a body of the model or its index in [1, {model.nbody - 1}], got {body!r} "
        f"(bodies: {', '.join(names)})"
    )


def heading(model: mujoco.MjModel, data: mujoco.MjData, body_id: int | None = None) -> float:
    """
    Heading of a body: the angle of its local x axis projected on the ground plane.

    For the Swimmer this is the angle of the front link, for the Ant the yaw of the torso.

    :param model: the MuJoCo model
    :param data: the MuJoCo data, after ``mj_forward`` or ``mj_kinematics`` (after ``mj_step``, ``xmat``
        is one substep behind ``qpos``)
    :param body_id: the body; ``None`` means the torso
    :return: heading in [-pi, pi)
    """
    body_id = torso_id(model) if body_id is None else body_id
    xmat = data.xmat[body_id].reshape(3, 3)
    return float(np.arctan2(xmat[1, 0], xmat[0, 0]))


def lowest_point(model: mujoco.MjModel, data: mujoco.MjData) -> float:
    """
    Height of the lowest point of the robot's geoms (all geoms not attached to the world body).

    Capsules and spheres are exact; other geom types use their bounding sphere (conservative).

    :param model: the MuJoCo model
    :param data: the MuJoCo data, after ``mj_forward`` (or ``mj_kinematics``)
    :return: the lowest z coordinate
    """
    lowest = np.inf
    for geom in range(model.ngeom):
        if model.geom_bodyid[geom] == 0:
            continue
        center_z = data.geom_xpos[geom, 2]
        radius = model.geom_size[geom, 0]
        if model.geom_type[geom] == mujoco.mjtGeom.mjGEOM_CAPSULE:
            axis_z = data.geom_xmat[geom].reshape(3, 3)[2, 2]
            bottom = center_z - abs(axis_z) * model.geom_size[geom, 1] - radius
        elif model.geom_type[geom] == mujoco.mjtGeom.mjGEOM_SPHERE:
            bottom = center_z - radius
        else:
            bottom = center_z - model.geom_rbound[geom]
        lowest = min(lowest, bottom)
    return float(lowest)


def quat_yaw_rotation(angle: float) -> np.ndarray:
    """
    Unit quaternion (w, x, y, z) of a rotation by ``angle`` about the world z axis.

    :param angle: rotation angle in radians
    :return: the quaternion
    """
    return np.array([np.cos(angle / 2.0), 0.0, 0.0, np.sin(angle / 2.0)])


def yaw_matrix(angle: float) -> np.ndarray:
    """
    3x3 rotation matrix about the world z axis.

    :param angle: rotation angle in radians
    :return: the rotation matrix
    """
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def forward_direction(env) -> np.ndarray:
    """
    Unit vector (x, y) of the direction in which a task rewards progress: the env's
    ``desired_direction`` when it has one (Simple Swimmer and Ant), else world +x.

    :param env: a gymnasium MuJoCo env (wrapped or not)
    :return: a unit 2-vector
    """
    direction = getattr(env.unwrapped, "desired_direction", None)
    if direction is None:
        return np.array([1.0, 0.0])
    return np.asarray(direction, dtype=np.float64)


def set_desired_heading(env: MujocoEnv, desired_heading: float, init_heading_range: tuple[float, float]) -> None:
    """
    Keep the headings of a task rewarded for moving along a direction (Simple Swimmer and Ant): the
    rewarded one, as ``desired_direction`` (read by :func:`step_along_direction` and
    :func:`forward_direction`), and the range of the initial rotation.

    :param env: the unwrapped task
    :param desired_heading: the rewarded direction's angle (rad)
    :param init_heading_range: range of the initial rotation (rad)
    """
    env._desired_heading = desired_heading
    env._init_heading_range = init_heading_range
    env.desired_direction = np.array([np.cos(desired_heading), np.sin(desired_heading)])


def step_along_direction(env: MujocoEnv, action: np.ndarray) -> tuple[float, dict[str, float]]:
    """
    Simulate one step of a task rewarded for moving along its ``desired_direction`` (Simple Swimmer
    and Ant), measuring the body from ``qpos[0:2]``, which is current after the step (unlike
    ``data.xpos``, which is one substep behind).

    :param env: the unwrapped task
    :param action: the action
    :return: the velocity along ``desired_direction`` over the step, and the step's ``info`` entries
        ``x_position``, ``y_position``, ``distance_from_origin`` (after the step), ``x_velocity`` and
        ``y_velocity`` (over it)
    """
    xy_position_before = env.data.qpos[0:2].copy()
    env.do_simulation(action, env.frame_skip)
    xy_position_after = env.data.qpos[0:2].copy()
    xy_velocity = (xy_position_after - xy_position_before) / env.dt
    info = {
        "x_position": xy_position_after[0],
        "y_position": xy_position_after[1],
        "distance_from_origin": np.linalg.norm(xy_position_after, ord=2),
        "x_velocity": xy_velocity[0],
        "y_velocity": xy_velocity[1],
    }
    return float(xy_velocity @ env.desired_direction), info


def height_reward(env: MujocoEnv, velocity: float, height: float, action: np.ndarray) -> tuple[float, dict[str, float]]:
    r"""
    The Table 3 reward of the Hopper, Walker2d and Ant, $v - w_h (p_z - p_z^{des})^2 - w_c \|a\|^2$,
    plus the stock survival bonus ``healthy_reward`` (0 unless set), and its terms for ``info``.

    :param env: the unwrapped task (its ``_forward_reward_weight``, ``_height_cost_weight``,
        ``_desired_height``, ``control_cost`` and ``healthy_reward``)
    :param velocity: $v$, the torso's velocity in the rewarded direction over the step
    :param height: $p_z$, the torso's height after the step
    :param action: the action
    :return: the reward and ``z_position``, ``reward_forward``, ``reward_height``, ``reward_ctrl``,
        ``reward_survive``
    """
    forward_reward = env._forward_reward_weight * velocity
    height_cost = env._height_cost_weight * (height - env._desired_height) ** 2
    ctrl_cost = float(env.control_cost(action))
    healthy_reward = float(env.healthy_reward)
    reward = forward_reward + healthy_reward - height_cost - ctrl_cost
    terms = {
        "z_position": height,
        "reward_forward": forward_reward,
        "reward_height": -height_cost,
        "reward_ctrl": -ctrl_cost,
        "reward_survive": healthy_reward,
    }
    return float(reward), terms


def prone_qpos(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    qpos: np.ndarray,
    rng: np.random.Generator,
    pitch_range: tuple[float, float],
    joint_noise: float,
    clearance: float,
) -> np.ndarray:
    """
    A lying-on-the-ground pose for a planar walker (Hopper, Walker2d: ``qpos = [rootx, rootz, rooty,
    joints...]``): the torso pitched by ``U(pitch_range)`` forwards or backwards (random sign), the
    joints perturbed by ``U(-joint_noise, joint_noise)`` inside their limits, and the body lowered
    (or raised) until its lowest point is ``clearance`` above the floor.

    :param model: the MuJoCo model
    :param data: scratch MuJoCo data (its state is overwritten)
    :param qpos: a standing pose to start from (not modified)
    :param rng: the env's random generator
    :param pitch_range: range of the absolute torso pitch in radians
    :param joint_noise: half-width of the uniform noise added to the joint angles (radians)
    :param clearance: height of the lowest point above the floor (m)
    :return: the lying pose
    """
    qpos = qpos.copy()
    qpos[2] = rng.uniform(*pitch_range) * rng.choice((-1.0, 1.0))
    for joint in range(model.njnt):
        address = model.jnt_qposadr[joint]
        if address < 3 or model.jnt_type[joint] != mujoco.mjtJoint.mjJNT_HINGE:
            continue
        qpos[address] += rng.uniform(-joint_noise, joint_noise)
        if model.jnt_limited[joint]:
            qpos[address] = np.clip(qpos[address], *model.jnt_range[joint])
    data.qpos[:] = qpos
    mujoco.mj_kinematics(model, data)
    qpos[1] += clearance - lowest_point(model, data)
    return qpos


def quat_heading(quaternion: np.ndarray) -> float:
    """
    Heading of a free body from its orientation quaternion (w, x, y, z): the angle of its local x
    axis projected on the ground plane (the same as :func:`heading`, but from ``qpos``, which is
    current after a step while ``data.xmat`` lags one substep behind).

    :param quaternion: orientation, not necessarily normalized
    :return: heading in [-pi, pi)
    """
    w, x, y, z = np.asarray(quaternion, dtype=np.float64) / np.linalg.norm(quaternion)
    return float(np.arctan2(2.0 * (x * y + w * z), 1.0 - 2.0 * (y * y + z * z)))


def is_number(value: object) -> bool:
    """
    :param value: anything
    :return: whether it is a real number (a bool is not one)
    """
    return isinstance(value, int | float | np.integer | np.floating) and not isinstance(value, bool | np.bool_)


def is_integer(value: object) -> bool:
    """
    :param value: anything
    :return: whether it is an integer, Python's or NumPy's (a bool is not one)
    """
    return isinstance(value, int | np.integer) and not isinstance(value, bool | np.bool_)


def check_arguments(
    finite: dict[str, float] | None = None,
    non_negative: dict[str, float] | None = None,
    ranges: dict[str, tuple[float, float]] | None = None,
    bounds: dict[str, tuple[float, float]] | None = None,
    flags: dict[str, bool] | None = None,
    counts: dict[str, int] | None = None,
) -> None:
    """
    Check a task's constructor arguments, so that a bad one fails here and not at a later, random reset.

    :param finite: arguments that must be finite numbers (weights, targets)
    :param non_negative: arguments that must be finite numbers >= 0 (noise scales, clearances)
    :param ranges: ``(low, high)`` arguments with finite ``low <= high`` (sampling ranges)
    :param bounds: ``(low, high)`` arguments with ``low <= high`` that may be infinite (healthy ranges)
    :param flags: arguments that must be booleans (``"yes"`` or ``1`` are refused, not read as true)
    :param counts: arguments that must be integers >= 1 (``frame_skip``)
    :raise ValueError: naming the first bad argument
    """
    for name, value in (flags or {}).items():
        if not isinstance(value, bool | np.bool_):
            raise ValueError(f"{name} must be True or False, got {value!r}")
    for name, value in (counts or {}).items():
        if not (is_integer(value) and value >= 1):
            raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
    for name, value in (finite or {}).items():
        if not (is_number(value) and np.isfinite(value)):
            raise ValueError(f"{name} must be a finite number, got {value!r}")
    for name, value in (non_negative or {}).items():
        if not (is_number(value) and np.isfinite(value) and value >= 0):
            raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")
    for kind, items, allow_inf in (("finite ", ranges, False), ("", bounds, True)):
        for name, value in (items or {}).items():
            try:
                low, high = value
            except (TypeError, ValueError):
                raise ValueError(f"{name} must be a pair (low, high), got {value!r}") from None
            numbers = is_number(low) and is_number(high) and not (np.isnan(low) or np.isnan(high))
            if not (numbers and (allow_inf or np.isfinite([low, high]).all()) and low <= high):
                raise ValueError(f"{name} must be a pair of {kind}numbers (low, high) with low <= high, got {value!r}")


def video_writer(path: str, fps: float) -> Any:
    """
    An mp4 writer (imageio with its ffmpeg plugin, ``imageio-ffmpeg``), in a folder created if missing.

    :param path: the video file
    :param fps: frames per second
    :return: the writer: ``append_data(frame)``, then ``close()`` (or use it as a context manager)
    :raise ImportError: naming the ``video`` extra when imageio or imageio-ffmpeg is missing
    """
    imageio = import_extra("imageio", "video", "writing a video")
    import_extra("imageio_ffmpeg", "video", "writing a video")  # the plugin that writes mp4
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    return imageio.get_writer(path, fps=fps, macro_block_size=1)
