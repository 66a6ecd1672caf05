"""The part shared by the two planar get-up tasks (Simple Hopper and Simple Walker2d)."""

from __future__ import annotations

from typing import Any

import numpy as np

from simplepol_envs._utils import check_arguments, prone_qpos


class PlanarGetUpMixin:
    r"""
    ``step``, ``reset_model`` and ``_get_reset_info`` of a planar walker (``qpos = [rootx, rootz,
    rooty, joints...]``) with the Table 3 reward $v_x - w_h (p_z - p_z^{des})^2 - w_c \|a\|^2$ (plus
    the stock survival bonus ``healthy_reward`` on each healthy step, 0 unless set) and a share
    ``prone_fraction`` of starts lying on the ground.

    Put it before the stock gymnasium env in the bases (``class SimpleHopperEnv(PlanarGetUpMixin,
    HopperEnv)``); the constructor calls :meth:`_init_get_up` before the stock env's. The
    rest (``_forward_reward_weight``, ``_terminate_when_unhealthy``, ``_reset_noise_scale``,
    ``control_cost``, ``healthy_reward``, ``is_healthy``, ``_get_obs``) comes from the stock env.
    """

    def _init_get_up(
        self,
        forward_reward_weight: float,
        height_cost_weight: float,
        desired_height: float,
        ctrl_cost_weight: float,
        reset_noise_scale: float,
        prone_fraction: float,
        prone_pitch_range: tuple[float, float],
        prone_joint_noise: float,
        prone_clearance: float,
        healthy_ranges: dict[str, tuple[float, float]],
    ) -> None:
        """
        Check the constructor's arguments, so that a bad one fails before the model is loaded and not
        at a later, random reset, and keep those of the reward and the lying starts.

        :param forward_reward_weight: weight of the forward velocity
        :param height_cost_weight: $w_h$
        :param desired_height: $p_z^{des}$ (m)
        :param ctrl_cost_weight: $w_c$
        :param reset_noise_scale: noise on every start
        :param prone_fraction: share of episodes starting on the ground, in [0, 1]
        :param prone_pitch_range: absolute torso pitch of a lying start (rad)
        :param prone_joint_noise: hinge noise of a lying start (rad)
        :param prone_clearance: gap under the lowest point of a lying start (m)
        :param healthy_ranges: the stock env's ``healthy_*_range`` arguments by name
        :raise ValueError: naming the first bad argument
        """
        if not 0.0 <= prone_fraction <= 1.0:
            raise ValueError(f"prone_fraction must be in [0, 1], got {prone_fraction}")
        check_arguments(
            finite={
                "forward_reward_weight": forward_reward_weight,
                "height_cost_weight": height_cost_weight,
                "desired_height": desired_height,
                "ctrl_cost_weight": ctrl_cost_weight,
            },
            non_negative={
                "reset_noise_scale": reset_noise_scale,
                "prone_joint_noise": prone_joint_noise,
                "prone_clearance": prone_clearance,
            },
            ranges={"prone_pitch_range": prone_pitch_range},
            bounds=healthy_ranges,
        )
        self._height_cost_weight = height_cost_weight
        self._desired_height = desired_height
        self._prone_fraction = prone_fraction
        self._prone_pitch_range = prone_pitch_range
        self._prone_joint_noise = prone_joint_noise
        self._prone_clearance = prone_clearance

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        x_position_before = self.data.qpos[0]
        self.do_simulation(action, self.frame_skip)
        x_position_after = self.data.qpos[0]
        x_velocity = (x_position_after - x_position_before) / self.dt
        height = self.data.qpos[1]

        forward_reward = self._forward_reward_weight * x_velocity
        height_cost = self._height_cost_weight * (height - self._desired_height) ** 2
        ctrl_cost = float(self.control_cost(action))
        healthy_reward = float(self.healthy_reward)
        reward = forward_reward + healthy_reward - height_cost - ctrl_cost

        terminated = self._terminate_when_unhealthy and not self.is_healthy
        info = {
            "x_position": x_position_after,
            "y_position": 0.0,
            "z_position": height,
            "z_distance_from_origin": height - self.init_qpos[1],
            "x_velocity": x_velocity,
            "reward_forward": forward_reward,
            "reward_height": -height_cost,
            "reward_ctrl": -ctrl_cost,
            "reward_survive": healthy_reward,
        }
        if self.render_mode == "human":
            self.render()
        return self._get_obs(), float(reward), bool(terminated), False, info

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
