"""
Robustness evaluation (paper Section 4, Figure 5): distance travelled by a trained policy under a
sweep of perturbation magnitudes, several episodes each, as CSV tables and a plot.

Example::

    python -m simplepol_envs.robustness --env SimpleHopperPeaked-v0 \\
        --model diverse.zip peaked.zip terminate.zip --label Diverse Peaked Terminate \\
        --magnitudes -150 -100 -50 0 50 100 150 --episodes 5 --out results/robustness

Evaluating all training configurations on the same env id with the same seeds starts every policy
from the same positions and velocities, as in Figure 5.
"""

from __future__ import annotations

import argparse
import math
import os
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import gymnasium as gym
import mujoco
import numpy as np
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.vec_env import VecNormalize

import simplepol_envs
from simplepol_envs._utils import forward_direction, is_number, torso_id
from simplepol_envs.cli import (
    DeprecatedAlias,
    add_deprecated_alias,
    common_parser,
    finite_float,
    load_models,
    parse_command_line,
    per_model,
    positive_int,
)
from simplepol_envs.extras import import_extra
from simplepol_envs.loading import check_spaces, policy_fn
from simplepol_envs.perturbations import PushPerturbation, TurnPerturbation, can_turn
from simplepol_envs.zoo_runs import zoo_run

pd = import_extra("pandas", "plots", "the robustness evaluation")

if TYPE_CHECKING:
    from matplotlib.figure import Figure

DEFAULT_PUSHES = (-150.0, -100.0, -50.0, 0.0, 50.0, 100.0, 150.0)
DEFAULT_TURNS = tuple(np.round(np.linspace(-np.pi / 2, np.pi / 2, 7), 6))


def _torso_xy(env: gym.Env) -> np.ndarray:
    unwrapped = env.unwrapped
    mujoco.mj_kinematics(unwrapped.model, unwrapped.data)  # xpos is one substep behind qpos after a step
    return unwrapped.data.xpos[torso_id(unwrapped.model), :2].copy()


def evaluate_robustness(
    model: BaseAlgorithm,
    env_id: str,
    magnitudes: Sequence[float] | None = None,
    perturbation: str = "auto",
    n_episodes: int = 5,
    perturb_time: float = 2.0,
    duration: float = 0.5,
    seed: int = 0,
    vec_normalize: VecNormalize | None = None,
    deterministic: bool = True,
    env_kwargs: dict[str, Any] | None = None,
    max_steps: int | None = None,
) -> pd.DataFrame:
    """
    Run ``model`` under each perturbation magnitude for ``n_episodes`` episodes (episode ``i`` is
    reset with seed ``seed + i`` for every magnitude, so all runs start alike).

    The distance travelled is the torso's displacement along the task's direction of movement
    (``desired_direction``, +x for Hopper and Walker) from reset to the episode's end.

    :param model: any SB3 model (only ``predict`` is used)
    :param env_id: gymnasium id of the evaluation env
    :param magnitudes: push forces (N) or turn angles (rad, in [-pi/2, pi/2]); ``None`` uses
        :data:`DEFAULT_PUSHES` or :data:`DEFAULT_TURNS`
    :param perturbation: ``"push"``, ``"turn"`` or ``"auto"`` (turn when the body can turn)
    :param n_episodes: episodes per magnitude
    :param perturb_time: when the perturbation starts (s of simulated time)
    :param duration: length of a push (s)
    :param seed: seed of the first episode
    :param vec_normalize: observation statistics the model was trained with, or ``None``
    :param deterministic: use the policy's mean action
    :param env_kwargs: extra ``gym.make`` arguments
    :param max_steps: cut episodes after this many steps (``None``: the env's time limit)
    :return: one row per episode: ``perturbation``, ``magnitude``, ``episode``, ``seed``,
        ``distance``, ``return``, ``length``, ``terminated`` and ``perturbed`` (whether the episode
        lasted past the perturbation time)
    """
    if n_episodes < 1:
        raise ValueError(f"n_episodes must be at least 1, got {n_episodes}")
    if not (is_number(duration) and np.isfinite(duration) and duration >= 0):
        raise ValueError(f"Push duration must be non-negative and finite (s), got duration={duration!r}")
    if not (is_number(perturb_time) and np.isfinite(perturb_time) and perturb_time >= 0):
        raise ValueError(f"Perturbation time must be non-negative and finite (s), got perturb_time={perturb_time!r}")
    if perturbation not in ("auto", "push", "turn"):
        raise ValueError(f"Unknown perturbation {perturbation!r}: expected 'push', 'turn' or 'auto'")
    env = simplepol_envs.make(env_id, **(env_kwargs or {}))
    check_spaces(model, env, env_name=env_id)
    if perturbation == "auto":
        perturbation = "turn" if can_turn(env) else "push"
    if magnitudes is None:
        magnitudes = DEFAULT_TURNS if perturbation == "turn" else DEFAULT_PUSHES
    act = policy_fn(model, vec_normalize, deterministic)
    direction = forward_direction(env)

    rows = []
    for magnitude in magnitudes:
        if perturbation == "turn":
            perturbed = TurnPerturbation(env, magnitude, time=perturb_time)
        else:
            perturbed = PushPerturbation(env, magnitude, start_time=perturb_time, duration=duration)
        for episode in range(n_episodes):
            obs, _ = perturbed.reset(seed=seed + episode)
            start = _torso_xy(env)
            episode_return, length, terminated, truncated = 0.0, 0, False, False
            while not (terminated or truncated) and (max_steps is None or length < max_steps):
                obs, reward, terminated, truncated, _ = perturbed.step(act(obs))
                episode_return += float(reward)
                length += 1
            rows.append(
                {
                    "perturbation": perturbation,
                    "magnitude": float(magnitude),
                    "episode": episode,
                    "seed": seed + episode,
                    "distance": float((_torso_xy(env) - start) @ direction),
                    "return": episode_return,
                    "length": length,
                    "terminated": bool(terminated),
                    "perturbed": bool(env.unwrapped.data.time > perturb_time + 1e-9),
                }
            )
    env.close()
    return pd.DataFrame(rows)


