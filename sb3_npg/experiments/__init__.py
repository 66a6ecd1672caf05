"""
The paper's experiments (Rajeswaran et al. 2017) as grids of ordinary rl-zoo trainings, with resumable local or
Ray execution and reports beside the paper's numbers::

    python -m sb3_npg.experiments run table1 --seeds 3 --budget 0.1 --out results/
    python -m sb3_npg.experiments report table1 --out results/

Modules: :mod:`~sb3_npg.experiments.grid` (what each experiment runs), :mod:`~sb3_npg.experiments.layout` (the
results folder's layout), :mod:`~sb3_npg.experiments.execution` (running a grid, resume, Ray),
:mod:`~sb3_npg.experiments.evaluation` (evaluating a trained run), :mod:`~sb3_npg.experiments.evaluations` (the
evaluations: final returns, robustness, getting up, the race; :mod:`~sb3_npg.experiments.race`),
:mod:`~sb3_npg.experiments.results` (the finished runs' scalars and learning curves),
:mod:`~sb3_npg.experiments.tables`, :mod:`~sb3_npg.experiments.plots` and :mod:`~sb3_npg.experiments.markdown`
(the reports' parts), :mod:`~sb3_npg.experiments.report` (writing a report), :mod:`~sb3_npg.experiments.paper`
(the paper's numbers).
"""

from sb3_npg.experiments.grid import EXPERIMENTS, Experiment, RunSpec, Variant, build_grid

__all__ = ["EXPERIMENTS", "Experiment", "RunSpec", "Variant", "build_grid"]
