"""
The report of an experiment, in ``<out>/report/``: markdown with the tables beside the paper's numbers, CSV tables
and PNG plots (mean and spread over seeds), from the finished runs' TensorBoard events and the files of their
evaluations (a section for each of ``Experiment.evaluations`` that has one, see
:mod:`~sb3_npg.experiments.evaluations`).

The parts: :mod:`~sb3_npg.experiments.results` (reading the runs), :mod:`~sb3_npg.experiments.tables`,
:mod:`~sb3_npg.experiments.plots` and :mod:`~sb3_npg.experiments.markdown`; each experiment names its main table
(``Experiment.report``, a key of :data:`REPORTS`).
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from sb3_npg.experiments import paper
from sb3_npg.experiments.context import Run
from sb3_npg.experiments.evaluations import get_evaluation
from sb3_npg.experiments.grid import Experiment, get_experiment
from sb3_npg.experiments.layout import REPORT_FOLDER
from sb3_npg.experiments.markdown import (
    diagnostics_markdown,
    finals_markdown,
    provenance,
    table1_markdown,
    table2_markdown,
)
from sb3_npg.experiments.peers import peers_markdown, peers_table
from sb3_npg.experiments.plots import plot_curves
from sb3_npg.experiments.results import LeftOut, curves, find_runs
from sb3_npg.experiments.tables import AGREEMENT_TAG, final_returns, table1, table2, training_diagnostics

if TYPE_CHECKING:
    import pandas as pd


@dataclass(frozen=True)
class Report:
    """
    The main table of a report and the learning curves it is shown with.

    :param heading: the markdown heading of the table
    :param table: finished runs -> the table (written as ``<name>.csv``)
    :param markdown: ``(table, experiment)`` -> the table in markdown
    :param x: the curves' x axis, ``"step"`` or ``"episodes"``
    :param thresholds: env -> a return drawn as a dashed line on the curves
    """

    heading: str
    table: Callable[[Sequence[Run]], pd.DataFrame]
    markdown: Callable[[pd.DataFrame, Experiment], str]
    x: str = "step"
    thresholds: dict[str, float] | None = None


REPORTS: dict[str, Report] = {
    "table1": Report("## Final return (ours: mean ± std over seeds; paper: Gym-v1, 3 seeds)", table1, table1_markdown),
    "table2": Report(
        "## Episodes until the training return first reaches the threshold",
        table2,
        table2_markdown,
        x="episodes",
        thresholds=paper.THRESHOLDS,
    ),
    "finals": Report(
        "## Final return (stoc/mean: final evaluation; train: last training return)", final_returns, finals_markdown
    ),
    "peers": Report(
        "## The race on the clock: time to the paper's threshold, the same seconds of training per run\n\n"
        "Each run trains for the same seconds of training clock (its process's CPU time, one thread), its "
        "evaluations (mean actions, `--eval-episodes` episodes, frozen observation statistics) outside the clock. "
        "Runs are ranked by the time to the threshold; a run that does not reach it within the budget ranks behind"
        " every run that does, and among those the best return within the budget decides. `worst seed` and "
        "`median` are the last and the middle run of that ranking (their steps and training episodes to the "
        "threshold beside); `steps/s`: the median over seeds of the steps per second of training clock; `env.step "
        "steps/s`: a plain gymnasium loop with random actions on the task, the median of its measurements at each "
        "start of `run`, on the same clock; `share of env.step`: their ratio; `beyond env.step`: what a training "
        "step costs beyond the simulator's own step (collection, updates, logging).",
        peers_table,
        peers_markdown,
    ),
}


def get_report(experiment: Experiment) -> Report:
    """
    :param experiment: an experiment
    :return: the report it names
    :raise ValueError: when it names none of :data:`REPORTS`
    """
    if experiment.report not in REPORTS:
        raise ValueError(
            f"Experiment {experiment.name!r} names the report {experiment.report!r}: expected one of "
            f"{', '.join(REPORTS)}"
        )
    return REPORTS[experiment.report]


def write_report(name: str, out: str | Path) -> dict[str, Path]:
    """
    Write the report of an experiment in ``<out>/report/``: ``<name>.md``, ``<name>.csv`` (and
    ``<name>_curves.csv``, ``<name>_diagnostics.csv``), ``<name>*.png``. Damaged run folders are left out, each with
    a :class:`~sb3_npg.experiments.results.LeftOut` warning and a line in the markdown.

    :param name: the experiment
    :param out: the results folder
    :return: what was written, kind -> path
    """
    experiment = get_experiment(name)
    report = get_report(experiment)
    runs, left_out = find_runs(out, name)
    for message in left_out:
        warnings.warn(message, LeftOut, stacklevel=2)
    if not runs:
        raise ValueError(f"No finished runs of {name} in {Path(out) / experiment.runs_folder}: nothing to report")
    folder = Path(out) / REPORT_FOLDER
    folder.mkdir(parents=True, exist_ok=True)
    written: dict[str, Path] = {}
    learning = curves(runs)
    written["curves_csv"] = folder / f"{name}_curves.csv"
    learning.to_csv(written["curves_csv"], index=False)
    sections = [f"# {name}\n\n{experiment.description}.", provenance(runs, out)]
    if left_out:
        sections.append("Left out of this report:\n\n" + "\n".join(f"- {message}" for message in left_out))

    table = report.table(runs)
    sections.append(report.heading)
    sections.append(report.markdown(table, experiment))
    written["csv"] = folder / f"{name}.csv"
    table.to_csv(written["csv"], index=False)
    figure = plot_curves(learning, experiment, x=report.x, thresholds=report.thresholds)
    written["curves_png"] = folder / f"{name}_curves.png"
    figure.savefig(written["curves_png"], dpi=120)
    sections.append(f"![learning curves against {report.x}]({written['curves_png'].name})")

    for evaluation in map(get_evaluation, experiment.evaluations):
        section = evaluation.section
        if section is None:  # the returns: in the main table
            continue
        rows, summary = section.table(runs)
        written[f"{evaluation.name}_csv"] = folder / f"{name}_{section.suffix}.csv"
        summary.to_csv(written[f"{evaluation.name}_csv"], index=False)
        rows.to_csv(folder / f"{name}_{section.suffix}_episodes.csv", index=False)
        if len(summary):
            sections.append(section.heading)
            sections.append(section.markdown(summary))
        if section.plot is not None and len(summary):
            written[f"{evaluation.name}_png"] = folder / f"{name}_{section.suffix}.png"
            section.plot(rows, summary).savefig(written[f"{evaluation.name}_png"], dpi=120)
            sections.append(f"![{section.caption or section.suffix}]({written[f'{evaluation.name}_png'].name})")

    diagnostics = training_diagnostics(runs)
    written["diagnostics_csv"] = folder / f"{name}_diagnostics.csv"
    diagnostics.to_csv(written["diagnostics_csv"], index=False)
    if (diagnostics["iterations"] > 0).any():
        sections.append(
            f"## Training diagnostics, by quarter of each run's iterations\n\n`{AGREEMENT_TAG}`: the cosine between "
            "the policy gradients of each batch's two halves (near 1 the batch agrees on the direction; near 0 the "
            "step follows sampling noise); `std`: the policy's action std."
        )
        sections.append(diagnostics_markdown(diagnostics))

    written["markdown"] = folder / f"{name}.md"
    written["markdown"].write_text("\n\n".join(sections) + "\n")
    return written
