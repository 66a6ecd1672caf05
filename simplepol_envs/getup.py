"""
Get-up evaluation of a policy on the planar Diverse tasks (Hopper, Walker2d): from lying starts of
the Diverse distribution, the share of episodes in which it gets up within ``--within`` seconds,
how long that took and its forward speed once up; from standing starts, its forward speed; and the
ratio of the two speeds. Works with any Stable-Baselines3 model (through ``model.predict``) and the
VecNormalize statistics saved with it.

Example::

    python -m simplepol_envs.getup --env SimpleHopperDiverse-v0 \\
        --model logs/npg/SimpleHopperDiverse-v0_1 logs/ppo/SimpleHopperDiverse-v0_1 --episodes 20 --within 2 \\
        --out results/getup

writes the table to ``results/getup/getup.csv``.

"Up" means the torso height (``qpos[1]``) above the stock healthy height, the lower end of the env's
``healthy_z_range`` (0.7 m for the Hopper, 0.8 m for the Walker).
"""

from __future__ import annotations

import argparse
import math
import os
from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
from stable_baselines3.common.vec_env import VecNormalize

import simplepol_envs
from simplepol_envs.cli import common_parser, load_models, output_file, parse_command_line, positive_float, positive_int
from simplepol_envs.extras import import_extra
from simplepol_envs.loading import check_spaces, policy_fn

pd = import_extra("pandas", "plots", "the get-up evaluation")

#: start name -> constructor arguments of the planar tasks: lying starts of the Diverse distribution, standing ones.
STARTS: dict[str, dict[str, Any]] = {"lying": {"prone_fraction": 1.0}, "standing": {"prone_fraction": 0.0}}

#: columns of the summary table, one row per model
COLUMNS = ("model", "env", "episodes", "up_share", "time_to_up", "speed_after_up", "speed_standing", "ratio")


def healthy_height(env: gym.Env) -> float:
    """
    The torso height that counts as up: the lower end of the env's ``healthy_z_range``.

    :param env: a Hopper or Walker2d env (wrapped or not)
    :return: the height (m)
    """
    healthy_z = getattr(env.unwrapped, "_healthy_z_range", None)
    if healthy_z is None:
        raise ValueError(f"{env.spec.id if env.spec else env} has no healthy_z_range to tell when it is up")
    return float(healthy_z[0])


def make_env(env_id: str, start: str, env_kwargs: dict[str, Any] | None = None, **make_kwargs: Any) -> gym.Env:
    """
    The env with only lying or only standing starts.

    :param env_id: a planar Diverse id (``SimpleHopperDiverse-v0``, ``SimpleWalkerDiverse-v0``)
    :param start: ``"lying"`` or ``"standing"``
    :param env_kwargs: extra constructor arguments (not ``prone_fraction``)
    :param make_kwargs: ``gym.make`` arguments such as ``max_episode_steps``
    :return: the env
    """
    env_kwargs = dict(env_kwargs or {})
    if "prone_fraction" in env_kwargs:
        raise ValueError("prone_fraction is set by the evaluation (1 for lying starts, 0 for standing ones)")
    try:
        env = simplepol_envs.make(env_id, **env_kwargs, **make_kwargs, **STARTS[start])
    except TypeError as error:
        raise ValueError(
            f"{env_id} has no lying starts (prone_fraction); use a Hopper or Walker task ({error})"
        ) from error
    if env.spec is None or env.spec.max_episode_steps is None:
        env.close()
        raise ValueError(f"{env_id} has no time limit: pass max_episode_steps")
    return env


