"""
The paper's experiments as grids of zoo runs: which env, algorithm, config file and hyperparameter overrides each
run has (:data:`EXPERIMENTS`), and their runs' specs (:func:`build_grid`, a :class:`~sb3_npg.experiments.spec.RunSpec`
each) with the command line's overrides (:func:`parse_params`).
"""

from __future__ import annotations

import ast
import fnmatch
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import simplepol_envs
from sb3_npg.experiments.evaluations import get_evaluation, robustness_env
from sb3_npg.experiments.peers import record_env_steps
from sb3_npg.experiments.spec import RunSpec, hyperparameters
from sb3_npg.hyperparameters import is_int

STOCK_ENVS = ("Swimmer-v5", "Hopper-v5", "HalfCheetah-v5", "Walker2d-v5", "Ant-v5", "Humanoid-v5")
#: The training configurations of Figure 5 (:data:`simplepol_envs.TASKS`), in the order of its legends.
ROBUSTNESS_CONFIGURATIONS = ("Terminate", "Peaked", "Diverse")


@dataclass(frozen=True)
class Variant:
    """
    One line of an experiment's plots: an algorithm, a config file and overrides.

    :param name: short name, used in run folder names (no ``__``)
    :param algo: the zoo's ``--algo``: a key of rl_zoo3's ``ALGOS`` or ``"npg"`` (see
        :func:`~sb3_npg.experiments.spec.algorithm_class`)
    :param config: file name in ``zoo_configs/``
    :param label: legend label (default: ``name``)
    :param params: hyperparameter overrides, as ``-params key:value`` (value: a Python literal)
    :param policy_kwargs: entries merged into the config's ``policy_kwargs``
    :param eval_s: in a clocked experiment, evaluate every this many seconds of training clock instead of every
        ``Experiment.eval_steps`` steps (an algorithm of few steps per second)
    """

    name: str
    algo: str
    config: str
    label: str = ""
    params: dict[str, Any] = field(default_factory=dict)
    policy_kwargs: dict[str, Any] = field(default_factory=dict)
    eval_s: float | None = None

    @property
    def display(self) -> str:
        """:return: the legend label"""
        return self.label or self.name


@dataclass(frozen=True)
class Experiment:
    """
    A grid of runs: every env with every variant and seed.

    :param name: the CLI name
    :param description: one line for ``--help`` and the report
    :param envs: the env ids
    :param variants: the variants
    :param folder: the folder of its runs under ``--out`` (experiments sharing runs share it)
    :param evaluations: what each trained run gets, keys of :data:`sb3_npg.experiments.evaluations.EVALUATIONS`
        (``"returns"``: the final returns; ``"robustness"``: the distance under perturbations, on the task's Peaked
        configuration; ``"getup"``: getting up from lying starts; ``"race"``: the mean-action return at each
        checkpoint and the steps to the paper's threshold), each where it applies
    :param report: its report's main table, a key of :data:`sb3_npg.experiments.report.REPORTS` (``"finals"``:
        final returns; ``"table1"`` and ``"table2"``: the paper's tables beside its numbers; ``"peers"``: the race
        on the clock)
    :param clock_s: a clocked experiment: each run trains for this many seconds of training clock (``--budget-s``
        overrides it), its evaluations during the training (every ``eval_steps`` steps, or its variant's
        ``eval_s``) left out of it (``None``: runs train for steps)
    :param eval_steps: a clocked experiment's steps between evaluations
    :param steps: env steps per run when ``--steps`` is not given, instead of each config's ``n_timesteps`` (a
        clocked experiment's cap, which its clock reaches first)
    :param prepare: called with the runs about to train and the results folder before ``run`` starts them
    """

    name: str
    description: str
    envs: tuple[str, ...]
    variants: tuple[Variant, ...]
    folder: str = ""
    evaluations: tuple[str, ...] = ("returns",)
    report: str = "finals"
    clock_s: float | None = None
    eval_steps: int = 25_000
    steps: int | None = None
    prepare: Callable[[Sequence[RunSpec], str | Path], None] | None = None

    @property
    def runs_folder(self) -> str:
        """:return: the folder of its runs under ``--out``"""
        return self.folder or self.name


