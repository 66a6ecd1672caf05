"""The part shared by the two planar get-up tasks (Simple Hopper and Simple Walker2d)."""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import utils

from simplepol_envs._utils import asset_path, check_arguments, height_reward, prone_qpos


class PlanarGetUpMixin:
    r"""
    The constructor, ``_get_rew``, ``reset_model`` and ``_get_reset_info`` of a planar walker (``qpos = [rootx,
    rootz, rooty, joints...]``) with the Table 3 reward $v_x - w_h (p_z - p_z^{des})^2 - w_c \|a\|^2$ (plus
    the stock survival bonus ``healthy_reward`` on each healthy step, 0 unless set) and a share
    ``prone_fraction`` of starts lying on the ground.

    Put it before the stock gymnasium env in the bases (``class SimpleHopperEnv(PlanarGetUpMixin,
    HopperEnv)``), whose ``step`` calls ``_get_rew`` for the reward and the reward terms of ``info``. The
    rest (``_forward_reward_weight``, ``_terminate_when_unhealthy``, ``_reset_noise_scale``, ``control_cost``,
    ``healthy_reward``, ``is_healthy``, ``_get_obs``) comes from the stock env.
    """

    def __init__(
        self,
        xml_file: str,
        height_cost_weight: float,
        desired_height: float,
        prone_fraction: float,
        prone_pitch_range: tuple[float, float],
        prone_joint_noise: float,
        prone_clearance: float,
        healthy_ranges: dict[str, tuple[float, float]],
        **stock: Any,
    ) -> None:
        """
        Check the arguments, so that a bad one fails before the model is loaded and not at a later, random
        reset, then build the stock env (with the model ``xml_file`` names, see :func:`asset_path`).

        :param xml_file: the model
        :param height_cost_weight: $w_h$
        :param desired_height: $p_z^{des}$ (m)
        :param prone_fraction: share of episodes starting on the ground, in [0, 1]
        :param prone_pitch_range: absolute torso pitch of a lying start (rad)
        :param prone_joint_noise: hinge noise of a lying start (rad)
        :param prone_clearance: gap under the lowest point of a lying start (m)
        :param healthy_ranges: the stock env's ``healthy_*_range`` arguments by name
        :param stock: the other arguments of the stock env (``frame_skip``, ``forward_reward_weight``,
            ``ctrl_cost_weight``, ``terminate_when_unhealthy``, ``reset_noise_scale``, ...)
        :raise ValueError: naming the first bad argument
        """
        if not 0.0 <= prone_fraction <= 1.0:
            raise ValueError(f"prone_fraction must be in [0, 1], got {prone_fraction}")
        check_arguments(
            finite={
                "forward_reward_weight": stock["forward_reward_weight"],
                "height_cost_weight": height_cost_weight,
                "desired_height": desired_height,
                "ctrl_cost_weight": stock["ctrl_cost_weight"],
                "healthy_reward": stock["healthy_reward"],
            },
            non_negative={
                "reset_noise_scale": stock["reset_noise_scale"],
                "prone_joint_noise": prone_joint_noise,
                "prone_clearance": prone_clearance,
            },
            ranges={"prone_pitch_range": prone_pitch_range},
            bounds=healthy_ranges,
            flags={
                "terminate_when_unhealthy": stock["terminate_when_unhealthy"],
                "exclude_current_positions_from_observation": stock["exclude_current_positions_from_observation"],
            },
            counts={"frame_skip": stock["frame_skip"]},
        )
        self._height_cost_weight = height_cost_weight
        self._desired_height = desired_height
        self._prone_fraction = prone_fraction
        self._prone_pitch_range = prone_pitch_range
        self._prone_joint_noise = prone_joint_noise
        self._prone_clearance = prone_clearance
        super().__init__(xml_file=asset_path(xml_file), **healthy_ranges, **stock)
        # The task's own arguments, for pickling and copies (the stock env saved its own).
        utils.EzPickle.__init__(
            self,
            xml_file=xml_file,
            height_cost_weight=height_cost_weight,
            desired_height=desired_height,
            prone_fraction=prone_fraction,
            prone_pitch_range=prone_pitch_range,
            prone_joint_noise=prone_joint_noise,
            prone_clearance=prone_clearance,
            **healthy_ranges,
            **stock,
        )

    def _get_rew(self, x_velocity: float, action: np.ndarray) -> tuple[float, dict[str, float]]:
        """
        The reward of the stock ``step`` (see :func:`height_reward`) and its terms.

        :param x_velocity: the torso's forward velocity over the step
        :param action: the action
        :return: the reward and the ``info`` entries beside the stock ones (``x_position``, ``x_velocity``,
            ``z_distance_from_origin``): ``y_position`` (0: the body is planar), ``z_position`` and the terms
        """
        reward, terms = height_reward(self, x_velocity, self.data.qpos[1], action)
        return reward, {"y_position": 0.0, **terms}

    def reset_model(self) -> np.ndarray:
        noise = self._reset_noise_scale
        qpos = self.init_qpos + self.np_random.uniform(low=-noise, high=noise, size=self.model.nq)
        qvel = self.init_qvel + self.np_random.uniform(low=-noise, high=noise, size=self.model.nv)
        if self.np_random.uniform() < self._prone_fraction:
            qpos = prone_qpos(
                self.model,
                self.data,
                qpos,
                self.np_random,
                self._prone_pitch_range,
                self._prone_joint_noise,
                self._prone_clearance,
            )
        self.set_state(qpos, qvel)
        return self._get_obs()

    def _get_reset_info(self) -> dict[str, float]:
        return {
            "x_position": self.data.qpos[0],
            "y_position": 0.0,
            "z_position": self.data.qpos[1],
            "z_distance_from_origin": self.data.qpos[1] - self.init_qpos[1],
        }
