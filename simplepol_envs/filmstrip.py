"""
The get-up sequence of a policy (the paper's Figure 2): one episode from a lying start, a row of its
frames every ``--every`` steps in one PNG, and optionally the episode as an mp4. Works with any
Stable-Baselines3 model (through ``model.predict``) and the VecNormalize statistics saved with it.

Headless (``MUJOCO_GL=egl``)::

    MUJOCO_GL=egl python -m simplepol_envs.filmstrip --model logs/npg/SimpleHopperDiverse-v0_1 \\
        --env SimpleHopperDiverse-v0 --out figures --name hopper_getup --video

writes ``figures/hopper_getup.png`` and ``figures/hopper_getup.mp4``.
"""

from __future__ import annotations

import argparse
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np

from simplepol_envs._utils import video_writer
from simplepol_envs.cli import (
    common_parser,
    deprecated,
    load_models,
    output_file,
    parse_command_line,
    positive_float,
    positive_int,
)
from simplepol_envs.extras import import_extra
from simplepol_envs.rendering import TRACKING_CAMERA, make_render_env

#: ``--start`` -> constructor arguments of the planar tasks (Hopper, Walker2d): a lying start of the Diverse
#: distribution, a standing one, or the env's own distribution.
STARTS: dict[str, dict[str, Any]] = {"lying": {"prone_fraction": 1.0}, "standing": {"prone_fraction": 0.0}, "any": {}}


@dataclass
class Filmstrip:
    """
    The frames of one episode picked for a filmstrip.

    :param steps: the step of each frame (0: the start)
    :param frames: the rendered frames, ``(height, width, 3)`` each
    :param dt: seconds per step
    :param heights: torso height after each step (``info["z_position"]``; empty when the env has none)
    :param video_frames: frames written to the video
    """

    steps: list[int] = field(default_factory=list)
    frames: list[np.ndarray] = field(default_factory=list)
    dt: float = 0.0
    heights: list[float] = field(default_factory=list)
    video_frames: int = 0

    @property
    def times(self) -> list[float]:
        """:return: the time of each frame (s)"""
        return [step * self.dt for step in self.steps]


def record_episode(
    env: gym.Env,
    act: Callable[[Any], Any],
    n_frames: int = 8,
    every: int = 25,
    seed: int = 0,
    video: str | None = None,
    video_steps: int | None = None,
    target_fps: float = 30.0,
    up_height: float | None = None,
) -> Filmstrip:
    """
    Run one episode and keep a frame every ``every`` steps (``env`` must have ``render_mode="rgb_array"``), and one
    at the first step the torso is above ``up_height`` within the strip's span, so that the strip shows the moment
    :func:`up_time` reports.

    :param env: the env
    :param act: ``obs -> action``
    :param n_frames: frames of the filmstrip (the first is the start)
    :param every: steps between two filmstrip frames
    :param seed: seed of the episode
    :param video: also write the episode to this mp4 (``None``: no video)
    :param video_steps: steps in the video (default: up to the last filmstrip frame)
    :param target_fps: video frames are dropped to approach this rate while keeping real time
    :param up_height: the torso height that counts as up (``None``: no frame added for it)
    :return: the frames; fewer than ``n_frames`` when the episode ends first, one more when the torso rises above
        ``up_height`` between two of them
    """
    if n_frames < 1 or every < 1:
        raise ValueError(f"n_frames and every must be at least 1, got {n_frames} and {every}")
    strip_steps = (n_frames - 1) * every
    n_steps = max(strip_steps, video_steps or 0) if video else strip_steps
    strip = Filmstrip(dt=float(env.unwrapped.dt))
    writer, video_every = None, 1
    if video is not None:
        render_fps = float(env.metadata.get("render_fps") or 1.0 / strip.dt)
        video_every = max(1, round(render_fps / target_fps))
        writer = video_writer(video, render_fps / video_every)
    try:
        obs, _ = env.reset(seed=seed)
        step, done, risen = 0, False, False
        while True:
            rises = up_height is not None and not risen and bool(strip.heights) and strip.heights[-1] > up_height
            risen = risen or rises
            in_strip = step <= strip_steps and (step % every == 0 or rises)
            in_video = writer is not None and step <= (video_steps or strip_steps) and step % video_every == 0
            if in_strip or in_video:
                frame = env.render()
                if in_strip:
                    strip.steps.append(step)
                    strip.frames.append(frame)
                if in_video:
                    writer.append_data(frame)
                    strip.video_frames += 1
            if done or step >= n_steps:
                break
            obs, _, terminated, truncated, info = env.step(act(obs))
            if "z_position" in info:
                strip.heights.append(float(info["z_position"]))
            done = terminated or truncated
            step += 1
    finally:
        if writer is not None:
            writer.close()
    return strip


def up_time(strip: Filmstrip, height: float) -> float | None:
    """
    :param strip: a recorded episode
    :param height: the torso height that counts as up (e.g. the stock healthy height)
    :return: the first time (s) the torso was above ``height``, or ``None``
    """
    above = np.flatnonzero(np.asarray(strip.heights) > height)
    return float((above[0] + 1) * strip.dt) if above.size else None


