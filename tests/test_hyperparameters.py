"""
Tests of sb3_npg.hyperparameters: each hyperparameter is declared once. Its rule names a parameter of ``NPG`` that its
docstring documents, and the constructor and ``NPG.load`` check every rule.
"""

import inspect
import re

import numpy as np
import pytest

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
