"""
Optuna search space of NPG for rl-baselines3-zoo's ``-optimize`` (registered by :mod:`sb3_npg.zoo`).

The zoo calls ``HYPERPARAMS_SAMPLER["npg"](trial, n_actions, n_envs, additional_args)`` once per trial and passes
what it returns to the ``NPG`` constructor; ``HYPERPARAMS_CONVERTER["npg"](trial.params)`` turns a stored trial
back into config values (``--storage ... --study-name ... --trial-id N``).

Two things the zoo's sampler interface cannot express are handled with :class:`sb3_npg.zoo.ExperimentManager`:
the sampled observation normalization (a property of the env, not of the model) and the config's policy, which
decides what of its own is searched (its ``search_space``) and whose ``policy_kwargs`` the sampled ones extend. The
manager opens a :func:`search_context` around each trial; the sampler reads the config from it and leaves the
normalization in it, for the manager's ``create_envs``. Contexts are per thread, so ``--n-jobs > 1`` is safe.
"""

import threading
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any

import optuna

from sb3_npg.policies import POLICY_ALIASES, NPGPolicy

# Normalization choices, written as the zoo's own ``normalize`` config values: "policy" is NPG's own (no VecNormalize,
# the policy keeps the statistics), "none" raw observations (the policy's normalization turned off too).
NORMALIZATION: dict[str, bool | str] = {
    "none": False,
    "policy": False,
    "obs": "{'norm_obs': True, 'norm_reward': False}",
    "obs_and_reward": True,
}
#: The searched parameters that are NPG's own or the env's; the others are the policy's (:func:`policy_search_space`).
NPG_SEARCH_SPACE = (
    "delta",
    "cg_max_steps",
    "one_minus_gamma",
    "one_minus_gae_lambda",
    "n_steps_pow",
    "log_std_init",
    "normalization",
)


@dataclass
class SearchContext:
    """
    What one trial's sampler needs from, and gives back to, the experiment manager.

    :param hyperparams: the config's hyperparameters (after the zoo's preprocessing)
    :param env_hyperparams: set by the sampler: the sampled ``normalize`` config value and ``gamma``, as the
        zoo's ``ExperimentManager._preprocess_normalization`` reads them
    """

    hyperparams: dict[str, Any] = field(default_factory=dict)
    env_hyperparams: dict[str, Any] | None = None


_local = threading.local()


@contextmanager
def search_context(hyperparams: dict[str, Any]) -> Iterator[SearchContext]:
    """
    Open the context of one trial in this thread.

    :param hyperparams: the config's hyperparameters
    :return: the context, filled in by :func:`sample_npg_params`
    """
    previous = getattr(_local, "context", None)
    _local.context = SearchContext(hyperparams=hyperparams)
    try:
        yield _local.context
    finally:
        _local.context = previous


def current_context() -> SearchContext | None:
    """:return: the context of the trial running in this thread, if any"""
    return getattr(_local, "context", None)


def policy_search_space(policy: Any) -> dict[str, list[Any]]:
    """
    :param policy: the config's policy, a registered alias (``sb3_npg.policies.POLICY_ALIASES``) or a class
    :return: the choices of the policy's own keyword arguments to search (``RFFPolicy``: ``n_features``)
    """
    policy_class = POLICY_ALIASES.get(policy) if isinstance(policy, str) else policy
    if not (isinstance(policy_class, type) and issubclass(policy_class, NPGPolicy)):
        return {}
    return policy_class.search_space


def sample_npg_params(trial: optuna.Trial, n_actions: int, n_envs: int, additional_args: dict) -> dict[str, Any]:
    """
    Sample NPG hyperparameters: the normalized step ``delta``, CG steps, ``gamma``, GAE ``lambda``, ``n_steps``,
    initial log-std, observation normalization and the policy's own search space (:func:`policy_search_space`;
    ``RFFPolicy``: the number of features).

    :param trial: the Optuna trial
    :param n_actions: action dimension (unused)
    :param n_envs: number of parallel envs; a batch is ``n_steps * n_envs`` samples
    :param additional_args: the zoo's extra arguments (unused)
    :return: keyword arguments of ``NPG`` (the normalization goes to the :class:`SearchContext`)
    """
    context = current_context()
    base = context.hyperparams if context is not None else {}
    trial.suggest_float("delta", 0.005, 0.5, log=True)
    trial.suggest_int("cg_max_steps", 1, 30)
    one_minus_gamma = trial.suggest_float("one_minus_gamma", 0.0005, 0.05, log=True)
    trial.suggest_float("one_minus_gae_lambda", 0.001, 0.2, log=True)
    n_steps_pow = trial.suggest_int("n_steps_pow", 8, 14)
    trial.suggest_float("log_std_init", -2.0, 0.5)
    trial.suggest_categorical("normalization", list(NORMALIZATION))
    for name, choices in policy_search_space(base.get("policy", "")).items():
        trial.suggest_categorical(name, choices)

    trial.set_user_attr("gamma", 1 - one_minus_gamma)
    trial.set_user_attr("n_steps", 2**n_steps_pow)
    trial.set_user_attr("samples_per_iteration", 2**n_steps_pow * n_envs)

    hyperparams = convert_npg_params(trial.params)
    normalize = hyperparams.pop("normalize")
    if context is not None:
        context.env_hyperparams = {"normalize": normalize, "gamma": hyperparams["gamma"]}
    # Extend the config's policy keyword arguments (value function, bandwidth, ...) instead of replacing them.
    hyperparams["policy_kwargs"] = {**(base.get("policy_kwargs") or {}), **hyperparams["policy_kwargs"]}
    return hyperparams


def convert_npg_params(sampled_params: dict[str, Any]) -> dict[str, Any]:
    """
    Turn the parameters of an NPG trial into config values (``gamma`` from ``one_minus_gamma``, ...).

    :param sampled_params: ``trial.params`` of a trial sampled by :func:`sample_npg_params`
    :return: hyperparameters in the zoo's config form, ``normalize`` included
    """
    policy_kwargs: dict[str, Any] = {"log_std_init": sampled_params["log_std_init"]}
    if sampled_params["normalization"] == "none":
        policy_kwargs["normalize_observations"] = False
    policy_kwargs.update({name: value for name, value in sampled_params.items() if name not in NPG_SEARCH_SPACE})
    return {
        "delta": sampled_params["delta"],
        "cg_max_steps": sampled_params["cg_max_steps"],
        "gamma": 1 - sampled_params["one_minus_gamma"],
        "gae_lambda": 1 - sampled_params["one_minus_gae_lambda"],
        "n_steps": 2 ** sampled_params["n_steps_pow"],
        "normalize": NORMALIZATION[sampled_params["normalization"]],
        "policy_kwargs": policy_kwargs,
    }
