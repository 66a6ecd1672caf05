"""Tests of sb3_npg.value_functions: closed-form least squares and MLP regression."""

import pytest
import torch as th
from torch import nn

from sb3_npg.value_functions import StandardizedRegressor, fit_least_squares, fit_regression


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
