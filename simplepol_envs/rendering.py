"""Envs that render ``rgb_array`` frames from a camera that follows the body, for filmstrips and videos."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import mujoco

import simplepol_envs

#: The camera of every simplepol_envs model (and of the stock gymnasium ones) that follows the body
#: (``mode="trackcom"``); gymnasium's default view is fixed, so a walking body leaves the picture.
TRACKING_CAMERA = "track"


def make_render_env(env_id: str, width: int, height: int, camera: str | None, **kwargs: Any) -> gym.Env:
    """
    :param env_id: gymnasium id
    :param width: frame width
    :param height: frame height
    :param camera: MuJoCo camera name, or None for the model's tracking camera where it has one
    :param kwargs: the env's constructor arguments
    :return: the env, rendering ``rgb_array`` frames from that camera
    :raises ValueError: ``camera`` is not a camera of the model (the message lists them)
    """
    # gymnasium resolves camera_name with mj_name2id and quietly falls back to its default view (camera_id -1) for
    # a name the model lacks: right for the default, an error for a name the user asked for.
    env = simplepol_envs.make(
        env_id, render_mode="rgb_array", width=width, height=height, camera_name=camera or TRACKING_CAMERA, **kwargs
    )
    if camera is not None and env.unwrapped.mujoco_renderer.camera_id == -1:
        model = env.unwrapped.model
        names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_CAMERA, index) for index in range(model.ncam)]
        env.close()
        raise ValueError(f"{env_id} has no camera {camera!r}; its cameras: {names or 'none'}")
    return env