def _npg(name: str, config: str = "npg_linear.yml", label: str = "", **params: Any) -> Variant:
    policy_kwargs = params.pop("policy_kwargs", {})
    return Variant(name, "npg", config, label=label, params=params, policy_kwargs=policy_kwargs)


LINEAR = _npg("linear", label="NPG linear")
RFF = _npg("rff", "npg_rff.yml", label="NPG RFF (500)")
TRPO = Variant("trpo", "trpo", "trpo.yml", label="TRPO MLP")
#: The paper's Figure 4b policy: 300 Fourier features.
RFF300 = {"policy_kwargs": {"n_features": 300}}
SIMPLE_WALKER = simplepol_envs.env_id("Walker")
#: The race on the clock's tasks, and its step cap: far more steps than its clock's budget trains.
PEER_ENVS = ("Hopper-v5", "HalfCheetah-v5", "Walker2d-v5")
CLOCK_STEP_CAP = 100_000_000

_TABLE1 = Experiment(
    "table1",
    "Table 1: final return (sampled and mean actions) on the six v5 tasks, NPG linear/RFF and TRPO+MLP",
    STOCK_ENVS,
    (LINEAR, RFF, TRPO),
    evaluations=("returns", "race"),
    report="table1",
)

EXPERIMENTS: dict[str, Experiment] = {
    experiment.name: experiment
    for experiment in (
        _TABLE1,
        Experiment(
            "table2",
            "Table 2: episodes until the training return first reaches the paper's threshold (the table1 runs)",
            STOCK_ENVS,
            (LINEAR, RFF, TRPO),
            folder="table1",
            evaluations=_TABLE1.evaluations,  # the same runs: the same evaluations, or each would redo the other's
            report="table2",
        ),
        Experiment(
            "capacity",
            "Figure 4a: policy capacity on the Diverse Walker (linear, RFF 100/300/500 features, MLP)",
            (SIMPLE_WALKER,),
            (
                LINEAR,
                *(
                    _npg(f"rff{n}", "npg_rff.yml", f"NPG RFF ({n})", policy_kwargs={"n_features": n})
                    for n in (100, 300, 500)
                ),
                _npg("mlp", label="NPG MLP (64, 64)", policy="MlpPolicy"),
            ),
        ),
        Experiment(
            "cg",
            "Figure 4b: conjugate-gradient steps for F^-1 g on the Diverse Walker, RFF 300 (0 = REINFORCE)",
            (SIMPLE_WALKER,),
            tuple(
                _npg(
                    f"cg{steps}",
                    "npg_rff.yml",
                    f"CG {steps}" + (" (REINFORCE)" if steps == 0 else ""),
                    cg_max_steps=steps,
                    **RFF300,
                )
                for steps in (0, 1, 5, 10, 20)
            ),
        ),
        Experiment(
            "robustness",
            "Figure 5: distance travelled under pushes/turns after training with termination, peaked or diverse starts",
            tuple(
                simplepol_envs.env_id(task, configuration)
                for task in ("Swimmer", "Hopper", "Walker")
                for configuration in ROBUSTNESS_CONFIGURATIONS
                if configuration in simplepol_envs.TASKS[task][1]  # the Swimmer has no Terminate
            ),
            (LINEAR, RFF),
            evaluations=("returns", "robustness", "getup"),  # getup: on the Diverse Hopper and Walker
        ),
        Experiment(
            "step_size",
            "Appendix A: normalized step delta against a fixed step alpha on the Diverse Swimmer, Hopper, Walker (RFF)",
            tuple(simplepol_envs.env_id(task) for task in ("Swimmer", "Hopper", "Walker")),
            (
                *(_npg(f"delta{delta}", "npg_rff.yml", f"delta={delta}", delta=delta) for delta in (0.05, 0.1)),
                *(
                    _npg(f"alpha{alpha}", "npg_rff.yml", f"alpha={alpha}", fixed_step_size=alpha)
                    for alpha in (0.01, 0.05, 0.25)
                ),
            ),
        ),
        Experiment(
            "peers",
            "NPG beside what users pick instead (ARS, TRPO, PPO, SAC, rl-zoo's tuned entries), on the same clock of "
            "training seconds per run",
            PEER_ENVS,
            (
                Variant("npg_rff", "npg", "npg_rff.yml", label="NPG RFF"),  # the README's kind on these tasks
                Variant("ars", "ars", "ars.yml", label="ARS"),
                Variant("trpo", "trpo", "trpo.yml", label="TRPO"),
                Variant("ppo", "ppo", "ppo.yml", label="PPO"),
                # Few steps per second: seconds of its clock between evaluations, not steps.
                Variant("sac", "sac", "sac.yml", label="SAC", eval_s=120.0),
            ),
            evaluations=("clock",),
            report="peers",
            clock_s=1200.0,
            steps=CLOCK_STEP_CAP,
            prepare=record_env_steps,
        ),
        Experiment(
            "gae",
            "Appendix B: GAE lambda on the Diverse Walker (RFF)",
            (SIMPLE_WALKER,),
            tuple(
                _npg(f"lambda{lam}", "npg_rff.yml", f"lambda={lam}", gae_lambda=lam)
                for lam in (0.0, 0.5, 0.9, 0.97, 1.0)
            ),
        ),
    )
}