def run_episode(
    env: gym.Env, act: Callable[[Any], Any], seed: int, up_height: float, within: float | None = None
) -> dict[str, Any]:
    """
    One episode, reset with ``seed``: when the torso first rose above ``up_height`` and the x positions.

    :param env: the env
    :param act: ``obs -> action``
    :param seed: seed of the reset
    :param up_height: torso height that counts as up
    :param within: stop the episode when it is not up after this many seconds (``None``: never)
    :return: ``seed``, ``up`` (up within ``within``, or at all), ``time_to_up`` (s; NaN when not up),
        ``x_start``, ``x_up`` (x when it first got up; NaN when not), ``x_end``, ``length`` (steps),
        ``duration`` (s), ``speed`` ((x_end - x_start) / duration) and ``speed_after_up``
        ((x_end - x_up) / (duration - time_to_up); NaN when not up or up only at the last step)
    """
    unwrapped = env.unwrapped
    dt = float(unwrapped.dt)
    obs, _ = env.reset(seed=seed)
    data = unwrapped.data
    x_start = float(data.qpos[0])
    up_step = 0 if data.qpos[1] > up_height else None
    x_up = x_start if up_step == 0 else math.nan
    last_step = None if within is None else math.floor(within / dt + 1e-9)
    length, done = 0, False
    while not done:
        if up_step is None and last_step is not None and length >= last_step:
            break
        obs, _, terminated, truncated, _ = env.step(act(obs))
        length += 1
        done = terminated or truncated
        if up_step is None and data.qpos[1] > up_height:
            up_step, x_up = length, float(data.qpos[0])
    x_end = float(data.qpos[0])
    duration = length * dt
    up = up_step is not None
    time_to_up = up_step * dt if up else math.nan
    remaining = duration - time_to_up if up else 0.0
    return {
        "seed": seed,
        "up": up,
        "time_to_up": time_to_up,
        "x_start": x_start,
        "x_up": x_up,
        "x_end": x_end,
        "length": length,
        "duration": duration,
        "speed": (x_end - x_start) / duration if duration > 0 else math.nan,
        "speed_after_up": (x_end - x_up) / remaining if remaining > 0 else math.nan,
    }


def evaluate_getup(
    model: Any,
    env_id: str,
    n_episodes: int = 20,
    within: float = 2.0,
    seed: int = 0,
    vec_normalize: VecNormalize | None = None,
    deterministic: bool = True,
    env_kwargs: dict[str, Any] | None = None,
    max_episode_steps: int | None = None,
) -> pd.DataFrame:
    """
    Run ``n_episodes`` episodes from lying starts and as many from standing starts (episode ``i``
    of each reset with seed ``seed + i``). A lying episode not up after ``within`` seconds is
    stopped there; the others run to the time limit.

    :param model: any object with SB3's ``predict(obs, deterministic=...)``
    :param env_id: a planar Diverse id
    :param n_episodes: episodes per start
    :param within: seconds a lying start has to get up
    :param seed: seed of the first episode
    :param vec_normalize: observation statistics the model was trained with, or ``None``
    :param deterministic: use the policy's mean action
    :param env_kwargs: extra constructor arguments
    :param max_episode_steps: time limit (``None``: the registered one)
    :return: one row per episode: ``start`` (``lying`` or ``standing``), ``episode`` and the
        entries of :func:`run_episode`
    """
    if n_episodes < 1:
        raise ValueError(f"n_episodes must be at least 1, got {n_episodes}")
    if not within > 0:
        raise ValueError(f"within must be positive (seconds), got {within}")
    if max_episode_steps is not None and max_episode_steps < 1:
        raise ValueError(f"max_episode_steps must be at least 1, got {max_episode_steps}")
    make_kwargs = {} if max_episode_steps is None else {"max_episode_steps": max_episode_steps}
    act = policy_fn(model, vec_normalize, deterministic)
    rows = []
    for start in STARTS:
        env = make_env(env_id, start, env_kwargs, **make_kwargs)
        if hasattr(model, "observation_space"):
            check_spaces(model, env, env_name=env_id)
        up_height = healthy_height(env)
        for episode in range(n_episodes):
            row = run_episode(env, act, seed + episode, up_height, within if start == "lying" else None)
            rows.append({"start": start, "episode": episode, **row})
        env.close()
    return pd.DataFrame(rows)


