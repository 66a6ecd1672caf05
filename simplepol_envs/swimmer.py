"""Modified Swimmer (paper Section 4, Table 3): swim in a desired direction, turn towards it first."""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import utils
from gymnasium.envs.mujoco.swimmer_v5 import SwimmerEnv

from simplepol_envs._utils import asset_path, check_arguments, set_desired_heading, step_along_direction, wrap_angle


class SimpleSwimmerEnv(SwimmerEnv):
    r"""
    ## Description
    The stock `Swimmer-v5` (same physics, `swimmer.xml`) with the reward of Table 3 of Rajeswaran et
    al. (2017): swim along a desired direction and keep the front link pointing along it. By default
    an episode starts with a heading drawn over the full circle, so that a policy must learn to turn.
    The registered ids `SimpleSwimmerDiverse-v0` and `SimpleSwimmerPeaked-v0` differ only in
    `init_heading_range`. The Swimmer never terminates, so there is no `Terminate` variant (as in the
    paper's Figure 5).

    ## Action Space
    `Box(-1, 1, (2,), float32)`: torques on the two rotors (as `Swimmer-v5`).

    ## Observation Space
    Unchanged from `Swimmer-v5`: `Box(-Inf, Inf, (8,), float64)`.

    | Num | Observation                                         | Unit       |
    |-----|-----------------------------------------------------|------------|
    | 0   | angle of the front link (`free_body_rot`), unwrapped | rad        |
    | 1-2 | angles of the two rotors                            | rad        |
    | 3-4 | x and y velocity of the front link's frame          | m/s        |
    | 5-7 | angular velocities of the front link and the rotors | rad/s      |

    ## Rewards
    $r = v - w_\theta |\theta - \theta^{des}| - w_c \|a\|^2$, where $v$ is the velocity of the
    front link's frame along the desired direction $(\cos\theta^{des}, \sin\theta^{des})$ over the
    step, $\theta$ the heading of the front link after it, the difference wrapped to $[0, \pi]$, and
    by default $w_\theta = 0.1$, $\theta^{des} = 0$ (+x) and $w_c = 10^{-4}$. `info` carries
    `reward_forward` ($v$), `reward_heading` ($-w_\theta|\theta - \theta^{des}|$), `reward_ctrl`
    ($-w_c\|a\|^2$), `heading`, `x_position`, `y_position`, `x_velocity` and `y_velocity`.

    ## Starting State
    The stock start ($\mathcal{U}[-\epsilon, \epsilon]$ noise on qpos and qvel, $\epsilon$ =
    `reset_noise_scale`), then the whole body rotated about the vertical by an angle drawn from
    $\mathcal{U}$(`init_heading_range`).

    ## Episode End
    ### Termination
    Never.
    ### Truncation
    1000 steps (40 s) for the registered ids.

    ## Arguments
    | Parameter               | Type  | Default         | Description                                      |
    |-------------------------|-------|-----------------|--------------------------------------------------|
    | `xml_file`              | str   | `"swimmer.xml"` | model (the stock one)                            |
    | `forward_reward_weight` | float | `1.0`           | weight of $v$                                    |
    | `heading_cost_weight`   | float | `0.1`           | $w_\theta$                                       |
    | `desired_heading`       | float | `0.0`           | $\theta^{des}$ (rad)                             |
    | `ctrl_cost_weight`      | float | `1e-4`          | $w_c$                                            |
    | `reset_noise_scale`     | float | `0.1`           | stock noise on every start                       |
    | `init_heading_range`    | tuple | `(-pi, pi)`     | range of the initial rotation (rad)              |

    `frame_skip`, `exclude_current_positions_from_observation` and the rendering options are those of
    `Swimmer-v5`.
    """

    def __init__(
        self,
        xml_file: str = "swimmer.xml",
        frame_skip: int = 4,
        default_camera_config: dict[str, float] | None = None,
        forward_reward_weight: float = 1.0,
        heading_cost_weight: float = 0.1,
        desired_heading: float = 0.0,
        ctrl_cost_weight: float = 1e-4,
        reset_noise_scale: float = 0.1,
        init_heading_range: tuple[float, float] = (-np.pi, np.pi),
        exclude_current_positions_from_observation: bool = True,
        **kwargs: Any,
    ):
        check_arguments(
            finite={
                "forward_reward_weight": forward_reward_weight,
                "heading_cost_weight": heading_cost_weight,
                "desired_heading": desired_heading,
                "ctrl_cost_weight": ctrl_cost_weight,
            },
            non_negative={"reset_noise_scale": reset_noise_scale},
            ranges={"init_heading_range": init_heading_range},
            flags={"exclude_current_positions_from_observation": exclude_current_positions_from_observation},
            counts={"frame_skip": frame_skip},
        )
        super().__init__(
            xml_file=asset_path(xml_file),
            frame_skip=frame_skip,
            default_camera_config=default_camera_config,
            forward_reward_weight=forward_reward_weight,
            ctrl_cost_weight=ctrl_cost_weight,
            reset_noise_scale=reset_noise_scale,
            exclude_current_positions_from_observation=exclude_current_positions_from_observation,
            **kwargs,
        )
        utils.EzPickle.__init__(
            self,
            xml_file=xml_file,
            frame_skip=frame_skip,
            default_camera_config=default_camera_config,
            forward_reward_weight=forward_reward_weight,
            heading_cost_weight=heading_cost_weight,
            desired_heading=desired_heading,
            ctrl_cost_weight=ctrl_cost_weight,
            reset_noise_scale=reset_noise_scale,
            init_heading_range=init_heading_range,
            exclude_current_positions_from_observation=exclude_current_positions_from_observation,
            **kwargs,
        )
        self._heading_cost_weight = heading_cost_weight
        set_desired_heading(self, desired_heading, init_heading_range)

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        velocity, info = step_along_direction(self, action)
        theta = float(wrap_angle(self.data.qpos[2]))  # the front link's angle (root hinge)

        forward_reward = self._forward_reward_weight * velocity
        heading_cost = self._heading_cost_weight * abs(float(wrap_angle(theta - self._desired_heading)))
        ctrl_cost = float(self.control_cost(action))
        reward = forward_reward - heading_cost - ctrl_cost

        info = {
            **info,
            "heading": theta,
            "reward_forward": forward_reward,
            "reward_heading": -heading_cost,
            "reward_ctrl": -ctrl_cost,
        }
        if self.render_mode == "human":
            self.render()
        return self._get_obs(), float(reward), False, False, info

    def reset_model(self) -> np.ndarray:
        noise = self._reset_noise_scale
        qpos = self.init_qpos + self.np_random.uniform(low=-noise, high=noise, size=self.model.nq)
        qvel = self.init_qvel + self.np_random.uniform(low=-noise, high=noise, size=self.model.nv)
        qpos[2] += self.np_random.uniform(*self._init_heading_range)
        self.set_state(qpos, qvel)
        return self._get_obs()

    def _get_reset_info(self) -> dict[str, float]:
        return {**super()._get_reset_info(), "heading": float(wrap_angle(self.data.qpos[2]))}
