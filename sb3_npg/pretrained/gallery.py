"""
The gallery of the shipped policies: a filmstrip per policy of a Diverse task (:mod:`simplepol_envs.filmstrip`'s
functions; from a lying start where the task has them, else from one of the env's own starts) and the README's table
of their figures (the turn-back's column only once a policy has one), written between the marker comments
:data:`BEGIN` and :data:`END`.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import simplepol_envs
from sb3_npg.pretrained.catalog import PretrainedPolicy, TurnBack
from sb3_npg.pretrained.measure import GETUP_CONFIGURATION, TURN_CONFIGURATION, TURN_TIME

#: The README's table is the text between these two lines.
BEGIN = "<!-- pretrained:begin -->"
END = "<!-- pretrained:end -->"
#: The filmstrip: frames, steps between two of them and their size in pixels (``simplepol-filmstrip``'s defaults).
FRAMES, EVERY, WIDTH, HEIGHT = 8, 25, 240, 240


def image_name(entry: PretrainedPolicy) -> str:
    """:return: the file name of an entry's filmstrip (``SimpleHopperDiverse-v0_rff.png``)"""
    return Path(entry.file).with_suffix(".png").name


def filmstrip_start(entry: PretrainedPolicy) -> str | None:
    """
    :param entry: a catalog entry
    :return: the start its filmstrip is filmed from (a ``--start`` of ``simplepol-filmstrip``): ``"lying"`` for a
        policy with get-up figures, ``"any"`` (the env's own starts) for another policy of a Diverse task; ``None``
        (no filmstrip) for the others
    """
    try:
        _, configuration = simplepol_envs.split_env_id(entry.env_id)
    except ValueError:
        return None
    if configuration != GETUP_CONFIGURATION:
        return None
    return "lying" if entry.getup is not None else "any"


def _caption(entry: PretrainedPolicy) -> str:
    start = "a lying start" if filmstrip_start(entry) == "lying" else "a start of the env"
    return f"{entry.env_id}, {entry.policy} policy (seed {entry.seed}): from {start}"


def check_rendering(env_id: str) -> None:
    """
    Render one frame of an env, so that a machine that cannot render says so before the gallery measures anything.

    :param env_id: the env id
    :raise RuntimeError: naming MuJoCo's error and ``MUJOCO_GL``, when no OpenGL context can be made
    """
    from simplepol_envs.rendering import make_render_env

    env = make_render_env(env_id, WIDTH, HEIGHT, None)
    try:
        env.reset(seed=0)
        env.render()
    except Exception as error:  # mujoco.FatalError, GLFW's errors, ...: whichever the OpenGL backend raises
        raise RuntimeError(
            f"cannot render {env_id} for the filmstrips ({type(error).__name__}: {error}); on a machine without a "
            "display, set MUJOCO_GL=egl (or osmesa)"
        ) from error
    finally:
        env.close()


def write_filmstrip(model: Any, entry: PretrainedPolicy, path: Path) -> None:
    """
    Film one episode of a policy (reset seed 0, mean actions) from its :func:`filmstrip_start` and write its
    filmstrip.

    :param model: the model (``predict`` on raw observations)
    :param entry: its catalog entry (one with a filmstrip start)
    :param path: the PNG
    """
    from simplepol_envs.filmstrip import STARTS, record_episode, save_filmstrip
    from simplepol_envs.loading import policy_fn
    from simplepol_envs.rendering import make_render_env

    start = filmstrip_start(entry)
    if start is None:
        raise ValueError(f"{entry.env_id} is not a {GETUP_CONFIGURATION} task: its policies get no filmstrip")
    env = make_render_env(entry.env_id, WIDTH, HEIGHT, None, **STARTS[start])
    try:
        strip = record_episode(env, policy_fn(model, None, deterministic=True), FRAMES, EVERY, seed=0)
    finally:
        env.close()
    save_filmstrip(strip, str(path), title=_caption(entry))


def _number(value: float, text: str) -> str:
    return "n/a" if math.isnan(value) else text


def angle_text(angle: float) -> str:
    """:return: an angle as a fraction of pi where it is one (``pi/2``), else in radians (``1.2 rad``)"""
    for denominator in range(1, 13):
        if math.isclose(angle * denominator, math.pi):
            return "pi" if denominator == 1 else f"pi/{denominator}"
    return f"{angle:.3g} rad"


