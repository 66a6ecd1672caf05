"""Modified Walker2d (paper Section 4, Table 3): walk forward, get up when lying on the ground."""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.envs.mujoco.walker2d_v5 import DEFAULT_CAMERA_CONFIG, Walker2dEnv

from simplepol_envs._planar import PlanarGetUpMixin


class SimpleWalker2dEnv(PlanarGetUpMixin, Walker2dEnv):
    r"""
    ## Description
    The stock `Walker2d-v5` body made weaker (`assets/simple_walker2d.xml`, see the package README),
    with the reward of Table 3 of Rajeswaran et al. (2017) and, by default, no termination and a share
    of episodes that start lying on the ground, so that a policy must learn to get up as well as to
    walk. The registered ids `SimpleWalkerDiverse-v0`, `SimpleWalkerPeaked-v0` and
    `SimpleWalkerTerminate-v0` differ only in `prone_fraction`, `terminate_when_unhealthy` and
    `healthy_reward`.

    ## Action Space
    `Box(-1, 1, (6,), float32)`: torques on the right then left thigh, leg and foot hinges (as
    `Walker2d-v5`, times the model's gear of 60 N m).

    ## Observation Space
    Unchanged from `Walker2d-v5`: `Box(-Inf, Inf, (17,), float64)`.

    | Num   | Observation                                                               | Unit       |
    |-------|---------------------------------------------------------------------------|------------|
    | 0     | z-coordinate of the torso (`rootz`)                                       | m          |
    | 1     | pitch of the torso (`rooty`)                                              | rad        |
    | 2-7   | right thigh, leg, foot and left thigh, leg, foot hinge angles             | rad        |
    | 8-16  | velocities of rootx, rootz, rooty and the 6 hinges, clipped to [-10, 10]  | m/s, rad/s |

    ## Rewards
    $r = v_x - w_h (p_z - p_z^{des})^2 - w_c \|a\|^2$, where $v_x$ is the torso's forward velocity
    over the step, $p_z$ the torso height after it, and by default $w_h = 3$, $p_z^{des} = 1.25$
    (standing height) and $w_c = 0.1$. With `healthy_reward` $= b > 0$ (the `Terminate` id: $b = 1$,
    `Walker2d-v5`'s value) each step on which the body is healthy (the stock rule under Episode End) also
    pays $b$, so that ending an episode early is not a way to stop paying the costs. `info` carries
    `reward_forward` ($v_x$), `reward_height` ($-w_h (p_z - p_z^{des})^2$), `reward_ctrl`
    ($-w_c\|a\|^2$), `reward_survive` ($b$ when healthy, else 0), `x_position`, `y_position`,
    `z_position` and `x_velocity`.

    ## Starting State
    With probability `1 - prone_fraction`: the stock standing pose plus
    $\mathcal{U}[-\epsilon, \epsilon]$ noise on qpos and qvel ($\epsilon$ = `reset_noise_scale`).
    With probability `prone_fraction`: the same, then the torso pitched by $\pm\mathcal{U}$(`prone_pitch_range`)
    (forwards or backwards), the hinges moved by $\mathcal{U}[-$`prone_joint_noise`$, $`prone_joint_noise`$]$
    inside their limits, and the body lowered until its lowest point is `prone_clearance` above the floor.

    ## Episode End
    ### Termination
    Only when `terminate_when_unhealthy=True` (default `False`): the stock `Walker2d-v5` rule (torso
    height in `healthy_z_range` and pitch in `healthy_angle_range`).
    ### Truncation
    1000 steps (8 s) for the registered ids.

    ## Arguments
    | Parameter                  | Type  | Default                 | Description                                    |
    |----------------------------|-------|-------------------------|------------------------------------------------|
    | `xml_file`                 | str   | `"simple_walker2d.xml"` | model; `"walker2d_v5.xml"`: stock physics      |
    | `forward_reward_weight`    | float | `1.0`                   | weight of $v_x$                                |
    | `height_cost_weight`       | float | `3.0`                   | $w_h$                                          |
    | `desired_height`           | float | `1.25`                  | $p_z^{des}$ (m)                                |
    | `ctrl_cost_weight`         | float | `0.1`                   | $w_c$                                          |
    | `healthy_reward`           | float | `0.0`                   | bonus per healthy step (`Terminate` id: `1.0`) |
    | `terminate_when_unhealthy` | bool  | `False`                 | stock healthy-termination rule                 |
    | `reset_noise_scale`        | float | `5e-3`                  | stock noise on every start                     |
    | `prone_fraction`           | float | `0.5`                   | share of episodes starting on the ground       |
    | `prone_pitch_range`        | tuple | `(1.3, 1.6)`            | absolute torso pitch of a lying start (rad)    |
    | `prone_joint_noise`        | float | `0.3`                   | hinge noise of a lying start (rad)             |
    | `prone_clearance`          | float | `0.01`                  | gap under the lowest point of a lying start (m)|

    The remaining arguments (`frame_skip`, `healthy_*_range`, `exclude_current_positions_from_observation`,
    rendering options) are those of `Walker2d-v5`.
    """

    def __init__(
        self,
        xml_file: str = "simple_walker2d.xml",
        frame_skip: int = 4,
        default_camera_config: dict[str, float | np.ndarray] = DEFAULT_CAMERA_CONFIG,
        forward_reward_weight: float = 1.0,
        height_cost_weight: float = 3.0,
        desired_height: float = 1.25,
        ctrl_cost_weight: float = 0.1,
        healthy_reward: float = 0.0,
        terminate_when_unhealthy: bool = False,
        healthy_z_range: tuple[float, float] = (0.8, 2.0),
        healthy_angle_range: tuple[float, float] = (-1.0, 1.0),
        reset_noise_scale: float = 5e-3,
        prone_fraction: float = 0.5,
        prone_pitch_range: tuple[float, float] = (1.3, 1.6),
        prone_joint_noise: float = 0.3,
        prone_clearance: float = 0.01,
        exclude_current_positions_from_observation: bool = True,
        **kwargs: Any,
    ):
        super().__init__(
            xml_file=xml_file,
            height_cost_weight=height_cost_weight,
            desired_height=desired_height,
            prone_fraction=prone_fraction,
            prone_pitch_range=prone_pitch_range,
            prone_joint_noise=prone_joint_noise,
            prone_clearance=prone_clearance,
            healthy_ranges={"healthy_z_range": healthy_z_range, "healthy_angle_range": healthy_angle_range},
            frame_skip=frame_skip,
            default_camera_config=default_camera_config,
            forward_reward_weight=forward_reward_weight,
            ctrl_cost_weight=ctrl_cost_weight,
            healthy_reward=healthy_reward,
            terminate_when_unhealthy=terminate_when_unhealthy,
            reset_noise_scale=reset_noise_scale,
            exclude_current_positions_from_observation=exclude_current_positions_from_observation,
            **kwargs,
        )
