"""The natural policy gradient step (Rajeswaran et al. 2017, eq. 2, 4, 5) without forming the score matrix."""

import math
from collections.abc import Callable
from dataclasses import dataclass

import torch as th
from sb3_contrib.common.utils import conjugate_gradient_solver
from torch.func import jvp, vjp

Params = dict[str, th.Tensor]

LOG_2PI = math.log(2.0 * math.pi)


def gaussian_log_prob(actions: th.Tensor, mean: th.Tensor, log_std: th.Tensor) -> th.Tensor:
    """:return: per-sample log-density of a diagonal Gaussian, summed over action dimensions, shape (N,)."""
    z = (actions - mean) * th.exp(-log_std)
    return (-0.5 * z * z - log_std - 0.5 * LOG_2PI).sum(dim=-1)


def gaussian_kl(mean_p: th.Tensor, log_std_p: th.Tensor, mean_q: th.Tensor, log_std_q: th.Tensor) -> th.Tensor:
    """:return: per-sample ``KL(p || q)`` between diagonal Gaussians, shape (N,)."""
    var_ratio = th.exp(2.0 * (log_std_p - log_std_q))
    mean_term = ((mean_p - mean_q) * th.exp(-log_std_q)) ** 2
    return 0.5 * (var_ratio + mean_term - 1.0 - 2.0 * (log_std_p - log_std_q)).sum(dim=-1)


def flatten(tensors: Params) -> th.Tensor:
    """:return: the tensors of a parameter dict concatenated into one flat vector (dict order)."""
    return th.cat([tensor.reshape(-1) for tensor in tensors.values()])


def unflatten(vector: th.Tensor, like: Params) -> Params:
    """:return: ``vector`` cut into tensors shaped like the values of ``like`` (inverse of :func:`flatten`)."""
    out, start = {}, 0
    for name, tensor in like.items():
        out[name] = vector[start : start + tensor.numel()].view_as(tensor)
        start += tensor.numel()
    return out


class FisherProducts:
    """
    Products with the empirical Fisher matrix of eq. 4, ``F = (1/N) sum_i s_i s_i^T`` with the per-sample
    scores ``s_i = grad log pi(a_i | s_i)``, plus damping: ``F v = (1/N) J^T (J v) + damping * v``.

    Subclasses give ``J v`` and ``J^T u`` without building the N x P score matrix ``J``, so memory stays O(N + P).
    """

    damping: float
    n_samples: int

    def jacobian_product(self, vector: th.Tensor) -> th.Tensor:
        """:return: ``J vector``, the directional derivative of every sample's log-likelihood, shape (N,)."""
        raise NotImplementedError

    def transpose_product(self, weights: th.Tensor) -> th.Tensor:
        """:return: ``J^T weights`` as a flat vector, i.e. ``sum_i weights_i * grad log pi(a_i | s_i)``."""
        raise NotImplementedError

    def __call__(self, vector: th.Tensor) -> th.Tensor:
        """:return: ``F vector`` (damping included)."""
        return self.transpose_product(self.jacobian_product(vector)) / self.n_samples + self.damping * vector


class EmpiricalFisher(FisherProducts):
    """
    Fisher products for any differentiable policy: ``J v`` is one forward-mode product (``torch.func.jvp``) and
    ``J^T u`` one backward pass (``torch.func.vjp``) of the per-sample log-likelihoods.

    :param log_likelihood: maps a parameter dict to the per-sample log-likelihoods, shape (N,)
    :param params: the current parameters (detached tensors)
    :param damping: added to the diagonal, keeps the conjugate gradient well posed
    """

    def __init__(self, log_likelihood: Callable[[Params], th.Tensor], params: Params, damping: float) -> None:
        self._log_likelihood = log_likelihood
        self._params = params
        self.damping = damping
        log_likelihoods, self._vjp = vjp(log_likelihood, params)
        self.n_samples = log_likelihoods.shape[0]

    def transpose_product(self, weights: th.Tensor) -> th.Tensor:
        return flatten(self._vjp(weights)[0])

    def jacobian_product(self, vector: th.Tensor) -> th.Tensor:
        return jvp(self._log_likelihood, (self._params,), (unflatten(vector, self._params),))[1]


