"""Tests of sb3_npg.value_functions: closed-form least squares and MLP regression."""

import pytest
import torch as th
from torch import nn

from sb3_npg.value_functions import (
    StandardizedRegressor,
    epoch_permutations,
    fit_least_squares,
    fit_regression,
    multi_tensor_steps,
)


def test_least_squares_recovers_a_linear_target():
    th.manual_seed(0)
    features = th.randn(500, 3)
    targets = features @ th.tensor([1.0, -2.0, 0.5]) + 3.0
    linear = nn.Linear(3, 1)
    mse = fit_least_squares(linear, features, targets, ridge=0.0)
    assert mse == pytest.approx(0.0, abs=1e-8)
    th.testing.assert_close(linear.weight.flatten(), th.tensor([1.0, -2.0, 0.5]), atol=1e-4, rtol=0)
    th.testing.assert_close(linear.bias, th.tensor([3.0]), atol=1e-4, rtol=0)


def test_least_squares_rejects_non_finite_targets():
    with pytest.raises(FloatingPointError):
        fit_least_squares(nn.Linear(2, 1), th.randn(10, 2), th.full((10,), float("nan")), ridge=1e-5)


def test_regression_reduces_the_loss():
    th.manual_seed(0)
    inputs = th.randn(256, 2)
    targets = inputs[:, 0] ** 2 + inputs[:, 1]
    net = nn.Sequential(nn.Linear(2, 32), nn.Tanh(), nn.Linear(32, 1))
    optimizer = th.optim.Adam(net.parameters(), lr=1e-2)
    first = fit_regression(net, optimizer, inputs, targets, n_epochs=1, batch_size=64)
    last = fit_regression(net, optimizer, inputs, targets, n_epochs=50, batch_size=64)
    assert last < 0.25 * first


def test_standardized_regressor_fits_large_targets_quickly():
    th.manual_seed(0)
    inputs = th.randn(512, 2)
    targets = 500.0 + 50.0 * inputs[:, 0]
    net = StandardizedRegressor(nn.Sequential(nn.Linear(2, 16), nn.Tanh(), nn.Linear(16, 1)))
    optimizer = th.optim.Adam(net.parameters(), lr=1e-2)
    mse = fit_regression(net, optimizer, inputs, targets, n_epochs=20, batch_size=64)
    assert float(net.shift) == pytest.approx(float(targets.mean()))
    assert float(net.scale) == pytest.approx(float(targets.std()), rel=1e-4)
    assert mse < 0.05 * float(targets.var())  # reported in the targets' units
    predictions = net(inputs).flatten().detach()
    assert float(((predictions - targets) ** 2).mean()) == pytest.approx(mse, rel=0.5)


def plain_fit(net: StandardizedRegressor, optimizer, inputs, targets, n_epochs: int, batch_size: int) -> float:
    """The fit written plainly: a gather per minibatch, the optimizer as configured, a loss read per minibatch."""
    net.shift.fill_(float(targets.mean()))
    net.scale.fill_(float(targets.std()) + 1e-6)
    targets = (targets - net.shift) / net.scale
    losses = []
    for _ in range(n_epochs):
        losses = []
        for index in th.randperm(inputs.shape[0]).split(batch_size):
            loss = nn.functional.mse_loss(net.net(inputs[index]).flatten(), targets[index])
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
            losses.append(loss.item())
    return float(net.scale) ** 2 * sum(losses) / len(losses)


@pytest.mark.parametrize("optimizer_kwargs", [{}, {"foreach": False}, {"betas": (0.8, 0.9), "eps": 1e-6}])
def test_regression_gives_the_plain_loops_numbers_bit_for_bit(optimizer_kwargs):
    results = []
    for fit in (fit_regression, plain_fit):
        th.manual_seed(0)
        inputs, targets = th.randn(1000, 5), 100.0 + 30.0 * th.randn(1000)
        net = StandardizedRegressor(
            nn.Sequential(nn.Linear(5, 16), nn.Tanh(), nn.Linear(16, 16), nn.Tanh(), nn.Linear(16, 1))
        )
        optimizer = th.optim.Adam(net.parameters(), lr=1e-3, **optimizer_kwargs)
        losses = [fit(net, optimizer, inputs, targets, 3, 64) for _ in range(2)]  # the second with Adam's moments
        results.append((losses, [p.detach().clone() for p in net.parameters()], optimizer.state_dict()))
    (losses, weights, state), (plain_losses, plain_weights, plain_state) = results
    assert losses == plain_losses
    assert all(th.equal(a, b) for a, b in zip(weights, plain_weights, strict=True))
    assert state["param_groups"] == plain_state["param_groups"]  # foreach as configured: what is saved is unchanged
    for moments, plain_moments in zip(state["state"].values(), plain_state["state"].values(), strict=True):
        assert all(th.equal(moments[key], plain_moments[key]) for key in ("step", "exp_avg", "exp_avg_sq"))


def test_multi_tensor_steps_only_for_a_cpu_adam_left_at_its_default():
    net = nn.Linear(2, 1)
    for optimizer, during in [
        (th.optim.Adam(net.parameters()), True),
        (th.optim.Adam(net.parameters(), foreach=False), False),
        (th.optim.SGD(net.parameters(), lr=0.1), None),
    ]:
        before = optimizer.param_groups[0]["foreach"]
        with multi_tensor_steps(optimizer):
            assert optimizer.param_groups[0]["foreach"] is (before if during is None else during)
        assert optimizer.param_groups[0]["foreach"] is before


def test_regression_with_permutations_drawn_beforehand_matches_drawing_them_per_epoch():
    def fit(drawn_first: bool) -> tuple[th.Tensor, float, th.Tensor]:
        th.manual_seed(0)
        net = StandardizedRegressor(nn.Sequential(nn.Linear(3, 16), nn.Tanh(), nn.Linear(16, 1)))
        optimizer = th.optim.Adam(net.parameters(), lr=1e-2)
        inputs, targets = th.randn(300, 3), 10.0 * th.randn(300)
        permutations = epoch_permutations(300, 4) if drawn_first else None
        loss = fit_regression(net, optimizer, inputs, targets, 4, 64, permutations=permutations)
        weights = th.cat([parameter.detach().flatten() for parameter in net.parameters()])
        return weights, loss, th.randn(3)  # the generator's state after the fit

    (weights, loss, after), (weights_first, loss_first, after_first) = fit(False), fit(True)
    assert th.equal(weights, weights_first) and loss == loss_first
    assert th.equal(after, after_first)


def test_regression_rejects_permutations_of_another_epoch_count():
    net = nn.Linear(2, 1)
    with pytest.raises(ValueError, match="2 permutations for 3 epochs"):
        fit_regression(
            net, th.optim.Adam(net.parameters()), th.randn(8, 2), th.randn(8), 3, 4, epoch_permutations(8, 2)
        )
