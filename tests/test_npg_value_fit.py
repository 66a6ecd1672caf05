"""Tests of sb3_npg.npg's value fit beside the next rollout: the numbers and saves of a fit in line, and its errors."""

import threading
from pathlib import Path

import pytest
import torch as th
from stable_baselines3.common.callbacks import BaseCallback

import sb3_npg.policies
from sb3_npg import NPG

PENDULUM = "Pendulum-v1"


class FitValueFunctionInLine(BaseCallback):
    """Waits for the value fit before each rollout, so that it never runs beside one."""

    def _on_rollout_start(self) -> None:
        self.model.finish_value_fit()

    def _on_step(self) -> bool:
        return True


class SaveAtStep(BaseCallback):
    """Saves the model once, at a given step count (as a ``CheckpointCallback`` does)."""

    def __init__(self, path: Path, at_step: int) -> None:
        super().__init__()
        self.path, self.at_step = path, at_step

    def _on_step(self) -> bool:
        if self.num_timesteps == self.at_step:
            self.model.save(self.path)
        return True


@pytest.mark.parametrize("value_function", ["mlp", "quadratic"])
def test_value_fit_beside_the_rollout_gives_the_numbers_and_saves_of_a_fit_in_line(value_function, tmp_path):
    # A long fit (400 minibatches) and a save at the first step of the third rollout: the save comes while the
    # second batch's fit would still be running, had the save not waited for it.
    kwargs = dict(
        n_steps=256, seed=0, n_critic_updates=50, batch_size=32, policy_kwargs={"value_function": value_function}
    )
    states = {}
    for name, callbacks in (("beside", []), ("in_line", [FitValueFunctionInLine()])):
        model = NPG("LinearPolicy", PENDULUM, **kwargs)
        model.learn(256 * 4, callback=[*callbacks, SaveAtStep(tmp_path / name, at_step=2 * 256 + 1)])
        saved = NPG.load(tmp_path / f"{name}.zip").policy.state_dict()
        states[name] = (model.policy.state_dict(), saved, model.logger.name_to_value["train/value_loss"])
        assert not [thread for thread in threading.enumerate() if thread.name.startswith("npg-value-fit")]
    (final, saved, loss), (final_in_line, saved_in_line, loss_in_line) = states["beside"], states["in_line"]
    assert all(th.equal(final[key], final_in_line[key]) for key in final)
    assert all(th.equal(saved[key], saved_in_line[key]) for key in saved)
    assert loss == loss_in_line


def test_an_error_of_the_value_fit_stops_learn_and_leaves_no_thread(monkeypatch):
    def failing_fit(*args, **kwargs):
        raise FloatingPointError("value fit failed")

    monkeypatch.setattr(sb3_npg.policies, "fit_regression", failing_fit)
    model = NPG("LinearPolicy", PENDULUM, n_steps=256, seed=0)
    with pytest.raises(FloatingPointError, match="value fit failed"):
        model.learn(256 * 3)
    assert model.num_timesteps == 512  # raised when the second batch's values needed the fit
    with pytest.raises(FloatingPointError, match="value fit failed"):
        model.learn(256)  # the last iteration's fit, waited for when learn returns
    assert not [thread for thread in threading.enumerate() if thread.name.startswith("npg-value-fit")]