def turned(turn: TurnBack) -> str:
    """
    :return: how far a policy goes after a turn, against unturned (``92% of unturned (143 m)``; ``n/a (unturned:
        -1 m)`` for one that does not go forward unturned)
    """
    if math.isnan(turn.ratio):
        return f"n/a (unturned: {turn.distance_unturned:.0f} m)"
    return f"{turn.ratio:.0%} of unturned ({turn.distance_unturned:.0f} m)"


def markdown(entries: Sequence[PretrainedPolicy], images: Mapping[tuple[str, str], str]) -> str:
    """
    :param entries: the shipped policies
    :param images: ``(env_id, policy)`` -> the path of its filmstrip relative to the README, for those that have one
    :return: the README's gallery: the table of figures, how each was trained, the filmstrips; the turn-back's column
        only where a policy has one
    """
    turns = [entry.turn for entry in entries if entry.turn is not None]
    angles = "/".join(sorted({angle_text(turn.angle) for turn in turns}))
    header = (
        "| env | policy | load | return (mean actions) | up within 2 s of a lying start | time to get up "
        "| speed once up | speed from standing |"
    )
    lines = [
        header + (f" after a +-{angles} turn |" if turns else ""),
        "|---|---|---|---|---|---|---|---|" + ("---|" if turns else ""),
    ]
    for entry in entries:
        evaluation, getup = entry.evaluation, entry.getup
        call = f'`load("{entry.env_id}", policy="{entry.policy}")`'
        row = [entry.env_id, entry.policy, call, f"{evaluation.return_mean:.0f} +- {evaluation.return_std:.0f}"]
        if getup is None:
            row += ["", "", "", ""]
        else:
            row += [
                _number(getup.up_share, f"{getup.up_share:.0%}"),
                _number(getup.time_to_up, f"{getup.time_to_up:.2f} s"),
                _number(getup.speed_after_up, f"{getup.speed_after_up:.2f} m/s"),
                _number(getup.speed_standing, f"{getup.speed_standing:.2f} m/s"),
            ]
        if turns:
            row.append("" if entry.turn is None else turned(entry.turn))
        lines.append("| " + " | ".join(row) + " |")
    lines.append("")
    episodes = sorted({entry.evaluation.episodes for entry in entries})
    starts = sorted({entry.getup.episodes for entry in entries if entry.getup is not None})
    note = f"Return: {'/'.join(map(str, episodes))} episodes of the registered env (reset seeds 0, 1, ...)"
    if starts:
        counts = "/".join(map(str, starts))
        note += f"; get-up: `python -m simplepol_envs.getup`, {counts} lying and as many standing starts"
    if turns:
        counts = "/".join(map(str, sorted({turn.episodes for turn in turns})))
        seeds = "/".join(map(str, sorted({turn.seed for turn in turns})))
        note += (
            f"; turn: Figure 5's turn test (`python -m simplepol_envs.robustness`) on the task's "
            f"{TURN_CONFIGURATION} configuration, its heading turned at {TURN_TIME:g} s, distance along +x over the "
            f"episode, {counts} episodes per angle (reset seeds from {seeds})"
        )
    lines += [note + ". Trained by:", ""]
    for entry in entries:
        lines.append(
            f"- {entry.env_id} {entry.policy}: seed {entry.seed}, {entry.steps:,} steps, commit {entry.commit}: "
            f"`{entry.command}`"
        )
    for entry in entries:
        image = images.get((entry.env_id, entry.policy))
        if image is not None:
            lines += ["", f"![{_caption(entry)}]({image})"]
    return "\n".join(lines)


def replace_between_markers(text: str, block: str, where: str = "README") -> str:
    """
    :param text: the README
    :param block: what goes between the markers
    :param where: the file, for the error
    :return: the README with the text between :data:`BEGIN` and :data:`END` replaced by ``block``
    :raise ValueError: when the README has not one of each marker, in that order, each on its own line
    """
    lines = text.split("\n")
    begins = [index for index, line in enumerate(lines) if line.strip() == BEGIN]
    ends = [index for index, line in enumerate(lines) if line.strip() == END]
    if len(begins) != 1 or len(ends) != 1 or begins[0] > ends[0]:
        raise ValueError(
            f"{where} must hold one line {BEGIN} and, after it, one line {END} (the gallery goes between them); "
            f"found {len(begins)} and {len(ends)}"
        )
    return "\n".join([*lines[: begins[0] + 1], block, *lines[ends[0] :]])


def relative_image(png: Path, readme: Path) -> str:
    """:return: the path of ``png`` as the README links it (relative to its folder, with ``/``)"""
    return Path(os.path.relpath(png.resolve(), readme.resolve().parent)).as_posix()