class LinearGaussianFisher(FisherProducts):
    """
    Closed-form Fisher products for ``a ~ N(W y + b, diag(exp(log_std))^2)`` with fixed features ``y``.

    Per sample the scores are ``d/dmu = (a - mu) / sigma^2`` (times ``y`` for ``W``) and
    ``d/dlog_std = ((a - mu) / sigma)^2 - 1``, so ``J v`` and ``J^T u`` are one matrix product each. Written by
    hand because PyTorch's forward-mode ``jvp`` through a linear layer costs over ten matrix products here.

    :param features: the fixed features ``y``, shape (N, d)
    :param actions: the sampled actions, shape (N, m)
    :param params: current parameters, in the flat layout used for ``v``
    :param names: keys of ``params`` for the roles ``"weight"`` (m x d), ``"bias"`` (m) and ``"log_std"`` (m)
    :param damping: added to the diagonal
    """

    def __init__(
        self, features: th.Tensor, actions: th.Tensor, params: Params, names: dict[str, str], damping: float
    ) -> None:
        if set(names.values()) != set(params) or set(names) != {"weight", "bias", "log_std"}:
            raise ValueError(f"names must map weight, bias, log_std onto the keys of params {list(params)}")
        self._params, self._names, self.damping = params, names, damping
        self._role_of = {name: role for role, name in names.items()}
        self._features = features
        weight, bias, log_std = (params[names[role]] for role in ("weight", "bias", "log_std"))
        inv_std = th.exp(-log_std)
        standardized = (actions - features @ weight.T - bias) * inv_std
        self._mean_scores = standardized * inv_std
        self._log_std_scores = standardized * standardized - 1.0
        self.n_samples = features.shape[0]

    def jacobian_product(self, vector: th.Tensor) -> th.Tensor:
        v = unflatten(vector, self._params)
        mean_change = self._features @ v[self._names["weight"]].T + v[self._names["bias"]]
        return (self._mean_scores * mean_change).sum(dim=1) + self._log_std_scores @ v[self._names["log_std"]]

    def transpose_product(self, weights: th.Tensor) -> th.Tensor:
        weighted = self._mean_scores * weights[:, None]
        by_role = {
            "weight": weighted.T @ self._features,
            "bias": weighted.sum(dim=0),
            "log_std": self._log_std_scores.T @ weights,
        }
        return flatten({name: by_role[self._role_of[name]] for name in self._params})


class AnalyticGaussianFisher(EmpiricalFisher):
    """
    The Fisher information of a diagonal Gaussian policy in its analytic (expected) form: the expectation over
    actions of the score outer product, ``F = (1/N) sum_i [J_mu_i^T diag(sigma^-2) J_mu_i + 2 J_ls^T J_ls]``, where
    ``J_mu_i`` is the Jacobian of sample ``i``'s mean action and ``J_ls`` that of the log standard deviation.
    It is the Hessian of the KL divergence (what TRPO uses) and carries no action noise, unlike the empirical Fisher
    of eq. 4 that it replaces; the scores (``J``, ``J^T``, hence the policy gradient) stay those of the sampled
    actions.

    :param log_likelihood: maps a parameter dict to the per-sample log-likelihoods, shape (N,)
    :param mean_and_log_std: maps a parameter dict to the mean actions (N, m) and the log-std (m,)
    :param params: the current parameters (detached tensors)
    :param damping: added to the diagonal
    """

    def __init__(
        self,
        log_likelihood: Callable[[Params], th.Tensor],
        mean_and_log_std: Callable[[Params], tuple[th.Tensor, th.Tensor]],
        params: Params,
        damping: float,
    ) -> None:
        super().__init__(log_likelihood, params, damping)
        self._mean_and_log_std = mean_and_log_std
        (_, log_std), self._distribution_vjp = vjp(mean_and_log_std, params)
        self._inverse_variance = th.exp(-2.0 * log_std)

    def __call__(self, vector: th.Tensor) -> th.Tensor:
        _, (mean_change, log_std_change) = jvp(
            self._mean_and_log_std, (self._params,), (unflatten(vector, self._params),)
        )
        cotangents = (mean_change * self._inverse_variance / self.n_samples, 2.0 * log_std_change)
        return flatten(self._distribution_vjp(cotangents)[0]) + self.damping * vector