def summarize(episodes: pd.DataFrame) -> pd.DataFrame:
    """
    Mean and spread of the distance travelled per magnitude (and per model when there is a
    ``model`` column).

    :param episodes: rows from :func:`evaluate_robustness`
    :return: one row per (model,) perturbation and magnitude
    """
    keys = [key for key in ("model", "perturbation", "magnitude") if key in episodes]
    grouped = episodes.groupby(keys, sort=False)
    summary = grouped["distance"].agg(
        distance_mean="mean", distance_std=lambda x: float(np.std(x)), distance_min="min", distance_max="max"
    )
    summary["return_mean"] = grouped["return"].mean()
    summary["length_mean"] = grouped["length"].mean()
    summary["terminated_share"] = grouped["terminated"].mean()
    summary["perturbed_share"] = grouped["perturbed"].mean()
    summary["episodes"] = grouped.size()
    return summary.reset_index()


#: The x axis labels by perturbation kind.
XLABELS = {"turn": "turn angle (rad)", "push": "push force (N)"}


def plot_robustness(
    summary: pd.DataFrame,
    path: str | None = None,
    title: str = "",
    xlabel: str | dict[str, str] | None = None,
    panels: Sequence[str] = (),
    lines: str = "model",
    panel_size: tuple[float, float] = (6.0, 4.0),
    legend_fontsize: float | None = None,
) -> Figure:
    """
    Distance travelled against perturbation magnitude (mean, with a +-1 std band), one line per value of the
    ``lines`` column (one line when there is no such column), in one panel or, with ``panels``, in one panel per
    combination of those columns (up to three a row, each titled by its values).

    :param summary: output of :func:`summarize`
    :param path: PNG file to write, or ``None``
    :param title: title of the single panel
    :param xlabel: the x axis label, or one per perturbation kind; ``None``: :data:`XLABELS`
    :param panels: the columns whose values make a panel (none: a single panel)
    :param lines: the column whose values make a line
    :param panel_size: width and height of a panel (inches)
    :param legend_fontsize: the legend's font size (``None``: matplotlib's)
    :return: the figure
    """
    figures = import_extra("matplotlib.figure", "plots", "the robustness plot")

    if panels:
        groups = list(summary.groupby(list(panels), sort=False)) if len(summary) else []
    else:
        groups = [((title,), summary)]
    labels = XLABELS if xlabel is None else xlabel
    columns = max(1, min(3, len(groups)))
    rows = max(1, math.ceil(len(groups) / columns))
    figure = figures.Figure(figsize=(panel_size[0] * columns, panel_size[1] * rows))
    axes = figure.subplots(rows, columns, squeeze=False)
    for axis, (key, group) in zip(axes.flat, groups, strict=False):
        for name, line in group.groupby(lines, sort=False) if lines in group else [("", group)]:
            line = line.sort_values("magnitude")
            x, mean, std = line["magnitude"], line["distance_mean"], line["distance_std"]
            axis.plot(x, mean, marker="o", label=str(name) or None)
            axis.fill_between(x, mean - std, mean + std, alpha=0.2)
        kind = group["perturbation"].iloc[0] if len(group) else "push"
        axis.set_xlabel(labels if isinstance(labels, str) else labels[kind])
        axis.set_ylabel("distance travelled (m)")
        axis.set_title(", ".join(str(value) for value in key))
        axis.grid(alpha=0.3)
        if lines in group:
            axis.legend(fontsize=legend_fontsize)
    for axis in list(axes.flat)[len(groups) :]:
        axis.set_visible(False)
    figure.tight_layout()
    if path is not None:
        figure.savefig(path, dpi=120)
    return figure


def model_label(model: str) -> str:
    """
    :param model: a ``--model`` argument
    :return: its name in the tables: ``<algo>/<env>_<n>`` for a zoo run folder, else the file name without ``.zip``
    """
    run = zoo_run(model) if os.path.isdir(model) else None
    if run is not None:
        return f"{run.algo}/{os.path.basename(run.folder)}"
    return os.path.splitext(os.path.basename(os.path.normpath(model)))[0]


