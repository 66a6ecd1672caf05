"""
The reports' formats, shared by the main report (:mod:`~sb3_npg.experiments.markdown`,
:mod:`~sb3_npg.experiments.plots`) and the evaluations' sections: markdown tables, numbers, figure panels.
Imports neither pandas nor matplotlib: it formats the objects they made.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import numpy as np
    import pandas as pd
    from matplotlib.figure import Figure


def number(value: float | None, digits: int = 0) -> str:
    """
    :param value: a number
    :param digits: digits after the point
    :return: it formatted, blank for ``None`` or NaN
    """
    return "" if value is None or (isinstance(value, float) and math.isnan(value)) else f"{value:.{digits}f}"


def markdown_table(table: pd.DataFrame) -> str:
    """
    :param table: any table (cells are formatted with ``str``)
    :return: a GitHub markdown table
    """
    header = "| " + " | ".join(str(column) for column in table.columns) + " |"
    rule = "|" + "|".join("---" for _ in table.columns) + "|"
    lines = ["| " + " | ".join(str(value) for value in row) + " |" for row in table.itertuples(index=False)]
    return "\n".join([header, rule, *lines])


def label_panel(axis: Any, env: str, xlabel: str, ylabel: str, threshold: float | None) -> None:
    """Title, axis labels, grid and legend of one env's panel; the paper's threshold as a dashed line if given."""
    if threshold is not None:
        axis.axhline(threshold, color="gray", linestyle="--", linewidth=1, label="paper threshold")
    axis.set_title(env)
    axis.set_xlabel(xlabel)
    axis.set_ylabel(ylabel)
    axis.grid(alpha=0.3)
    axis.legend(fontsize=7)


def finish_figure(figure: Figure, axes: np.ndarray, used: int) -> Figure:
    """Hide the panels after the first ``used`` and tighten the layout."""
    for axis in list(axes.flat)[used:]:
        axis.set_visible(False)
    figure.tight_layout()
    return figure
