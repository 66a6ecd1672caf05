"""
NPG's hyperparameters, each declared once: its rule (a test and what it must be) is what the constructor, ``NPG.load``
and the checks of a loaded model apply, and what ``tests/test_hyperparameters.py`` holds against the constructor's
signature and its documented ``:param:`` entries.
"""

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from stable_baselines3.common.buffers import RolloutBuffer
from stable_baselines3.common.type_aliases import Schedule

#: The Fisher estimators ``NPG(fisher=...)`` takes.
FISHER_ESTIMATORS = ("empirical", "analytic")
#: The keys ``NPG(sampler_kwargs=...)`` takes.
SAMPLER_KWARGS = ("ray_address", "timeout")


def is_int(value: Any) -> bool:
    """:return: whether ``value`` is an integer (Python's or NumPy's), a boolean excluded (``True == 1``)"""
    return isinstance(value, int | np.integer) and not isinstance(value, bool | np.bool_)


def is_number(value: Any) -> bool:
    """:return: whether ``value`` is a real number (Python's or NumPy's), a boolean excluded (``True == 1``)"""
    return isinstance(value, int | float | np.integer | np.floating) and not isinstance(value, bool | np.bool_)


def check_sampler_kwargs(sampler_kwargs: Any) -> bool:
    """:return: whether ``sampler_kwargs`` is None or a dict of known keys with valid values"""
    if sampler_kwargs is None:
        return True
    if not isinstance(sampler_kwargs, dict) or not set(sampler_kwargs) <= set(SAMPLER_KWARGS):
        return False
    address, timeout = sampler_kwargs.get("ray_address"), sampler_kwargs.get("timeout")
    valid_timeout = timeout is None or (
        isinstance(timeout, int | float) and not isinstance(timeout, bool) and np.isfinite(timeout) and timeout > 0
    )
    return (address is None or (isinstance(address, str) and address != "")) and valid_timeout


def _non_negative(value: Any) -> bool:
    return is_number(value) and math.isfinite(value) and value >= 0


@dataclass(frozen=True)
class Rule:
    """
    What one hyperparameter must be.

    :param test: whether a value is valid (a ``TypeError`` it raises counts as invalid)
    :param expected: what it must be, for the error
    """

    test: Callable[[Any], bool]
    expected: str

    def holds(self, value: Any) -> bool:
        """:return: whether ``value`` is valid"""
        try:
            return bool(self.test(value))
        except TypeError:
            return False


#: Hyperparameter of ``NPG`` -> its rule. Booleans are rejected where a number is asked for (``True == 1``).
HYPERPARAMETER_RULES: dict[str, Rule] = {
    "rollout_buffer_class": Rule(
        lambda v: v is None or (isinstance(v, type) and issubclass(v, RolloutBuffer)),
        "SB3's RolloutBuffer or a subclass of it (NPG needs Box observations and fills the buffer's arrays)",
    ),
    "seed": Rule(lambda v: v is None or is_int(v), "an integer or None"),
    # 0 is what rl-zoo's enjoy loads with: no value-function updates.
    "learning_rate": Rule(lambda v: callable(v) or _non_negative(v), "a number >= 0"),
    "delta": Rule(
        lambda v: callable(v) or (is_number(v) and math.isfinite(v) and v > 0),
        "a positive number or a schedule (a function of the remaining progress)",
    ),
    "cg_max_steps": Rule(lambda v: is_int(v) and v >= 0, "an integer >= 0"),
    "cg_damping": Rule(_non_negative, "a number >= 0"),
    "fisher": Rule(lambda v: isinstance(v, str) and v in FISHER_ESTIMATORS, f"one of {FISHER_ESTIMATORS}"),
    "fixed_step_size": Rule(
        lambda v: v is None or (is_number(v) and math.isfinite(v) and v > 0), "None or a positive number"
    ),
    "line_search_max_iter": Rule(lambda v: is_int(v) and v >= 0, "an integer >= 0"),
    "gamma": Rule(lambda v: is_number(v) and 0 < v <= 1, "in (0, 1]"),
    "gae_lambda": Rule(lambda v: is_number(v) and 0 <= v <= 1, "in [0, 1]"),
    "n_steps": Rule(lambda v: is_int(v) and v >= 1, "an integer >= 1"),
    "normalize_advantage": Rule(lambda v: isinstance(v, bool | np.bool_), "True or False"),
    "n_critic_updates": Rule(lambda v: is_int(v) and v >= 0, "an integer >= 0"),
    "batch_size": Rule(lambda v: is_int(v) and v >= 1, "an integer >= 1"),
    "vf_ridge": Rule(_non_negative, "a number >= 0"),
    "n_workers": Rule(lambda v: is_int(v) and v >= 1, "an integer >= 1"),
    "sampler_kwargs": Rule(
        check_sampler_kwargs,
        "None or a dict with 'ray_address' (a non-empty str or None) and 'timeout' (seconds > 0 or None)",
    ),
}


def check_hyperparameters(values: dict[str, Any]) -> None:
    """
    :param values: hyperparameters by name (names without a rule are not checked)
    :raises ValueError: naming the first invalid hyperparameter, in the order of :data:`HYPERPARAMETER_RULES`
    """
    for name, rule in HYPERPARAMETER_RULES.items():
        if name in values and not rule.holds(values[name]):
            raise ValueError(f"NPG: {name} must be {rule.expected}, got {values[name]!r}")


def scheduled_delta(delta: float | Schedule, progress_remaining: float) -> float:
    """
    :param delta: NPG's ``delta``: a number, or a schedule of the remaining progress
    :param progress_remaining: 1 at the start of ``learn``, 0 at its end
    :return: this iteration's ``delta``: the number, or the schedule's value at ``progress_remaining``
    :raises ValueError: if the schedule gives a negative or non-finite value (0, the end of a linear schedule,
        is a step of size 0)
    """
    if not callable(delta):
        return float(delta)
    value = delta(progress_remaining)
    if not _non_negative(value):
        raise ValueError(
            f"NPG: the delta schedule {delta!r} gave {value!r} at remaining progress "
            f"{progress_remaining:.3f}; it must give a number >= 0"
        )
    return float(value)