class LinearGaussianAnalyticFisher(LinearGaussianFisher):
    """
    Closed form of :class:`AnalyticGaussianFisher` for ``a ~ N(W y + b, diag(exp(log_std))^2)`` with fixed features
    ``y``: ``F v`` is ``(y v_W^T + v_b) sigma^-2`` projected back on ``y`` (two matrix products), plus ``2 v_ls``.
    Same parameters as :class:`LinearGaussianFisher`.
    """

    def __init__(
        self, features: th.Tensor, actions: th.Tensor, params: Params, names: dict[str, str], damping: float
    ) -> None:
        super().__init__(features, actions, params, names, damping)
        self._inverse_variance = th.exp(-2.0 * params[names["log_std"]])

    def __call__(self, vector: th.Tensor) -> th.Tensor:
        v = unflatten(vector, self._params)
        mean_change = self._features @ v[self._names["weight"]].T + v[self._names["bias"]]
        weighted = mean_change * self._inverse_variance / self.n_samples
        by_role = {
            "weight": weighted.T @ self._features,
            "bias": weighted.sum(dim=0),
            "log_std": 2.0 * v[self._names["log_std"]],
        }
        return flatten({name: by_role[self._role_of[name]] for name in self._params}) + self.damping * vector


@dataclass
class NaturalStep:
    """One policy update: ``theta += step_size * direction``, or nothing when ``skipped``."""

    gradient: th.Tensor
    direction: th.Tensor
    step_size: float
    skipped: bool
    reason: str = ""

    @property
    def update(self) -> th.Tensor:
        """:return: the change of the flat parameter vector (zeros when skipped)."""
        return th.zeros_like(self.direction) if self.skipped else self.step_size * self.direction


def natural_gradient_step(
    fisher: Callable[[th.Tensor], th.Tensor],
    gradient: th.Tensor,
    delta: float,
    cg_max_steps: int,
    fixed_step_size: float | None = None,
) -> NaturalStep:
    """
    Solve ``x = F^-1 g`` by conjugate gradient and scale it (eq. 5).

    Normalized mode (default): ``step_size = sqrt(delta / x^T F x)``, so the applied step ``dtheta`` satisfies
    ``dtheta^T F dtheta = delta`` exactly; for an exact solve ``x^T F x = g^T F^-1 g`` as in the paper, and
    measuring it with ``F`` keeps the trust region exact when CG stops early.
    With ``cg_max_steps=0`` the direction is ``g`` itself: the normalized vanilla gradient (REINFORCE, Fig. 4b).
    Fixed mode (Appendix A): ``step_size = fixed_step_size``, i.e. ``theta += alpha F^-1 g``.

    The step is skipped, never applied, when ``g^T x`` or ``x^T F x`` is not finite or not positive.

    :param fisher: function computing ``F v`` (damping included)
    :param gradient: the policy gradient ``g``
    :param delta: normalized step size (KL-like trust region radius)
    :param cg_max_steps: conjugate gradient iterations, 0 for the vanilla gradient direction
    :param fixed_step_size: if given, the fixed step ``alpha`` instead of the normalized step
    :return: the step to apply
    """
    direction = gradient.clone() if cg_max_steps == 0 else conjugate_gradient_solver(fisher, gradient, cg_max_steps)
    gradient_dot_direction = float(gradient @ direction)
    quadratic = float(direction @ fisher(direction))
    for name, value in (("g^T F^-1 g", gradient_dot_direction), ("x^T F x", quadratic)):
        if not math.isfinite(value) or value <= 0.0:
            return NaturalStep(gradient, direction, 0.0, skipped=True, reason=f"{name} = {value}")
    step_size = fixed_step_size if fixed_step_size is not None else math.sqrt(delta / quadratic)
    return NaturalStep(gradient, direction, step_size, skipped=False)


