"""
Tests of sb3_npg.hyperparameters: each hyperparameter is declared once. Its rule names a parameter of ``NPG`` that its
docstring documents, and the constructor and ``NPG.load`` check every rule.
"""

import inspect
import re

import numpy as np
import pytest
import torch

import sb3_npg.npg
from sb3_npg import NPG
from sb3_npg.hyperparameters import HYPERPARAMETER_RULES, check_hyperparameters, is_int, is_number

PENDULUM = "Pendulum-v1"


def signature_parameters() -> list[str]:
    return [name for name in inspect.signature(NPG.__init__).parameters if name != "self"]


def documented_parameters() -> list[str]:
    assert NPG.__doc__ is not None
    return re.findall(r"^\s*:param (\w+):", NPG.__doc__, flags=re.MULTILINE)


def test_the_docstring_documents_every_parameter_of_the_signature_once_and_in_its_order():
    assert documented_parameters() == signature_parameters()


def test_every_rule_names_a_documented_parameter_of_the_signature():
    undocumented = [name for name in HYPERPARAMETER_RULES if name not in documented_parameters()]
    unknown = [name for name in HYPERPARAMETER_RULES if name not in signature_parameters()]
    assert undocumented == [] and unknown == []


@pytest.fixture
def checked_names(monkeypatch: pytest.MonkeyPatch) -> list[list[str]]:
    calls: list[list[str]] = []

    def recording(values):
        calls.append(list(values))
        check_hyperparameters(values)

    monkeypatch.setattr(sb3_npg.npg, "check_hyperparameters", recording)
    return calls


def test_the_constructor_and_load_check_every_rule(checked_names, tmp_path):
    NPG("LinearPolicy", PENDULUM, n_steps=64, seed=0).save(tmp_path / "model.zip")
    assert checked_names == [list(HYPERPARAMETER_RULES)]
    NPG.load(tmp_path / "model.zip")  # SB3 builds the model with the defaults, then sets the saved values
    assert checked_names == [list(HYPERPARAMETER_RULES)] * 3


@pytest.mark.parametrize("name", list(HYPERPARAMETER_RULES))
def test_a_value_against_a_rule_is_refused_with_the_rule_in_the_error(name):
    rule = HYPERPARAMETER_RULES[name]
    with pytest.raises(ValueError, match=rf"NPG: {name} must be {re.escape(rule.expected)}, got"):
        check_hyperparameters({name: object()})


def test_the_number_checks_refuse_booleans():
    assert is_int(3) and is_int(np.int64(3)) and not is_int(True) and not is_int(3.0)
    assert is_number(0.5) and is_number(np.float32(0.5)) and is_number(2) and not is_number(np.bool_(True))


@pytest.mark.parametrize("value", [0, True, 2.5, float("nan"), "64"])
def test_stats_window_size_must_be_an_integer_of_at_least_one(value):
    with pytest.raises(ValueError, match=r"NPG: stats_window_size must be an integer >= 1, got"):
        NPG("LinearPolicy", PENDULUM, stats_window_size=value)


@pytest.mark.parametrize("name", ["policy_kwargs", "rollout_buffer_kwargs"])
def test_policy_and_rollout_buffer_kwargs_must_be_dicts_or_none(name):
    with pytest.raises(ValueError, match=rf"NPG: {name} must be None or a dict, got \[1\]"):
        NPG("LinearPolicy", PENDULUM, **{name: [1]})


def test_a_device_this_machine_lacks_is_refused_instead_of_falling_back_to_the_cpu(monkeypatch, tmp_path):
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    with pytest.raises(ValueError, match=r"NPG: device must be 'auto' or a PyTorch device of this machine .*'cuda'"):
        NPG("LinearPolicy", PENDULUM, device="cuda")
    for name in ("gpu", 0):
        with pytest.raises(ValueError, match=r"NPG: device must be"):
            NPG("LinearPolicy", PENDULUM, device=name)
    model = NPG("LinearPolicy", PENDULUM, n_steps=64, device="auto")
    assert model.device == torch.device("cpu")
    model.save(tmp_path / "model.zip")
    with pytest.raises(ValueError, match=r"NPG.load: device must be .*'cuda:0'"):
        NPG.load(tmp_path / "model.zip", device="cuda:0")
    assert NPG.load(tmp_path / "model.zip", device=torch.device("cpu")).device == torch.device("cpu")


def test_learn_refuses_a_log_interval_below_one_and_a_callback_that_is_none_of_sb3s():
    model = NPG("LinearPolicy", PENDULUM, n_steps=32, seed=0)
    with pytest.raises(ValueError, match=r"NPG.learn: log_interval must be an integer >= 1 or None \(no logs\), got 0"):
        model.learn(32, log_interval=0)
    with pytest.raises(ValueError, match=r"NPG.learn: callback must be None, a BaseCallback, .*got 42"):
        model.learn(32, callback=42)
    with pytest.raises(ValueError, match=r"NPG\.learn: callback must be"):
        model.learn(32, callback=[42])
    calls = []
    model.learn(64, log_interval=None, callback=lambda locals_, globals_: calls.append(1) or True)  # SB3 takes both
    assert model.num_timesteps == 64 and len(calls) == 64


def test_load_names_a_custom_object_or_keyword_that_breaks_a_rule(tmp_path):
    NPG("LinearPolicy", PENDULUM, n_steps=64, seed=0).save(tmp_path / "model.zip")
    with pytest.raises(ValueError, match=r"NPG.load: n_steps \(in custom_objects or the keyword arguments\) must be"):
        NPG.load(tmp_path / "model.zip", custom_objects={"n_steps": "x"})
    with pytest.raises(ValueError, match=r"NPG.load: stats_window_size .* must be an integer >= 1, got 0"):
        NPG.load(tmp_path / "model.zip", stats_window_size=0)
    assert NPG.load(tmp_path / "model.zip", custom_objects={"n_steps": 128}).n_steps == 128
