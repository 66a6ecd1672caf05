"""
Watch a trained policy (the paper's interactive tests).

Interactive, in the MuJoCo viewer (``mujoco.viewer``): push the body with Ctrl + right-drag on it,
twist it with Ctrl + left-drag; scripted ``--push`` / ``--turn`` perturbations apply as well::

    python -m simplepol_envs.play --model hopper.zip --env SimpleHopperDiverse-v0

Headless (``MUJOCO_GL=egl``), ``--out DIR`` records an mp4 with scripted perturbations (default: a 100 N push at
2 s, or a pi/2 turn at 2 s for a body that can turn)::

    MUJOCO_GL=egl python -m simplepol_envs.play --model hopper.zip --env SimpleHopperDiverse-v0 \\
        --out videos --push 150@2 --push -150@5

writes ``videos/play.mp4``.
"""

from __future__ import annotations

import argparse
import math
import os
import re
import sys
import time
from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np

import simplepol_envs
from simplepol_envs._utils import video_writer
from simplepol_envs.cli import (
    add_deprecated_alias,
    common_parser,
    deprecated,
    load_models,
    non_negative_float,
    output_file,
    parse_command_line,
    positive_float,
    positive_int,
)
from simplepol_envs.perturbations import PushPerturbation, TurnPerturbation, can_turn, checked_turn_angle
from simplepol_envs.rendering import TRACKING_CAMERA, make_render_env

#: A ``MAGNITUDE@TIME`` with a negative magnitude (``-150@5``, ``-1.57@3``), which argparse would take for an option.
NEGATIVE_EVENT = re.compile(r"-(\d+\.?\d*|\.\d+)(e[+-]?\d+)?@\S*", re.IGNORECASE)


def attach_negative_events(argv: Sequence[str], options: Sequence[str] = ("--push", "--turn")) -> list[str]:
    """
    Join ``--push -150@5`` into ``--push=-150@5``: argparse reads a value that starts with ``-`` as an option
    (it lets through plain negative numbers only), so a backward push written the natural way would stop it.

    :param argv: command-line arguments
    :param options: the options whose value may be a negative ``MAGNITUDE@TIME``
    :return: the arguments, with each such option and its value as one token
    """
    joined: list[str] = []
    tokens = list(argv)
    index = 0
    while index < len(tokens):
        token = tokens[index]
        if token == "--":
            joined += tokens[index:]
            break
        if token in options and index + 1 < len(tokens) and NEGATIVE_EVENT.fullmatch(tokens[index + 1]):
            joined.append(f"{token}={tokens[index + 1]}")
            index += 2
        else:
            joined.append(token)
            index += 1
    return joined


def parse_event(text: str) -> tuple[float, float]:
    """
    Parse a scripted perturbation ``MAGNITUDE@TIME`` (e.g. ``150@2.0``, ``-1.57@3``): a finite magnitude at a
    finite time >= 0 (s).

    :param text: the argument
    :return: ``(magnitude, time)``
    """
    try:
        magnitude, when = (float(part) for part in text.split("@"))
    except ValueError as error:
        raise argparse.ArgumentTypeError(f"expected MAGNITUDE@TIME such as 100@2.0, got {text!r}") from error
    if not math.isfinite(magnitude):
        raise argparse.ArgumentTypeError(f"the magnitude must be finite, got {text!r}")
    if not (math.isfinite(when) and when >= 0):
        raise argparse.ArgumentTypeError(f"the time must be a finite number of seconds >= 0, got {text!r}")
    return magnitude, when


def scripted_env(
    env: gym.Env,
    pushes: Sequence[tuple[float, float]] = (),
    turns: Sequence[tuple[float, float]] = (),
    push_duration: float = 0.5,
) -> gym.Env:
    """
    Wrap an env with a script of perturbations.

    :param env: the env
    :param pushes: ``(force N, start time s)`` pairs
    :param turns: ``(angle rad, time s)`` pairs
    :param push_duration: duration of each push (s)
    :return: the wrapped env
    """
    for magnitude, when in pushes:
        env = PushPerturbation(env, magnitude, start_time=when, duration=push_duration)
    for angle, when in turns:
        env = TurnPerturbation(env, angle, time=when)
    return env


def record(
    env: gym.Env,
    act: Callable[[Any], Any],
    path: str,
    n_steps: int | None = None,
    n_episodes: int = 1,
    seed: int = 0,
    target_fps: float = 30.0,
) -> int:
    """
    Run a policy and write an mp4 of it (the env must have ``render_mode="rgb_array"``).

    :param env: the (perturbed) env
    :param act: ``obs -> action``
    :param path: the video file
    :param n_steps: steps per episode at most (``None``: until the episode ends)
    :param n_episodes: number of episodes
    :param seed: seed of the first episode
    :param target_fps: frames are dropped to approach this rate while keeping real time
    :return: the number of frames written
    """
    render_fps = float(env.metadata.get("render_fps") or 1.0 / env.unwrapped.dt)
    every = max(1, round(render_fps / target_fps))
    frames = 0
    with video_writer(path, render_fps / every) as writer:
        for episode in range(n_episodes):
            obs, _ = env.reset(seed=seed + episode)
            writer.append_data(env.render())
            frames += 1
            step, done = 0, False
            while not done and (n_steps is None or step < n_steps):
                obs, _, terminated, truncated, _ = env.step(act(obs))
                done = terminated or truncated
                step += 1
                if step % every == 0:
                    writer.append_data(env.render())
                    frames += 1
    return frames


