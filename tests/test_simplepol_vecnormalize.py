"""simplepol_envs.vecnormalize: loading VecNormalize statistics names the file that is not one."""

import pickle
from pathlib import Path

import gymnasium as gym
import pytest

from simplepol_envs.vecnormalize import load_vecnormalize


def make_pendulum() -> gym.Env:
    return gym.make("Pendulum-v1")


def test_a_garbage_vecnormalize_file_is_named_with_what_it_should_be(tmp_path: Path) -> None:
    garbage = tmp_path / "vecnormalize.pkl"
    garbage.write_bytes(bytes(range(256)))
    with pytest.raises(
        ValueError, match=r"VecNormalize file '.*vecnormalize\.pkl' cannot be read .*expected the \.pkl"
    ):
        load_vecnormalize(str(garbage), make_pendulum)


def test_a_pickle_of_something_else_is_named_as_not_vecnormalize_statistics(tmp_path: Path) -> None:
    other = tmp_path / "other.pkl"
    other.write_bytes(pickle.dumps({"mean": [0.0]}))
    with pytest.raises(ValueError, match=r"other\.pkl' holds a dict, not VecNormalize statistics"):
        load_vecnormalize(str(other), make_pendulum)


def test_a_missing_vecnormalize_file_is_named(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=r"nope\.pkl' does not exist"):
        load_vecnormalize(str(tmp_path / "nope.pkl"), make_pendulum)