def summarize(episodes: pd.DataFrame) -> dict[str, float]:
    """
    The goals measured by :func:`evaluate_getup`.

    :param episodes: its rows
    :return: ``episodes`` (per start), ``up_share`` (lying episodes up in time), ``time_to_up`` and
        ``speed_after_up`` (means over those), ``speed_standing`` (mean over standing episodes) and
        ``ratio`` (``speed_after_up / speed_standing``; NaN when either is NaN or the latter is 0)
    """
    lying = episodes[episodes["start"] == "lying"]
    standing = episodes[episodes["start"] == "standing"]
    up = lying[lying["up"].astype(bool)]
    speed_after_up = float(up["speed_after_up"].mean()) if len(up) else math.nan
    speed_standing = float(standing["speed"].mean()) if len(standing) else math.nan
    ratio = speed_after_up / speed_standing if speed_standing != 0 else math.nan
    return {
        "episodes": len(lying),
        "up_share": float(lying["up"].mean()) if len(lying) else math.nan,
        "time_to_up": float(up["time_to_up"].mean()) if len(up) else math.nan,
        "speed_after_up": speed_after_up,
        "speed_standing": speed_standing,
        "ratio": float(ratio),
    }


def format_table(table: pd.DataFrame) -> str:
    """
    :param table: the summary table
    :return: a markdown table when ``tabulate`` is installed, else the plain DataFrame text
    """
    try:
        return table.to_markdown(index=False, floatfmt=".3f")
    except ImportError:
        with pd.option_context("display.width", 200, "display.max_columns", 20):
            return table.round(3).to_string(index=False)


def build_parser() -> argparse.ArgumentParser:
    """:return: the parser of ``simplepol getup`` (the shared options: see :mod:`simplepol_envs.cli`)"""
    parser = argparse.ArgumentParser(
        prog="simplepol getup",
        description="Share of lying starts a policy gets up from, how fast, and its speed then against from standing.",
        parents=[common_parser(many_models=True, episodes=20, name="getup")],
    )
    parser.add_argument("--within", type=positive_float, default=2.0, help="seconds to get up (default: 2)")
    parser.add_argument("--stochastic", action="store_true", help="sample actions instead of the mean")
    parser.add_argument("--max-episode-steps", type=positive_int, help="time limit (default: the registered one)")
    return parser


def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    """
    Command-line arguments of ``python -m simplepol_envs.getup`` (the shared ones: see :mod:`simplepol_envs.cli`).

    :param argv: arguments (``None``: ``sys.argv``)
    :return: the parsed arguments; ``csv`` is the table's file (``None``: none)
    """
    parser = build_parser()
    args = parse_command_line(parser, argv)
    args.csv = output_file(args.out, args.name, ".csv")
    return args


def run(argv: Sequence[str] | None = None) -> pd.DataFrame:
    """
    Evaluate each ``--model`` (see :func:`evaluate_getup`) and write ``<out>/<name>.csv`` when ``--out`` is given.

    :param argv: command-line arguments (``None``: ``sys.argv``)
    :return: one row per model, the columns of :data:`COLUMNS`
    """
    import torch

    torch.set_num_threads(1)
    args = parse_args(argv)
    models = load_models(args)
    env = make_env(args.env, "lying", args.env_kwargs)  # a clear error before loading any model
    print(f"up: torso above {healthy_height(env):g} m within {args.within:g} s of a lying start")
    env.close()
    rows = []
    for given, loaded in models:
        print(f"{given}: {loaded}")
        episodes = evaluate_getup(
            loaded.model,
            args.env,
            n_episodes=args.episodes,
            within=args.within,
            seed=args.seed,
            vec_normalize=loaded.vec_normalize,
            deterministic=not args.stochastic,
            env_kwargs=args.env_kwargs,
            max_episode_steps=args.max_episode_steps,
        )
        rows.append({"model": given, "env": args.env, **summarize(episodes)})
    table = pd.DataFrame(rows, columns=list(COLUMNS))
    if args.csv:
        os.makedirs(os.path.dirname(os.path.abspath(args.csv)), exist_ok=True)
        table.to_csv(args.csv, index=False)
        print(f"wrote {args.csv}")
    return table


def main(argv: Sequence[str] | None = None) -> None:
    """
    Entry point of ``python -m simplepol_envs.getup`` and ``simplepol-getup``: prints the table of :func:`run`.

    :param argv: command-line arguments (``None``: ``sys.argv``)
    """
    table = run(argv)
    print(format_table(table))


if __name__ == "__main__":
    main()