def parse_policy_kwargs(value: str | dict[str, Any] | None) -> dict[str, Any]:
    """
    Read a config's ``policy_kwargs`` (``"dict(a=1, b=2.0)"`` or a dict literal) without ``eval``.

    :param value: the config value
    :return: the keyword arguments
    """
    if value is None:
        return {}
    if isinstance(value, dict):
        return dict(value)
    node = ast.parse(value, mode="eval").body
    if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id == "dict" and not node.args:
        return {keyword.arg: ast.literal_eval(keyword.value) for keyword in node.keywords if keyword.arg}
    literal = ast.literal_eval(node)
    if not isinstance(literal, dict):
        raise ValueError(f"policy_kwargs {value!r} is not a dict")
    return literal


def _policy_kwargs_expression(kwargs: dict[str, Any]) -> str:
    return "dict(" + ", ".join(f"{key}={value!r}" for key, value in kwargs.items()) + ")"


def parse_params(items: Sequence[str]) -> dict[str, str]:
    """
    :param items: ``key:value`` strings (the zoo's ``-params`` form)
    :return: key -> value expression
    """
    params = {}
    for item in items:
        key, separator, value = item.partition(":")
        if not separator or not key:
            raise ValueError(f"Expected key:value, got {item!r}")
        params[key] = value
    return params


def make_spec(
    experiment: Experiment,
    variant: Variant,
    env_id: str,
    seed: int,
    budget: float = 1.0,
    extra_params: dict[str, str] | None = None,
    eval_episodes: int = 10,
    robustness_episodes: int = 5,
    steps: int | None = None,
    clock_s: float | None = None,
) -> RunSpec:
    """
    The run of one grid cell.

    :param experiment: the experiment
    :param variant: the variant
    :param env_id: the env id
    :param seed: the seed
    :param budget: fraction of the config's ``n_timesteps``
    :param extra_params: ``-params`` overrides for every run (they win over the variant's)
    :param eval_episodes: final evaluation episodes per action mode
    :param robustness_episodes: robustness episodes per magnitude
    :param steps: env steps to train, the same for every task (a fixed-budget table such as 1M steps), instead of
        ``budget`` times the config's ``n_timesteps`` (default: the experiment's ``steps``)
    :param clock_s: a clocked experiment's seconds of training clock per run (default: its ``clock_s``)
    :return: the spec
    :raise ValueError: for a budget or steps that is not a positive number, or an unknown evaluation
    """
    steps = experiment.steps if steps is None else steps
    clock_s = experiment.clock_s if clock_s is None else clock_s
    if not (isinstance(budget, int | float) and math.isfinite(budget) and budget > 0):
        raise ValueError(f"budget must be a finite number > 0, got {budget!r}")
    if steps is not None and not (is_int(steps) and steps >= 1):
        raise ValueError(f"steps must be an integer >= 1, got {steps!r}")
    evaluations = tuple(name for name in experiment.evaluations if get_evaluation(name).applies(env_id))
    entry = hyperparameters(variant.config, env_id)
    params: dict[str, str] = {key: repr(value) for key, value in variant.params.items()}
    if variant.policy_kwargs:
        merged = {**parse_policy_kwargs(entry.get("policy_kwargs")), **variant.policy_kwargs}
        params["policy_kwargs"] = _policy_kwargs_expression(merged)
    params.update(extra_params or {})
    return RunSpec(
        experiment=experiment.runs_folder,
        variant=variant.name,
        env_id=env_id,
        seed=seed,
        algo=variant.algo,
        config=variant.config,
        n_timesteps=steps if steps is not None else max(1, round(budget * float(entry["n_timesteps"]))),
        params=tuple(params.items()),
        eval_episodes=eval_episodes,
        # The robustness evaluation's env, a field of the specs written before they named their evaluations.
        robustness_env=robustness_env(env_id) if "robustness" in evaluations else None,
        robustness_episodes=robustness_episodes,
        evaluations=evaluations,
        clock_s=clock_s,
        eval_steps=experiment.eval_steps if clock_s is not None and variant.eval_s is None else None,
        eval_s=variant.eval_s if clock_s is not None else None,
    )


