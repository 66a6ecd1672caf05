"""Render envs for filmstrips and videos: the camera that follows the body."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco
import numpy as np
import pytest

import simplepol_envs
from simplepol_envs import rendering


def moved_frames(env) -> tuple[np.ndarray, np.ndarray]:
    """:return: a frame of the reset walker, and one with the walker moved 4 m forward"""
    env.reset(seed=0)
    before = env.render()
    env.unwrapped.data.qpos[0] += 4.0
    mujoco.mj_forward(env.unwrapped.model, env.unwrapped.data)
    return before.astype(int), env.render().astype(int)


def test_render_env_films_with_the_tracking_camera():
    tracking = rendering.make_render_env("SimpleWalkerDiverse-v0", 48, 48, None)
    assert tracking.unwrapped.mujoco_renderer.camera_id == 0  # the model's camera "track"
    free = simplepol_envs.make("SimpleWalkerDiverse-v0", render_mode="rgb_array", width=48, height=48)
    # Moved 4 m (two floor checks of 2 m): the tracking camera follows and sees the same picture, the default view
    # loses the walker.
    before, after = moved_frames(tracking)
    free_before, free_after = moved_frames(free)
    assert np.abs(before - after).mean() < 0.2 * np.abs(free_before - free_after).mean()
    tracking.close()
    free.close()


def test_render_env_names_an_unknown_camera():
    with pytest.raises(ValueError, match=r"no camera 'side'.*'track'"):
        rendering.make_render_env("SimpleWalkerDiverse-v0", 32, 32, "side")
