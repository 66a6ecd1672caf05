"""
The paper's experiments (Rajeswaran et al. 2017) as grids of ordinary rl-zoo trainings, with resumable local or
Ray execution and reports beside the paper's numbers::

    sb3-npg experiments run table1 --seeds 0 1 2 --budget 0.1 --out results/
    python -m sb3_npg.experiments report table1 --out results/

Modules, from the bottom layer up (each imports only from the layers below it):

- :mod:`~sb3_npg.experiments.paper` (the paper's numbers), :mod:`~sb3_npg.experiments.layout` (the results
  folder's files), :mod:`~sb3_npg.lifeline` (children that end with the runner),
  :mod:`~sb3_npg.experiments.pandas_extra` (the reports' pandas);
- :mod:`~sb3_npg.experiments.spec` (a run's :class:`RunSpec`, the algorithms, the configs' entries);
- :mod:`~sb3_npg.experiments.context` (what an evaluation and a report section work on) and
  :mod:`~sb3_npg.experiments.formats` (markdown tables, figure panels);
- :mod:`~sb3_npg.experiments.race` (the race evaluation) and :mod:`~sb3_npg.experiments.clock` (the training
  clock of a race), then :mod:`~sb3_npg.experiments.peers` (the race on the clock), then
  :mod:`~sb3_npg.experiments.evaluations` (the registry of evaluations: final returns, robustness, getting up, the
  race, the clock);
- :mod:`~sb3_npg.experiments.grid` (what each experiment runs);
- :mod:`~sb3_npg.experiments.resume` (the state of a run folder, the lock, continuing from a checkpoint);
- :mod:`~sb3_npg.experiments.execution` (running a grid: local pool or Ray) and
  :mod:`~sb3_npg.experiments.evaluator` (evaluating a trained run);
- :mod:`~sb3_npg.experiments.results` (the finished runs' scalars and learning curves), then
  :mod:`~sb3_npg.experiments.tables`, then :mod:`~sb3_npg.experiments.markdown` and
  :mod:`~sb3_npg.experiments.plots` (the main report's parts);
- :mod:`~sb3_npg.experiments.report` (writing a report), then the command line (``__main__``).
"""

from sb3_npg.experiments.grid import EXPERIMENTS, Experiment, Variant, build_grid
from sb3_npg.experiments.spec import RunSpec

__all__ = ["EXPERIMENTS", "Experiment", "RunSpec", "Variant", "build_grid"]
