"""
The race on the clock (the ``peers`` experiment): every run trains for the same seconds of training clock, its
evaluations during the training left out of it (:class:`~sb3_npg.experiments.clock.ClockCallback`, ``clock.csv``).
Here: the figures of a run from its ``clock.csv`` (the ``"clock"`` evaluation: the time, steps and episodes to the
paper's threshold, found by the race's :func:`~sb3_npg.experiments.race.first_reaching`, the best return within the
budget, the steps per second), the ranking of runs (:func:`rank_key`), the report's tables and plot, and the speed
of a plain ``env.step`` loop on each task (:func:`record_env_steps`), measured when ``run`` starts, beside which the
report shows each algorithm's steps per second.
"""

from __future__ import annotations

import math
import platform
import statistics
import time
from collections.abc import Sequence
from datetime import UTC, datetime
from pathlib import Path
from typing import TYPE_CHECKING, Any

import simplepol_envs
from sb3_npg.experiments import paper
from sb3_npg.experiments.context import Context, Run
from sb3_npg.experiments.formats import markdown_table, number
from sb3_npg.experiments.layout import CLOCK_FILE, ENV_STEPS_FILE, read_json_object, write_json
from sb3_npg.experiments.race import first_reaching, plot_curves, race_figures

if TYPE_CHECKING:
    import pandas as pd
    from matplotlib.figure import Figure

    from sb3_npg.experiments.spec import RunSpec

#: Steps of the plain ``env.step`` loop (random actions) that :func:`measure_env_steps` times.
ENV_STEP_LOOP = 100_000


def clock_figures(curve: pd.DataFrame, threshold: float) -> dict[str, Any]:
    """
    :param curve: the rows of a run's ``clock.csv``, in step order
    :param threshold: the return to reach
    :return: :func:`~sb3_npg.experiments.race.race_figures` (steps and episodes to the threshold, best return, ...)
        and ``seconds_to_threshold`` (the training clock at the first evaluation that reached it, ``None``: none did),
        ``train_s``, ``steps`` and ``steps_per_s`` at the last evaluation
    """
    first = first_reaching(curve, threshold)
    last = curve.iloc[-1]
    return race_figures(curve, threshold) | {
        "seconds_to_threshold": None if first is None else float(curve["train_s"].iloc[first]),
        "train_s": float(last["train_s"]),
        "steps": int(last["steps"]),
        "steps_per_s": float(last["steps_per_s"]),
    }


def evaluate_clock(context: Context) -> dict[str, Any]:
    """
    :param context: a trained clocked run
    :return: ``{"clock": {"threshold", "budget_s", **clock_figures}}`` from the run's ``clock.csv``
    """
    import pandas as pd

    threshold = float(paper.THRESHOLDS[context.spec.env_id])
    curve = pd.read_csv(context.run_dir / CLOCK_FILE)
    return {"clock": {"threshold": threshold, "budget_s": context.spec.clock_s, **clock_figures(curve, threshold)}}


def clock_marker(entries: dict[str, Any]) -> dict[str, Any]:
    """:return: the entries of the run's marker ``run.json``: the time and steps to the threshold, the best return"""
    return {key: entries["clock"][key] for key in ("seconds_to_threshold", "steps_to_threshold", "best_return")}


def rank_key(figures: dict[str, Any]) -> tuple[int, float]:
    """
    The race's ranking, best first: a run that reached the threshold ranks before every run that did not, sooner
    on the clock first; among those that did not, the higher best return first.

    :param figures: a run's :func:`clock_figures`
    :return: the key to sort runs by
    """
    if figures["seconds_to_threshold"] is not None:
        return 0, float(figures["seconds_to_threshold"])
    return 1, -float(figures["best_return"])