def seconds(text: str) -> float:
    """
    An argparse ``type`` for a time: a finite number of seconds >= 0 (``nan`` would mean a push that never ends).

    :param text: the argument
    :return: the number
    """
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number of seconds, got {text!r}") from None
    if not (math.isfinite(value) and value >= 0):
        raise argparse.ArgumentTypeError(f"must be a finite number of seconds >= 0, got {text!r}")
    return value


def build_parser() -> argparse.ArgumentParser:
    """:return: the parser of ``simplepol robustness`` (the shared options: see :mod:`simplepol_envs.cli`)"""
    parser = argparse.ArgumentParser(
        prog="simplepol robustness",
        description="Distance travelled by trained policies under a sweep of pushes or turns (Figure 5).",
        parents=[common_parser(many_models=True, episodes=5, out="results/robustness")],
    )
    parser.add_argument("--label", nargs="+", help="name of each model in the table and plot")
    parser.add_argument("--perturbation", choices=("auto", "push", "turn"), default="auto")
    parser.add_argument("--magnitudes", nargs="+", type=finite_float, help="push forces (N) or turn angles (rad)")
    parser.add_argument("--time", type=seconds, default=2.0, help="perturbation start (s of simulated time)")
    parser.add_argument("--duration", type=seconds, default=0.5, help="push duration (s)")
    parser.add_argument("--max-episode-steps", type=positive_int, metavar="STEPS", help="steps per episode at most")
    add_deprecated_alias(parser, "--max-steps", "--max-episode-steps", type=positive_int)
    parser.add_argument("--stochastic", action="store_true", help="sample actions instead of the mean")
    parser.add_argument(
        "--out-dir", dest="out", action=DeprecatedAlias, new="--out", metavar="DIR", help="deprecated: --out"
    )
    return parser


def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    """
    Command-line arguments of ``python -m simplepol_envs.robustness`` (the shared ones: see :mod:`simplepol_envs.cli`).

    :param argv: arguments (``None``: ``sys.argv``)
    :return: the parsed arguments
    """
    parser = build_parser()
    return parse_command_line(parser, argv)


def run(argv: Sequence[str] | None = None) -> pd.DataFrame:
    """
    Run the evaluation and write ``<name>.csv`` (summary per magnitude), ``<name>_episodes.csv``
    and ``<name>.png`` (``<name>``: ``--name``, else the env id) in the ``--out`` folder.

    :param argv: command-line arguments (``None``: ``sys.argv``)
    :return: the summary table
    """
    import torch

    torch.set_num_threads(1)
    args = parse_args(argv)
    n_models = len(args.model)
    labels = per_model(args.label, n_models, "--label")
    labels = [label or model_label(given) for label, given in zip(labels, args.model, strict=True)]
    if len(set(labels)) < n_models:
        raise ValueError(f"Two models have the same label ({', '.join(labels)}): name them with --label")
    models = load_models(args)

    tables = []
    for label, (_, loaded) in zip(labels, models, strict=True):
        print(f"{label}: {loaded}")
        episodes = evaluate_robustness(
            loaded.model,
            args.env,
            magnitudes=args.magnitudes,
            perturbation=args.perturbation,
            n_episodes=args.episodes,
            perturb_time=args.time,
            duration=args.duration,
            seed=args.seed,
            vec_normalize=loaded.vec_normalize,
            deterministic=not args.stochastic,
            env_kwargs=args.env_kwargs,
            max_steps=args.max_episode_steps,
        )
        episodes.insert(0, "model", label)
        tables.append(episodes)
    episodes = pd.concat(tables, ignore_index=True)
    summary = summarize(episodes)
    if not episodes["perturbed"].all():
        print(f"warning: {int((~episodes['perturbed']).sum())} episode(s) ended before the perturbation at --time")

    os.makedirs(args.out, exist_ok=True)
    name = args.name or args.env.split(":")[-1]
    stem = os.path.join(args.out, name)
    episodes.to_csv(stem + "_episodes.csv", index=False)
    summary.to_csv(stem + ".csv", index=False)
    kind = summary["perturbation"].iloc[0]
    when = f"at t={args.time:g} s" + (f" for {args.duration:g} s" if kind == "push" else "")
    xlabel = ("turn angle (rad) " if kind == "turn" else "push force (N) ") + when
    plot_robustness(summary, stem + ".png", title=args.env, xlabel=xlabel)
    with pd.option_context("display.width", 120, "display.max_columns", 20):
        print(summary.round(3).to_string(index=False))
    print(f"wrote {stem}.csv, {stem}_episodes.csv and {stem}.png")
    return summary


def main(argv: Sequence[str] | None = None) -> None:
    """
    Entry point of ``python -m simplepol_envs.robustness`` and ``simplepol-robustness`` (see :func:`run`).

    :param argv: command-line arguments (``None``: ``sys.argv``)
    """
    run(argv)


if __name__ == "__main__":
    main()