def view(env: gym.Env, act: Callable[[Any], Any], seed: int = 0, n_steps: int | None = None) -> None:
    """
    Run a policy in real time in the interactive MuJoCo viewer until its window is closed; an episode
    that ends starts again.

    :param env: the (perturbed) env, without render mode
    :param act: ``obs -> action``
    :param seed: seed of the first episode
    :param n_steps: steps per episode at most (``None``: until the episode ends)
    """
    import mujoco.viewer

    if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise RuntimeError("No display for the MuJoCo viewer; record a video headless with --out DIR")
    unwrapped = env.unwrapped
    obs, _ = env.reset(seed=seed)
    try:
        viewer = mujoco.viewer.launch_passive(unwrapped.model, unwrapped.data)
    except Exception as error:  # no display, or no GL
        raise RuntimeError(f"Cannot open the MuJoCo viewer ({error}); use --out DIR headless") from error
    episode, step = 0, 0
    with viewer:
        while viewer.is_running():
            started = time.perf_counter()
            obs, _, terminated, truncated, _ = env.step(act(obs))
            step += 1
            if terminated or truncated or (n_steps is not None and step >= n_steps):
                episode, step = episode + 1, 0
                obs, _ = env.reset(seed=seed + episode)
            viewer.sync()
            time.sleep(max(0.0, unwrapped.dt - (time.perf_counter() - started)))


def build_parser() -> argparse.ArgumentParser:
    """:return: the parser of ``simplepol play`` (the shared options: see :mod:`simplepol_envs.cli`)"""
    parser = argparse.ArgumentParser(
        prog="simplepol play",
        description="Watch a trained policy in the MuJoCo viewer, or record it headless into --out.",
        parents=[common_parser(episodes=1, name="play")],
    )
    parser.add_argument(
        "--record", metavar="OUT.mp4", help="deprecated: --out DIR records <out>/<name>.mp4 (this writes OUT.mp4)"
    )
    parser.add_argument(
        "--push", type=parse_event, action="append", default=[], metavar="FORCE@TIME", help="e.g. 150@2 or -150@5"
    )
    parser.add_argument(
        "--turn", type=parse_event, action="append", default=[], metavar="ANGLE@TIME", help="e.g. 1.57@2 or -1.57@2"
    )
    parser.add_argument("--push-duration", type=non_negative_float, default=0.5, help="duration of each push (s)")
    parser.add_argument("--no-perturbation", action="store_true", help="record without the default script")
    parser.add_argument("--max-episode-steps", type=positive_int, metavar="STEPS", help="steps per episode at most")
    add_deprecated_alias(parser, "--steps", "--max-episode-steps", type=positive_int)
    parser.add_argument("--stochastic", action="store_true", help="sample actions instead of the mean")
    parser.add_argument("--width", type=positive_int, default=480)
    parser.add_argument("--height", type=positive_int, default=480)
    parser.add_argument("--fps", type=positive_float, default=30.0, help="approximate video frame rate")
    parser.add_argument(
        "--camera",
        default=None,
        help=f"MuJoCo camera of the recording (default: the model's {TRACKING_CAMERA!r} camera, which follows the "
        "body, where it has one, else the env's default view)",
    )
    return parser


def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    """
    Command-line arguments of ``python -m simplepol_envs.play`` (the shared ones: see :mod:`simplepol_envs.cli`).

    :param argv: arguments (``None``: ``sys.argv``)
    :return: the parsed arguments; ``mp4`` is the video to record (``None``: the interactive viewer)
    """
    parser = build_parser()
    args = parse_command_line(parser, attach_negative_events(sys.argv[1:] if argv is None else argv))
    try:
        args.turn = [(checked_turn_angle(angle), when) for angle, when in args.turn]
    except ValueError as error:
        parser.error(f"argument --turn: {error}")
    if args.record is not None:
        if args.out is not None:
            parser.error("argument --record: give --out DIR alone (--record FILE is its deprecated spelling)")
        deprecated(f"--record {args.record}", "--out DIR (it records <out>/<name>.mp4)")
        args.mp4 = args.record
    else:
        args.mp4 = output_file(args.out, args.name, ".mp4")
    return args


def main(argv: Sequence[str] | None = None) -> None:
    """
    Entry point of ``python -m simplepol_envs.play`` and ``simplepol-play``.

    :param argv: command-line arguments (``None``: ``sys.argv``)
    """
    import torch

    torch.set_num_threads(1)
    args = parse_args(argv)

    def make_env() -> gym.Env:
        if args.mp4:
            return make_render_env(args.env, args.width, args.height, args.camera, **args.env_kwargs)
        return simplepol_envs.make(args.env, **args.env_kwargs)

    ((_, loaded),) = load_models(args, make_env)
    env = loaded.env
    act = loaded.policy(deterministic=not args.stochastic)

    pushes, turns = args.push, args.turn
    if args.mp4 and not (pushes or turns or args.no_perturbation):
        pushes, turns = ([], [(np.pi / 2, 2.0)]) if can_turn(env) else ([(100.0, 2.0)], [])
    if args.max_episode_steps is not None:
        length = args.max_episode_steps * env.unwrapped.dt
        events = [("push", when) for _, when in pushes] + [("turn", when) for _, when in turns]
        late = [f"{name} at {when:g} s" for name, when in events if when >= length]
        if late:
            raise ValueError(
                f"--max-episode-steps {args.max_episode_steps} ends an episode after {length:g} s, before the "
                f"{', '.join(late)}: "
                "raise --max-episode-steps or move the perturbation earlier"
            )
    env = scripted_env(env, pushes, turns, args.push_duration)
    if args.mp4:
        frames = record(env, act, args.mp4, args.max_episode_steps, args.episodes, args.seed, args.fps)
        print(f"wrote {args.mp4} ({frames} frames; pushes {pushes}, turns {turns})")
    else:
        view(env, act, args.seed, args.max_episode_steps)
    env.close()


if __name__ == "__main__":
    main()
