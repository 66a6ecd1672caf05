"""
pandas for the reports' modules (:mod:`~sb3_npg.experiments.results`, :mod:`~sb3_npg.experiments.tables`,
:mod:`~sb3_npg.experiments.markdown`), or the error naming the extra that installs it: their one guard.
"""

from simplepol_envs.extras import missing_extra

try:
    import pandas as pd
except ImportError as error:
    raise missing_extra("pandas", "plots", "the experiments' reports") from error

__all__ = ["pd"]