def build_grid(
    name: str,
    seeds: int | Sequence[int] = 3,
    budget: float = 1.0,
    only: Sequence[str] = (),
    extra_params: dict[str, str] | None = None,
    eval_episodes: int = 10,
    robustness_episodes: int = 5,
    steps: int | None = None,
    clock_s: float | None = None,
) -> list[RunSpec]:
    """
    All runs of an experiment.

    :param name: a key of :data:`EXPERIMENTS`
    :param seeds: the seeds, or a number ``N`` of them: 0 .. N-1
    :param budget: fraction of each config's ``n_timesteps``
    :param only: keep runs whose id matches one of these shell patterns (e.g. ``"linear__Hopper-v5__*"``)
    :param extra_params: ``-params`` overrides for every run
    :param eval_episodes: final evaluation episodes per action mode
    :param robustness_episodes: robustness episodes per magnitude
    :param steps: env steps per run for every task, instead of ``budget`` times each config's ``n_timesteps``
    :param clock_s: seconds of training clock per run, for a clocked experiment (``Experiment.clock_s``)
    :return: the runs, env by env, variant by variant, seed by seed
    :raise ValueError: for an unknown experiment, a bad number, a pattern matching no run, an unknown evaluation,
        an algorithm the zoo does not know (see :func:`~sb3_npg.experiments.spec.algorithm_class`), or ``n_workers``
        that do not divide a run's batch
    """
    experiment = get_experiment(name)
    if clock_s is not None and experiment.clock_s is None:
        raise ValueError(f"{name} trains for steps: a budget of clock seconds applies to a clocked experiment (peers)")
    if clock_s is not None and not (isinstance(clock_s, int | float) and math.isfinite(clock_s) and clock_s > 0):
        raise ValueError(f"clock_s must be a finite number > 0, got {clock_s!r}")
    if not is_int(seeds):
        if not (seeds and all(is_int(seed) and seed >= 0 for seed in seeds)):
            raise ValueError(f"seeds must be integers >= 0, got {seeds!r}")
        seeds = list(dict.fromkeys(seeds))  # each once, in the order given
    for argument, value in (
        ("seeds", seeds if is_int(seeds) else 1),
        ("eval_episodes", eval_episodes),
        ("robustness_episodes", robustness_episodes),
    ):
        if not (is_int(value) and value >= 1):
            raise ValueError(f"{argument} must be an integer >= 1, got {value!r}")
    specs = [
        make_spec(
            experiment, variant, env_id, seed, budget, extra_params, eval_episodes, robustness_episodes, steps, clock_s
        )
        for env_id in experiment.envs
        for variant in experiment.variants
        for seed in (range(seeds) if is_int(seeds) else seeds)
    ]
    if only:
        unmatched = [p for p in only if not any(fnmatch.fnmatchcase(spec.run_id, p) for spec in specs)]
        if unmatched:
            raise ValueError(
                f"--only pattern(s) {', '.join(map(repr, unmatched))} match no run of {name} "
                f"(run ids look like {specs[0].run_id!r}; `list {name}` prints them)"
            )
        specs = [spec for spec in specs if any(fnmatch.fnmatchcase(spec.run_id, pattern) for pattern in only)]
    for spec in specs:
        spec.check_algo()
        spec.check_workers()
    return specs


def get_experiment(name: str) -> Experiment:
    """
    :param name: a key of :data:`EXPERIMENTS`
    :return: the experiment
    """
    if name not in EXPERIMENTS:
        raise ValueError(f"Unknown experiment {name!r}: expected one of {', '.join(EXPERIMENTS)}")
    return EXPERIMENTS[name]
