"""Fitting the value function baseline: regression for an MLP, closed-form least squares for linear features."""

import contextlib
from collections.abc import Iterator, Sequence

import torch as th
from torch import nn


def fit_least_squares(linear: nn.Linear, features: th.Tensor, targets: th.Tensor, ridge: float) -> float:
    """
    Fit ``linear`` (weight and bias) to ``targets`` by ridge regression, in closed form.

    The normal equations are solved in float64 with ``ridge * trace/dim`` added to the diagonal, scaled so the
    regularisation is independent of the features' magnitude.

    :param linear: a ``Linear(features_dim, 1)`` layer, overwritten in place
    :param features: inputs, shape (N, features_dim)
    :param targets: regression targets, shape (N,)
    :param ridge: relative ridge coefficient
    :return: the mean squared error after the fit
    """
    design = th.cat([features, th.ones_like(features[:, :1])], dim=1).to(th.float64)
    gram = design.T @ design / design.shape[0]
    gram += ridge * (gram.diagonal().mean() + 1e-12) * th.eye(gram.shape[0], dtype=th.float64)
    solution = th.linalg.solve(gram, design.T @ targets.to(th.float64) / design.shape[0])
    if not bool(th.isfinite(solution).all()):
        raise FloatingPointError("least-squares value fit produced non-finite weights")
    with th.no_grad():
        linear.weight.copy_(solution[:-1].reshape(1, -1).to(linear.weight.dtype))
        linear.bias.copy_(solution[-1:].to(linear.bias.dtype))
    residual = design @ solution - targets.to(th.float64)
    return float((residual * residual).mean())


class StandardizedRegressor(nn.Module):
    """
    A regression network that predicts in standardized units: ``f(x) = shift + scale * net(x)``.

    :func:`fit_regression` sets ``shift`` and ``scale`` to the mean and standard deviation of each batch's
    targets before fitting, so the network always learns targets of unit scale. Without this an MLP value
    function whose returns are in the hundreds needs thousands of Adam steps just to move its output bias.

    :param net: the network, mapping inputs (N, d) to (N, 1)
    """

    def __init__(self, net: nn.Module) -> None:
        super().__init__()
        self.net = net
        self.register_buffer("shift", th.zeros(()))
        self.register_buffer("scale", th.ones(()))

    def forward(self, inputs: th.Tensor) -> th.Tensor:
        return self.shift + self.scale * self.net(inputs)


def fit_regression(
    net: nn.Module,
    optimizer: th.optim.Optimizer,
    inputs: th.Tensor,
    targets: th.Tensor,
    n_epochs: int,
    batch_size: int,
    permutations: Sequence[th.Tensor] | None = None,
) -> float:
    """
    Fit ``net`` to ``targets`` by minibatch gradient descent on the mean squared error.

    :param net: maps inputs (N, d) to predictions (N, 1); a :class:`StandardizedRegressor` is first re-centred
        on the targets' mean and standard deviation
    :param optimizer: optimizer over ``net``'s parameters
    :param inputs: inputs, shape (N, d)
    :param targets: targets, shape (N,)
    :param n_epochs: passes over the data
    :param batch_size: minibatch size
    :param permutations: the order of the samples in each epoch (``n_epochs`` permutations of ``range(N)``), or None
        to draw them with ``th.randperm`` at the start of each epoch; drawn beforehand (:func:`epoch_permutations`),
        the same draws leave PyTorch's global generator in the same state, so the fit may run in another thread
    :return: the mean minibatch loss of the last epoch, in the targets' units (0 when ``n_epochs`` is 0)
    """
    n_samples = inputs.shape[0]
    if permutations is not None and len(permutations) != n_epochs:
        raise ValueError(f"fit_regression: {len(permutations)} permutations for {n_epochs} epochs")
    unit = 1.0
    if isinstance(net, StandardizedRegressor):
        net.shift.fill_(float(targets.mean()))
        net.scale.fill_(float(targets.std()) + 1e-6 if n_samples > 1 else 1.0)
        targets = (targets - net.shift) / net.scale
        unit = float(net.scale) ** 2
        net = net.net
    losses: list[th.Tensor] = []
    with multi_tensor_steps(optimizer):
        for epoch in range(n_epochs):
            losses = []
            permutation = th.randperm(n_samples) if permutations is None else permutations[epoch]
            # The epoch's rows gathered once and cut into minibatches: the same rows as one gather per minibatch.
            for batch_inputs, batch_targets in zip(
                inputs[permutation].split(batch_size), targets[permutation].split(batch_size), strict=True
            ):
                loss = nn.functional.mse_loss(net(batch_inputs).flatten(), batch_targets)
                optimizer.zero_grad()
                loss.backward()
                optimizer.step()
                losses.append(loss.detach())
    # Only the last epoch's losses are reported: read once, summed as Python floats in order (as item() by item()).
    return unit * sum(th.stack(losses).tolist()) / len(losses) if losses else 0.0


def epoch_permutations(n_samples: int, n_epochs: int) -> list[th.Tensor]:
    """
    :param n_samples: samples of the batch
    :param n_epochs: passes over it
    :return: the per-epoch sample orders that :func:`fit_regression` would draw, drawn now, in the same order
    """
    return [th.randperm(n_samples) for _ in range(n_epochs)]


@contextlib.contextmanager
def multi_tensor_steps(optimizer: th.optim.Optimizer) -> Iterator[None]:
    """
    Let a CPU ``Adam`` left at ``foreach=None`` take multi-tensor steps while the context lasts; other optimizers and
    settings are left alone.

    Why: on the CPU ``foreach=None`` means Adam's loop over the parameters in Python; its multi-tensor form runs the
    same per-tensor kernels, in the same order, with that loop in C++, so the numbers are the same (tested) and an
    Adam step of the default value MLP takes about a quarter less time (measured: a tenth of the fit). The setting is
    restored after, so what is saved is unchanged.

    :param optimizer: the value function's optimizer
    """
    groups = []
    if type(optimizer) is th.optim.Adam:
        groups = [
            group
            for group in optimizer.param_groups
            if group["foreach"] is None
            and not (group["fused"] or group["capturable"] or group["differentiable"])
            and all(param.device.type == "cpu" for param in group["params"])
        ]
    for group in groups:
        group["foreach"] = True
    try:
        yield
    finally:
        for group in groups:
            group["foreach"] = None