#: Factor by which :func:`backtracking_line_search` shrinks the step each time (sb3-contrib TRPO's default).
LINE_SEARCH_SHRINK = 0.8


def backtracking_line_search(
    improvement_and_kl: Callable[[float], tuple[float, float]], max_kl: float, max_iter: int
) -> float | None:
    """
    TRPO's acceptance test on a proposed step (Schulman et al. 2015, appendix C): try the fractions
    ``1, 0.8, 0.8^2, ...`` of the step and keep the first that improves the surrogate and stays within the trust
    region. Written here rather than taken from sb3-contrib, whose line search is inlined in ``TRPO.train``.

    :param improvement_and_kl: maps a fraction of the step to (surrogate improvement, mean KL) after that step
    :param max_kl: largest mean KL accepted
    :param max_iter: fractions to try
    :return: the accepted fraction, or None if none was accepted
    """
    fraction = 1.0
    for _ in range(max_iter):
        improvement, kl = improvement_and_kl(fraction)
        if math.isfinite(improvement) and math.isfinite(kl) and improvement > 0.0 and kl <= max_kl:
            return fraction
        fraction *= LINE_SEARCH_SHRINK
    return None


def surrogate_and_kl(
    mean_and_log_std: Callable[[Params], tuple[th.Tensor, th.Tensor]],
    params: Params,
    update: th.Tensor,
    actions: th.Tensor,
    advantages: th.Tensor,
    old_mean: th.Tensor,
    old_log_std: th.Tensor,
) -> Callable[[float], tuple[float, float]]:
    """
    The test :func:`backtracking_line_search` applies to a Gaussian policy's step.

    :param mean_and_log_std: maps a parameter dict to the Gaussian's mean and log-std on the batch
    :param params: the current parameters
    :param update: the full step, a flat vector (:attr:`NaturalStep.update`)
    :param actions: the batch's actions
    :param advantages: their advantages
    :param old_mean: the mean before the step
    :param old_log_std: the log-std before the step
    :return: a map from a fraction of the step to the importance-weighted surrogate's improvement
        ``mean(A * pi_new / pi_old) - mean(A)`` and the mean KL after that fraction of the step
    """
    old_log_prob = gaussian_log_prob(actions, old_mean, old_log_std)
    full_update = unflatten(update, params)

    def improvement_and_kl(fraction: float) -> tuple[float, float]:
        candidate = {name: value + fraction * full_update[name] for name, value in params.items()}
        with th.no_grad():
            new_mean, new_log_std = mean_and_log_std(candidate)
            ratio = th.exp(gaussian_log_prob(actions, new_mean, new_log_std) - old_log_prob)
            improvement = (ratio * advantages).mean() - advantages.mean()
            kl = gaussian_kl(old_mean, old_log_std, new_mean, new_log_std).mean()
        return float(improvement), float(kl)

    return improvement_and_kl


def gradient_agreement(fisher: FisherProducts, advantages: th.Tensor, gradient: th.Tensor) -> float | None:
    """
    The cosine between the policy gradients of the batch's first and second half, a measure of the gradient's
    signal against its sampling noise (near 1: the batch agrees on the direction; near 0: the step follows noise).
    One extra product: the halves' sums make ``N * gradient``.

    :param fisher: the batch's Fisher products
    :param advantages: the batch's advantages
    :param gradient: the batch's policy gradient, ``J^T advantages / N``
    :return: the cosine, or None for a batch of one sample
    """
    half = advantages.shape[0] // 2
    if half == 0:
        return None
    first_half = advantages.clone()
    first_half[half:] = 0.0
    first_gradient = fisher.transpose_product(first_half)
    second_gradient = gradient * fisher.n_samples - first_gradient
    return th.nn.functional.cosine_similarity(first_gradient, second_gradient, dim=0).item()
