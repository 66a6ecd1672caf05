"""Modified Ant (paper Section 4, Table 3): walk in a desired direction from any initial heading."""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np
from gymnasium import utils
from gymnasium.envs.mujoco.ant_v5 import DEFAULT_CAMERA_CONFIG, AntEnv

from simplepol_envs._utils import (
    asset_path,
    check_arguments,
    check_body,
    height_reward,
    quat_heading,
    quat_yaw_rotation,
    set_desired_heading,
    step_along_direction,
)


class SimpleAntEnv(AntEnv):
    r"""
    ## Description
    The stock `Ant-v5` body made weaker and heavier (`assets/simple_ant.xml`, see the package README),
    with the reward of Table 3 of Rajeswaran et al. (2017): move along a desired direction while
    keeping the torso at its standing height. By default an episode starts with a heading drawn over
    the full circle, so that a policy must turn towards the desired direction. The registered ids
    `SimpleAntDiverse-v0`, `SimpleAntPeaked-v0` and `SimpleAntTerminate-v0` differ only in
    `init_heading_range`, `terminate_when_unhealthy` and `healthy_reward`.

    ## Action Space
    `Box(-1, 1, (8,), float32)`: torques on the hip and ankle hinges (as `Ant-v5`, times the model's
    gear of 50 N m).

    ## Observation Space
    `Box(-Inf, Inf, (27,), float64)` by default: `Ant-v5`'s observation without the contact forces
    (`include_cfrc_ext_in_observation=False`), the state only, as the paper's simple policies use.

    | Num   | Observation                                         | Unit       |
    |-------|-----------------------------------------------------|------------|
    | 0     | z-coordinate of the torso                           | m          |
    | 1-4   | orientation of the torso (quaternion w, x, y, z)    |            |
    | 5-12  | hip and ankle hinge angles                          | rad        |
    | 13-15 | linear velocity of the torso (world frame)          | m/s        |
    | 16-18 | angular velocity of the torso (local frame)         | rad/s      |
    | 19-26 | hinge angular velocities                            | rad/s      |

    ## Rewards
    $r = v - w_h (p_z - p_z^{des})^2 - w_c \|a\|^2$, where $v$ is the velocity of the torso along
    the desired direction $(\cos\theta^{des}, \sin\theta^{des})$ over the step, $p_z$ the torso
    height after it, and by default $w_h = 3$, $p_z^{des} = 0.55$ (the torso height at rest),
    $\theta^{des} = 0$ (+x) and $w_c = 0.01$. With `healthy_reward` $= b > 0$ (the `Terminate` id:
    $b = 1$, `Ant-v5`'s value) each step on which the ant is healthy (the stock rule under Episode
    End) also pays $b$, so that ending an episode early is not a way to stop paying the costs. `info`
    carries `reward_forward` ($v$), `reward_height` ($-w_h (p_z - p_z^{des})^2$), `reward_ctrl`
    ($-w_c\|a\|^2$), `reward_survive` ($b$ when healthy, else 0), `heading` (yaw of the torso),
    `x_position`, `y_position`, `z_position`, `x_velocity` and `y_velocity`.

    ## Starting State
    The stock start ($\mathcal{U}[-\epsilon, \epsilon]$ noise on qpos, $\epsilon\mathcal{N}(0, 1)$ on
    qvel, $\epsilon$ = `reset_noise_scale`), then the torso's orientation rotated about the vertical
    by an angle drawn from $\mathcal{U}$(`init_heading_range`).

    ## Episode End
    ### Termination
    Only when `terminate_when_unhealthy=True` (default `False`): the stock `Ant-v5` rule (finite
    state, torso height in `healthy_z_range`).
    ### Truncation
    1000 steps (50 s) for the registered ids.

    ## Arguments
    | Parameter                         | Type  | Default               | Description                           |
    |-----------------------------------|-------|-----------------------|---------------------------------------|
    | `xml_file`                        | str   | `"simple_ant.xml"`    | model; `"ant.xml"` gives the stock physics |
    | `forward_reward_weight`           | float | `1.0`                 | weight of $v$                         |
    | `height_cost_weight`              | float | `3.0`                 | $w_h$                                 |
    | `desired_height`                  | float | `0.55`                | $p_z^{des}$ (m)                       |
    | `desired_heading`                 | float | `0.0`                 | $\theta^{des}$ (rad)                  |
    | `ctrl_cost_weight`                | float | `0.01`                | $w_c$                                 |
    | `healthy_reward`                  | float | `0.0`                 | bonus per healthy step (`Terminate`: `1.0`) |
    | `terminate_when_unhealthy`        | bool  | `False`               | stock healthy-termination rule        |
    | `healthy_z_range`                 | tuple | `(0.2, 1.0)`          | healthy torso heights (m)             |
    | `reset_noise_scale`               | float | `0.1`                 | stock noise on every start            |
    | `init_heading_range`              | tuple | `(-pi, pi)`           | range of the initial rotation (rad)   |
    | `include_cfrc_ext_in_observation` | bool  | `False`               | append `Ant-v5`'s contact forces      |

    Positions are read from the torso's free joint (``qpos``), so `main_body` has no effect on the
    reward. `frame_skip`, `main_body`, `contact_force_range`, `exclude_current_positions_from_observation`
    and the rendering options are those of `Ant-v5`.
    """

    def __init__(
        self,
        xml_file: str = "simple_ant.xml",
        frame_skip: int = 5,
        default_camera_config: dict[str, float | int] = DEFAULT_CAMERA_CONFIG,
        forward_reward_weight: float = 1.0,
        height_cost_weight: float = 3.0,
        desired_height: float = 0.55,
        desired_heading: float = 0.0,
        ctrl_cost_weight: float = 0.01,
        main_body: int | str = 1,
        healthy_reward: float = 0.0,
        terminate_when_unhealthy: bool = False,
        healthy_z_range: tuple[float, float] = (0.2, 1.0),
        contact_force_range: tuple[float, float] = (-1.0, 1.0),
        reset_noise_scale: float = 0.1,
        init_heading_range: tuple[float, float] = (-np.pi, np.pi),
        exclude_current_positions_from_observation: bool = True,
        include_cfrc_ext_in_observation: bool = False,
        **kwargs: Any,
    ):
        check_arguments(
            finite={
                "forward_reward_weight": forward_reward_weight,
                "height_cost_weight": height_cost_weight,
                "desired_height": desired_height,
                "desired_heading": desired_heading,
                "ctrl_cost_weight": ctrl_cost_weight,
                "healthy_reward": healthy_reward,
            },
            non_negative={"reset_noise_scale": reset_noise_scale},
            ranges={"init_heading_range": init_heading_range},
            bounds={"healthy_z_range": healthy_z_range, "contact_force_range": contact_force_range},
            flags={
                "terminate_when_unhealthy": terminate_when_unhealthy,
                "exclude_current_positions_from_observation": exclude_current_positions_from_observation,
                "include_cfrc_ext_in_observation": include_cfrc_ext_in_observation,
            },
            counts={"frame_skip": frame_skip},
        )
        super().__init__(
            xml_file=asset_path(xml_file),
            frame_skip=frame_skip,
            default_camera_config=default_camera_config,
            forward_reward_weight=forward_reward_weight,
            ctrl_cost_weight=ctrl_cost_weight,
            contact_cost_weight=0.0,
            healthy_reward=healthy_reward,
            main_body=main_body,
            terminate_when_unhealthy=terminate_when_unhealthy,
            healthy_z_range=healthy_z_range,
            contact_force_range=contact_force_range,
            reset_noise_scale=reset_noise_scale,
            exclude_current_positions_from_observation=exclude_current_positions_from_observation,
            include_cfrc_ext_in_observation=include_cfrc_ext_in_observation,
            **kwargs,
        )
        utils.EzPickle.__init__(
            self,
            xml_file=xml_file,
            frame_skip=frame_skip,
            default_camera_config=default_camera_config,
            forward_reward_weight=forward_reward_weight,
            height_cost_weight=height_cost_weight,
            desired_height=desired_height,
            desired_heading=desired_heading,
            ctrl_cost_weight=ctrl_cost_weight,
            healthy_reward=healthy_reward,
            main_body=main_body,
            terminate_when_unhealthy=terminate_when_unhealthy,
            healthy_z_range=healthy_z_range,
            contact_force_range=contact_force_range,
            reset_noise_scale=reset_noise_scale,
            init_heading_range=init_heading_range,
            exclude_current_positions_from_observation=exclude_current_positions_from_observation,
            include_cfrc_ext_in_observation=include_cfrc_ext_in_observation,
            **kwargs,
        )
        check_body(self.model, "main_body", main_body)
        self._height_cost_weight = height_cost_weight
        self._desired_height = desired_height
        set_desired_heading(self, desired_heading, init_heading_range)

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        # The torso's free joint: qpos[0:3] position, qpos[3:7] orientation (current after the step,
        # unlike data.xpos, which is one substep behind).
        velocity, info = step_along_direction(self, action)
        reward, terms = height_reward(self, velocity, self.data.qpos[2], action)
        terminated = self._terminate_when_unhealthy and not self.is_healthy
        info = {**info, "heading": quat_heading(self.data.qpos[3:7]), **terms}
        if self.render_mode == "human":
            self.render()
        return self._get_obs(), reward, bool(terminated), False, info

    def reset_model(self) -> np.ndarray:
        noise = self._reset_noise_scale
        qpos = self.init_qpos + self.np_random.uniform(low=-noise, high=noise, size=self.model.nq)
        qvel = self.init_qvel + noise * self.np_random.standard_normal(self.model.nv)
        rotated = np.zeros(4)
        yaw = quat_yaw_rotation(self.np_random.uniform(*self._init_heading_range))
        mujoco.mju_mulQuat(rotated, yaw, qpos[3:7])
        qpos[3:7] = rotated
        self.set_state(qpos, qvel)
        return self._get_obs()

    def _get_reset_info(self) -> dict[str, float]:
        return {
            **super()._get_reset_info(),
            "z_position": self.data.qpos[2],
            "heading": quat_heading(self.data.qpos[3:7]),
        }