def worst_and_median(seeds: dict[int, dict[str, Any]]) -> tuple[tuple[int, dict[str, Any]], tuple[int, dict[str, Any]]]:
    """
    :param seeds: seed -> the run's :func:`clock_figures`
    :return: ``(seed, figures)`` of the worst run by :func:`rank_key`, and of the median one (the middle run; of
        an even number, the later of the two middle ones)
    """
    ranked = sorted(seeds.items(), key=lambda item: rank_key(item[1]))
    return ranked[-1], ranked[len(ranked) // 2]


def measure_env_steps(env_id: str, steps: int = ENV_STEP_LOOP, seed: int = 0) -> float:
    """
    :param env_id: the task
    :param steps: steps to time
    :param seed: the env's and the action space's seed
    :return: the steps per second of a plain gymnasium loop on it: ``env.step`` with random actions, a reset at each
        episode's end, per second of this process's CPU time (the races' clock, :mod:`~sb3_npg.experiments.clock`)
    """
    env = simplepol_envs.make(env_id)
    env.reset(seed=seed)
    env.action_space.seed(seed)
    start = time.process_time()
    for _ in range(steps):
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        if terminated or truncated:
            env.reset()
    elapsed = time.process_time() - start
    env.close()
    return steps / elapsed


def record_env_steps(specs: Sequence[RunSpec], out: str | Path) -> None:
    """
    Measure :func:`measure_env_steps` on each task of ``specs`` and add it to their runs folder's ``env_steps.json``
    (task -> ``steps_per_s``: the median of its ``measurements``, each with ``steps_per_s``, ``host``,
    ``measured``), beside the other tasks' measurements. Every start of ``run`` measures again and keeps the
    earlier measurements: a resumed race runs under other conditions, and none is lost.

    :param specs: the runs about to train
    :param out: the results folder
    """
    if not specs:
        return
    path = Path(out) / specs[0].experiment / ENV_STEPS_FILE
    measured = read_json_object(path) or {}
    for env_id in dict.fromkeys(spec.env_id for spec in specs):
        speed = measure_env_steps(env_id, ENV_STEP_LOOP)
        earlier = measured.get(env_id) or {}
        # A file written before the measurements were kept holds one measurement in place of the list.
        history = list(earlier.get("measurements", [earlier] if earlier else []))
        host, now = platform.node(), datetime.now(UTC).isoformat(timespec="seconds")
        history.append({"steps_per_s": speed, "host": host, "measured": now})
        median = statistics.median(float(entry["steps_per_s"]) for entry in history)
        measured[env_id] = {"steps_per_s": median, "measurements": history}
        print(
            f"{env_id}: a plain env.step loop runs {speed:.0f} steps/s (median of {len(history)} starts: {median:.0f})",
            flush=True,
        )
    path.parent.mkdir(parents=True, exist_ok=True)
    write_json(path, measured)


def _run_figures(runs: Sequence[Run]) -> tuple[list[pd.DataFrame], list[dict[str, Any]]]:
    """:return: the ``clock.csv`` of each clocked run (with its cell's columns), and its figures"""
    import pandas as pd

    curves, figures = [], []
    for run in runs:
        if "clock" not in run.spec.evaluations:
            continue
        threshold = float(paper.THRESHOLDS[run.spec.env_id])
        curve = pd.read_csv(run.folder / CLOCK_FILE)
        cell = {"env": run.spec.env_id, "variant": run.spec.variant, "seed": run.spec.seed}
        curves.append(curve.assign(**cell, threshold=threshold))
        figures.append(cell | {"budget_s": run.spec.clock_s} | clock_figures(curve, threshold))
    return curves, figures


def clock_table(runs: Sequence[Run]) -> tuple[pd.DataFrame, pd.DataFrame]:
    """
    :param runs: finished runs
    :return: ``(rows, figures)``: every row of the clocked runs' ``clock.csv`` (``env``, ``variant``, ``seed``,
        ``threshold`` columns added), and per run its :func:`clock_figures` with ``env``, ``variant``, ``seed``,
        ``budget_s``
    """
    import pandas as pd

    curves, figures = _run_figures(runs)
    return (pd.concat(curves, ignore_index=True) if curves else pd.DataFrame()), pd.DataFrame(figures)


def _missing(value: Any) -> bool:
    return value is None or (isinstance(value, float) and math.isnan(value))


def _time(seconds: float | None, best: float, budget_s: float) -> str:
    """:return: the time to the threshold, or ``not within N min (best R)``"""
    budget = f"{budget_s / 60:g} min" if budget_s % 60 == 0 else f"{budget_s:g} s"
    return f"not within {budget} (best {best:.0f})" if _missing(seconds) else f"{seconds:.0f} s"


def _count(value: float | None) -> str:
    return "n/a" if _missing(value) else f"{value:,.0f}"


def peers_table(runs: Sequence[Run]) -> pd.DataFrame:
    """
    :param runs: finished runs
    :return: per env and variant: ``seeds``, ``reached``, the worst and the median run by :func:`rank_key`
        (``worst_*``, ``median_*``: its seed, seconds, steps and episodes to the threshold, best return),
        ``budget_s``, ``steps_per_s`` (the median over seeds), ``env_steps_per_s`` (the plain ``env.step`` loop of
        ``env_steps.json``, the median of its measurements, NaN when not measured), ``share`` (their ratio) and
        ``beyond_us`` (the microseconds a training step takes beyond a plain ``env.step``)
    """
    import numpy as np
    import pandas as pd

    _, figures = _run_figures(runs)
    speeds: dict[str, Any] = {}
    for run in runs:
        speeds |= read_json_object(run.folder.parent / ENV_STEPS_FILE) or {}
    cells: dict[tuple[str, str], dict[int, dict[str, Any]]] = {}
    for row in figures:
        cells.setdefault((row["env"], row["variant"]), {})[row["seed"]] = row
    summary = []
    for (env, variant), seeds in cells.items():
        cell: dict[str, Any] = {"env": env, "variant": variant, "seeds": len(seeds)}
        cell["reached"] = sum(row["seconds_to_threshold"] is not None for row in seeds.values())
        for name, (seed, row) in zip(("worst", "median"), worst_and_median(seeds), strict=True):
            cell[f"{name}_seed"] = seed
            for key, column in (("s", "seconds"), ("steps", "steps"), ("episodes", "episodes")):
                value = row[f"{column}_to_threshold"]
                cell[f"{name}_{key}"] = math.nan if value is None else value
            cell[f"{name}_best"] = row["best_return"]
        speed = float(np.median([row["steps_per_s"] for row in seeds.values()]))
        env_speed = float(speeds.get(env, {}).get("steps_per_s", math.nan))
        budget = max(row["budget_s"] for row in seeds.values())
        cell |= {"budget_s": budget, "steps_per_s": speed, "env_steps_per_s": env_speed, "share": speed / env_speed}
        cell["beyond_us"] = 1e6 * (1 / speed - 1 / env_speed)  # what a step costs beyond the simulator's own
        summary.append(cell)
    return pd.DataFrame(summary)


def peers_markdown(table: pd.DataFrame, experiment: Any = None) -> str:
    """
    :param table: :func:`peers_table`
    :param experiment: the experiment (unused: the table holds its budget)
    :return: a row per env and variant: the time to the threshold of the worst and the median run ("not within N
        min (best R)"), their steps and episodes to it, the steps per second beside the plain ``env.step`` loop's
    """
    import pandas as pd

    rows = []
    for row in table.to_dict("records"):
        times = {name: _time(row[f"{name}_s"], row[f"{name}_best"], row["budget_s"]) for name in ("worst", "median")}
        rows.append(
            {
                "task": row["env"],
                "algorithm": row["variant"],
                "reached": f"{row['reached']}/{row['seeds']}",
                "worst seed: time": f"seed {row['worst_seed']}: {times['worst']}",
                "median: time": f"seed {row['median_seed']}: {times['median']}",
                "steps (worst / median)": f"{_count(row['worst_steps'])} / {_count(row['median_steps'])}",
                "episodes (worst / median)": f"{_count(row['worst_episodes'])} / {_count(row['median_episodes'])}",
                "steps/s": number(row["steps_per_s"]),
                "env.step steps/s": number(row["env_steps_per_s"]) or "n/a",
                "share of env.step": number(row["share"], 3) or "n/a",
                "beyond env.step (µs/step)": number(row["beyond_us"]) or "n/a",
            }
        )
    return markdown_table(pd.DataFrame(rows))


def clock_markdown(figures: pd.DataFrame) -> str:
    """
    :param figures: the per-run figures of :func:`clock_table`
    :return: a row per run: the time, steps and episodes to the threshold, the best return, the steps per second
    """
    import pandas as pd

    rows = []
    for row in figures.to_dict("records"):
        rows.append(
            {
                "task": row["env"],
                "algorithm": row["variant"],
                "seed": row["seed"],
                "time to threshold": _time(row["seconds_to_threshold"], row["best_return"], row["budget_s"]),
                "steps": _count(row["steps_to_threshold"]),
                "episodes": _count(row["episodes_to_threshold"]),
                "best return": number(row["best_return"]),
                "trained (s, steps)": f"{row['train_s']:.0f}, {row['steps']:,}",
                "steps/s": number(row["steps_per_s"]),
            }
        )
    return markdown_table(pd.DataFrame(rows))


def plot_clock(rows: pd.DataFrame, figures: pd.DataFrame) -> Figure:
    """
    The race on the clock: the mean-action return at each evaluation against the training clock, one panel per
    env with every algorithm (a color each, a line per seed), the paper's threshold dashed.

    :param rows: the rows of :func:`clock_table`
    :param figures: its per-run figures (unused: the rows hold the thresholds)
    :return: the figure
    """
    thresholds = rows.groupby("env", sort=False)["threshold"].first().to_dict() if len(rows) else {}
    return plot_curves(rows, "train_s", "training clock (s)", "mean-action return", thresholds, markersize=2)