def save_filmstrip(strip: Filmstrip, path: str, title: str | None = None, dpi: int = 100) -> None:
    """
    Write the frames side by side in one PNG, each labelled with its time.

    :param strip: the frames
    :param path: the image file
    :param title: a title above the row
    :param dpi: resolution (a frame is shown at its pixel size at this dpi)
    """
    matplotlib = import_extra("matplotlib", "plots", "the filmstrip")

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if not strip.frames:
        raise ValueError("No frames to draw")
    height, width = strip.frames[0].shape[:2]
    n = len(strip.frames)
    extra = 0.35 + (0.3 if title else 0.0)
    figure, axes = plt.subplots(1, n, figsize=(n * width / dpi, height / dpi + extra), squeeze=False)
    for axis, frame, when in zip(axes[0], strip.frames, strip.times, strict=True):
        axis.imshow(frame)
        axis.set_title(f"{when:.2f} s", fontsize=9)
        axis.axis("off")
    if title:
        figure.suptitle(title, fontsize=10)
    figure.tight_layout(pad=0.2)
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    figure.savefig(path, dpi=dpi)
    plt.close(figure)


def build_parser() -> argparse.ArgumentParser:
    """:return: the parser of ``simplepol filmstrip`` (the shared options: see :mod:`simplepol_envs.cli`)"""
    parser = argparse.ArgumentParser(
        prog="simplepol filmstrip",
        description="A row of frames of one episode from a lying start (the paper's Figure 2), and an mp4 of it.",
        parents=[common_parser(episodes=None, out=".", name="filmstrip")],
    )
    parser.add_argument(
        "--video",
        nargs="?",
        const="",
        metavar="OUT.mp4",
        help="also write the episode as <out>/<name>.mp4 (a file named here: deprecated)",
    )
    parser.add_argument("--video-steps", type=positive_int, help="steps in the video (default: to the last frame)")
    parser.add_argument(
        "--start",
        choices=sorted(STARTS),
        default="lying",
        help="lying or standing start of the Hopper/Walker tasks, or the env's own (default: lying)",
    )
    parser.add_argument("--frames", type=positive_int, default=8, help="frames in the filmstrip (default: 8)")
    parser.add_argument("--every", type=positive_int, default=25, help="steps between two frames (default: 25)")
    parser.add_argument("--stochastic", action="store_true", help="sample actions instead of the mean")
    parser.add_argument("--width", type=positive_int, default=240)
    parser.add_argument("--height", type=positive_int, default=240)
    parser.add_argument("--fps", type=positive_float, default=30.0, help="approximate video frame rate")
    parser.add_argument("--title", help="title above the filmstrip")
    parser.add_argument(
        "--camera",
        default=None,
        help=f"MuJoCo camera to film with (default: the model's {TRACKING_CAMERA!r} camera, which follows the body, "
        "where it has one, else the env's default view)",
    )
    return parser


def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    """
    Command-line arguments of ``python -m simplepol_envs.filmstrip`` (the shared ones: see :mod:`simplepol_envs.cli`).

    :param argv: arguments (``None``: ``sys.argv``)
    :return: the parsed arguments; ``png`` and ``mp4`` are the files to write (``mp4``: ``None`` without ``--video``)
    """
    parser = build_parser()
    args = parse_command_line(parser, argv)
    args.png = output_file(args.out, args.name, ".png")
    args.mp4 = None
    if args.video:
        deprecated(f"--video {args.video} (a file)", "--video (it writes <out>/<name>.mp4)")
        args.mp4 = args.video
    elif args.video is not None:
        args.mp4 = os.path.splitext(args.png)[0] + ".mp4"
    if args.start != "any" and "prone_fraction" in args.env_kwargs:
        parser.error(f"argument --env-kwargs: prone_fraction is set by --start {args.start} (use --start any)")
    return args


def main(argv: Sequence[str] | None = None) -> None:
    """
    Entry point of ``python -m simplepol_envs.filmstrip`` and ``simplepol-filmstrip``.

    :param argv: command-line arguments (``None``: ``sys.argv``)
    """
    import torch

    torch.set_num_threads(1)
    args = parse_args(argv)

    def make_env() -> gym.Env:
        try:
            return make_render_env(
                args.env, args.width, args.height, args.camera, **args.env_kwargs, **STARTS[args.start]
            )
        except TypeError as error:
            raise ValueError(f"{args.env} has no lying or standing starts; use --start any ({error})") from error

    ((_, loaded),) = load_models(args, make_env)
    env = loaded.env
    act = loaded.policy(deterministic=not args.stochastic)
    healthy_z = getattr(env.unwrapped, "_healthy_z_range", None)
    up_height = None if healthy_z is None else healthy_z[0]
    strip = record_episode(
        env,
        act,
        args.frames,
        args.every,
        args.seed,
        args.mp4,
        args.video_steps,
        target_fps=args.fps,
        up_height=up_height,
    )
    save_filmstrip(strip, args.png, title=args.title)
    message = f"wrote {args.png} ({len(strip.frames)} frames, every {args.every * strip.dt:.3f} s"
    message += f"; VecNormalize {loaded.statistics})" if loaded.statistics else "; no VecNormalize)"
    if healthy_z is not None:
        when = up_time(strip, healthy_z[0])
        message += f"; torso above {healthy_z[0]} m " + (f"at {when:.2f} s" if when is not None else "never")
    if args.mp4:
        message += f"; wrote {args.mp4} ({strip.video_frames} frames)"
    print(message)
    env.close()


if __name__ == "__main__":
    main()
