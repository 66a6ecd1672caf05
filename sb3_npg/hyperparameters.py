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
import torch as th
from stable_baselines3.common.buffers import RolloutBuffer
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.type_aliases import Schedule
from stable_baselines3.common.vec_env import VecEnv, VecNormalize, unwrap_vec_normalize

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
    valid_timeout = timeout is None or (is_number(timeout) and math.isfinite(timeout) and timeout > 0)
    return (address is None or (isinstance(address, str) and address != "")) and valid_timeout


def _non_negative(value: Any) -> bool:
    return is_number(value) and math.isfinite(value) and value >= 0


def device_available(device: Any) -> bool:
    """
    :param device: a PyTorch device, or its name
    :return: whether it is ``"auto"`` or a device of this machine (SB3's ``get_device`` would fall back to the CPU
        from a CUDA device this machine lacks, with nothing said)
    """
    if isinstance(device, str) and device == "auto":
        return True
    if not isinstance(device, str | th.device):
        return False
    try:
        device = th.device(device)
    except RuntimeError:  # not a device name
        return False
    if device.type == "cuda":
        return th.cuda.is_available() and (device.index is None or device.index < th.cuda.device_count())
    if device.type == "mps":
        return th.backends.mps.is_available()
    return device.type == "cpu"


def _callback(value: Any) -> bool:
    """What SB3's ``learn`` makes a callback of: None, a ``BaseCallback``, a list of them or a function."""
    if isinstance(value, list):
        return all(isinstance(item, BaseCallback) for item in value)
    return value is None or isinstance(value, BaseCallback) or callable(value)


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
    "rollout_buffer_kwargs": Rule(lambda v: v is None or isinstance(v, dict), "None or a dict"),
    "stats_window_size": Rule(lambda v: is_int(v) and v >= 1, "an integer >= 1"),
    "policy_kwargs": Rule(lambda v: v is None or isinstance(v, dict), "None or a dict"),
    "device": Rule(device_available, "'auto' or a PyTorch device of this machine ('cpu', or 'cuda' where CUDA is)"),
}

#: Where a model keeps a hyperparameter whose attribute is not its name (what ``NPG.load`` checks).
SAVED_AS = {"stats_window_size": "_stats_window_size"}

#: The arguments of ``NPG.learn`` besides ``total_timesteps`` -> their rules (SB3's ``learn`` takes the same).
LEARN_RULES: dict[str, Rule] = {
    "log_interval": Rule(lambda v: v is None or (is_int(v) and v >= 1), "an integer >= 1 or None (no logs)"),
    "callback": Rule(_callback, "None, a BaseCallback, a list of BaseCallbacks or a function of (locals, globals)"),
}


def check_hyperparameters(
    values: dict[str, Any], rules: dict[str, Rule] = HYPERPARAMETER_RULES, who: str = "NPG"
) -> None:
    """
    :param values: hyperparameters (or other arguments) by name (names without a rule are not checked)
    :param rules: the rules to apply (:data:`HYPERPARAMETER_RULES`, or :data:`LEARN_RULES` for ``learn``)
    :param who: what takes them, for the error
    :raises ValueError: naming the first invalid one, in the order of ``rules``
    """
    for name, rule in rules.items():
        if name in values and not rule.holds(values[name]):
            raise ValueError(f"{who}: {name} must be {rule.expected}, got {values[name]!r}")


def saved_hyperparameters(model: Any) -> dict[str, Any]:
    """
    :param model: an NPG model
    :return: its hyperparameters by name, as :func:`check_hyperparameters` takes them
    """
    return {name: getattr(model, SAVED_AS.get(name, name)) for name in HYPERPARAMETER_RULES}


def check_load_arguments(device: Any, overrides: dict[str, Any]) -> None:
    """
    Check what ``NPG.load`` is given besides the zip, before SB3 builds the model with it.

    :param device: the device to load on
    :param overrides: ``custom_objects`` and the keyword arguments, by the attribute they set
    :raises ValueError: naming the first invalid one
    """
    if not HYPERPARAMETER_RULES["device"].holds(device):
        raise ValueError(f"NPG.load: device must be {HYPERPARAMETER_RULES['device'].expected}, got {device!r}")
    names = {**{name: name for name in HYPERPARAMETER_RULES}, **{saved: name for name, saved in SAVED_AS.items()}}
    for key, value in overrides.items():
        rule = HYPERPARAMETER_RULES.get(names.get(key, ""))
        if rule is not None and not rule.holds(value):
            raise ValueError(
                f"NPG.load: {key} (in custom_objects or the keyword arguments) must be {rule.expected}, got {value!r}"
            )


def check_env_given(env: Any, init_setup_model: bool) -> None:
    """
    :param env: NPG's ``env`` argument
    :param init_setup_model: whether the model is to be built now (SB3's ``load`` builds it without an env first)
    :raises ValueError: when there is no env to build the model for
    """
    if env is None and init_setup_model:
        raise ValueError(
            "NPG: env is required (a gymnasium env, a VecEnv or a registered env id); to run a saved model without "
            "one, use NPG.load(path)"
        )


def check_observation_normalization(policy_normalizes: bool, env: VecEnv | Any) -> None:
    """
    Refuse a policy that normalizes its own observations in an env that normalizes them already (they would be
    normalized twice, and the policy would be trained on, or act on, what no env returns).

    :param policy_normalizes: the policy's ``normalize_observations``
    :param env: the model's env (a ``VecNormalize`` anywhere in its wrappers counts), or None
    :raises ValueError: naming both normalizations and what to do
    """
    vec_normalize = unwrap_vec_normalize(env) if isinstance(env, VecEnv) else None
    if policy_normalizes and isinstance(vec_normalize, VecNormalize) and vec_normalize.norm_obs:
        raise ValueError(
            "NPG: the policy normalizes its own observations (normalize_observations=True) and the env is a "
            "VecNormalize with norm_obs=True: observations would be normalized twice. Give the env without "
            "VecNormalize (or VecNormalize(..., norm_obs=False)), or train with "
            "policy_kwargs={'normalize_observations': False}"
        )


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
