"""Tests of sb3_npg.natural_gradient: Fisher-vector products, CG solve and the normalized step."""

import math

import pytest
import torch as th
from torch.func import functional_call, jacrev

from sb3_npg.actors import GaussianActor
from sb3_npg.natural_gradient import (
    LINE_SEARCH_SHRINK,
    AnalyticGaussianFisher,
    EmpiricalFisher,
    LinearGaussianAnalyticFisher,
    LinearGaussianFisher,
    backtracking_line_search,
    flatten,
    gaussian_log_prob,
    natural_gradient_step,
    unflatten,
)


def small_problem(net_arch: list[int], seed: int = 0):
    """A random Gaussian actor with random data: (log_likelihood, params, advantages)."""
    th.manual_seed(seed)
    actor = GaussianActor(features_dim=4, action_dim=2, net_arch=net_arch, activation_fn=th.nn.Tanh, log_std_init=-0.3)
    with th.no_grad():
        for param in actor.parameters():
            param.add_(0.3 * th.randn_like(param))
    features, actions, advantages = th.randn(64, 4), th.randn(64, 2), th.randn(64)
    params = {name: param.detach().clone() for name, param in actor.named_parameters()}

    def log_likelihood(p):
        mean, log_std = functional_call(actor, p, (features,))
        return gaussian_log_prob(actions, mean, log_std)

    log_likelihood.features, log_likelihood.actions = features, actions
    return log_likelihood, params, advantages


LINEAR_NAMES = {"weight": "action_net.weight", "bias": "action_net.bias", "log_std": "log_std"}


def closed_form(log_likelihood, params, damping):
    return LinearGaussianFisher(log_likelihood.features, log_likelihood.actions, params, LINEAR_NAMES, damping)


def explicit_fisher(log_likelihood, params, damping: float) -> th.Tensor:
    """The empirical Fisher built from the full N x P score matrix (what the product must never build)."""
    jacobian = jacrev(log_likelihood)(params)
    scores = th.cat([jacobian[name].reshape(jacobian[name].shape[0], -1) for name in params], dim=1)
    return scores.T @ scores / scores.shape[0] + damping * th.eye(scores.shape[1])


def test_closed_form_linear_fisher_matches_explicit_fisher():
    log_likelihood, params, advantages = small_problem([])
    fisher = closed_form(log_likelihood, params, damping=1e-3)
    matrix = explicit_fisher(log_likelihood, params, damping=1e-3)
    generic = EmpiricalFisher(log_likelihood, params, damping=1e-3)
    for _ in range(3):
        vector = th.randn(matrix.shape[0])
        th.testing.assert_close(fisher(vector), matrix @ vector, rtol=1e-4, atol=1e-5)
        th.testing.assert_close(fisher.jacobian_product(vector), generic.jacobian_product(vector), rtol=1e-4, atol=1e-5)
    th.testing.assert_close(fisher.transpose_product(advantages), generic.transpose_product(advantages))


def test_closed_form_rejects_a_wrong_layout():
    log_likelihood, params, _ = small_problem([])
    with pytest.raises(ValueError, match="names"):
        LinearGaussianFisher(log_likelihood.features, log_likelihood.actions, params, {"weight": "x"}, 0.0)


@pytest.mark.parametrize("net_arch", [[], [8]])
def test_fisher_vector_product_matches_explicit_fisher(net_arch):
    log_likelihood, params, _ = small_problem(net_arch)
    fisher = EmpiricalFisher(log_likelihood, params, damping=1e-3)
    matrix = explicit_fisher(log_likelihood, params, damping=1e-3)
    for _ in range(3):
        vector = th.randn(matrix.shape[0])
        th.testing.assert_close(fisher(vector), matrix @ vector, rtol=1e-4, atol=1e-5)


def test_transpose_product_is_the_policy_gradient():
    log_likelihood, params, advantages = small_problem([])
    fisher = EmpiricalFisher(log_likelihood, params, damping=0.0)
    expected = th.autograd.functional.jacobian(
        lambda v: (log_likelihood(unflatten(v, params)) * advantages).mean(), flatten(params)
    )
    th.testing.assert_close(fisher.transpose_product(advantages / 64), expected, rtol=1e-4, atol=1e-6)


@pytest.mark.parametrize("products", [EmpiricalFisher, closed_form])
def test_normalized_step_satisfies_the_trust_region(products):
    log_likelihood, params, advantages = small_problem([])
    fisher = products(log_likelihood, params, damping=1e-4)
    matrix = explicit_fisher(log_likelihood, params, damping=1e-4)
    gradient = fisher.transpose_product(advantages / 64)
    for cg_steps in (0, 3, 10):
        step = natural_gradient_step(fisher, gradient, delta=0.05, cg_max_steps=cg_steps)
        assert not step.skipped
        assert float(step.update @ matrix @ step.update) == pytest.approx(0.05, rel=1e-4)


def test_cg_with_enough_steps_matches_a_direct_solve():
    log_likelihood, params, advantages = small_problem([])
    fisher = EmpiricalFisher(log_likelihood, params, damping=1e-3)
    matrix = explicit_fisher(log_likelihood, params, damping=1e-3).double()
    gradient = fisher.transpose_product(advantages / 64)
    step = natural_gradient_step(fisher, gradient, delta=0.05, cg_max_steps=4 * matrix.shape[0])
    direct = th.linalg.solve(matrix, gradient.double()).float()
    th.testing.assert_close(step.direction, direct, rtol=2e-3, atol=1e-4)
    # and the paper's normalizer g^T F^-1 g equals the one measured with F
    assert float(gradient @ step.direction) == pytest.approx(float(step.direction @ fisher(step.direction)), rel=1e-3)


def test_zero_cg_steps_is_the_normalized_vanilla_gradient():
    log_likelihood, params, advantages = small_problem([])
    fisher = EmpiricalFisher(log_likelihood, params, damping=1e-4)
    gradient = fisher.transpose_product(advantages / 64)
    step = natural_gradient_step(fisher, gradient, delta=0.05, cg_max_steps=0)
    cosine = float(step.update @ gradient / (step.update.norm() * gradient.norm()))
    assert cosine == pytest.approx(1.0, abs=1e-6)


def test_fixed_step_size_scales_the_natural_gradient():
    log_likelihood, params, advantages = small_problem([])
    fisher = EmpiricalFisher(log_likelihood, params, damping=1e-4)
    gradient = fisher.transpose_product(advantages / 64)
    step = natural_gradient_step(fisher, gradient, delta=0.05, cg_max_steps=10, fixed_step_size=0.01)
    th.testing.assert_close(step.update, 0.01 * step.direction)


@pytest.mark.parametrize("bad", [math.nan, math.inf])
def test_non_finite_gradient_skips_the_step(bad):
    log_likelihood, params, advantages = small_problem([])
    fisher = EmpiricalFisher(log_likelihood, params, damping=1e-4)
    gradient = fisher.transpose_product(advantages / 64)
    gradient[0] = bad
    step = natural_gradient_step(fisher, gradient, delta=0.05, cg_max_steps=10)
    assert step.skipped
    assert th.equal(step.update, th.zeros_like(gradient))


def test_zero_gradient_skips_the_step():
    log_likelihood, params, _ = small_problem([])
    fisher = EmpiricalFisher(log_likelihood, params, damping=0.0)
    step = natural_gradient_step(fisher, th.zeros(len(flatten(params))), delta=0.05, cg_max_steps=0)
    assert step.skipped and "g^T F^-1 g" in step.reason


def test_flatten_unflatten_round_trip():
    params = {"a": th.randn(2, 3), "b": th.randn(4)}
    back = unflatten(flatten(params), params)
    assert all(th.equal(back[name], params[name]) for name in params)


def mean_and_log_std_of(net_arch: list[int], seed: int = 0):
    """The (mean, log_std) function of :func:`small_problem`'s actor, on the same features."""
    th.manual_seed(seed)
    actor = GaussianActor(features_dim=4, action_dim=2, net_arch=net_arch, activation_fn=th.nn.Tanh, log_std_init=-0.3)
    log_likelihood, _, _ = small_problem(net_arch, seed)
    return lambda p: functional_call(actor, p, (log_likelihood.features,))


def explicit_analytic_fisher(mean_and_log_std, params, damping: float) -> th.Tensor:
    """``(1/N) sum_i J_mu_i^T diag(sigma^-2) J_mu_i + 2 J_ls^T J_ls`` from the full Jacobians."""
    mean_jacobian, log_std_jacobian = jacrev(mean_and_log_std)(params)
    mean_rows = th.cat([mean_jacobian[name].flatten(start_dim=2) for name in params], dim=2)  # (N, m, P)
    log_std_rows = th.cat([log_std_jacobian[name].flatten(start_dim=1) for name in params], dim=1)  # (m, P)
    inverse_variance = th.exp(-2.0 * mean_and_log_std(params)[1])
    mean_part = th.einsum("nmp,m,nmq->pq", mean_rows, inverse_variance, mean_rows) / mean_rows.shape[0]
    return mean_part + 2.0 * log_std_rows.T @ log_std_rows + damping * th.eye(mean_rows.shape[2])


@pytest.mark.parametrize("net_arch", [[], [8]])
def test_analytic_fisher_matches_the_gaussian_fisher_information(net_arch):
    log_likelihood, params, advantages = small_problem(net_arch)
    mean_and_log_std = mean_and_log_std_of(net_arch)
    fisher = AnalyticGaussianFisher(log_likelihood, mean_and_log_std, params, damping=1e-3)
    matrix = explicit_analytic_fisher(mean_and_log_std, params, damping=1e-3)
    empirical = EmpiricalFisher(log_likelihood, params, damping=1e-3)
    for _ in range(3):
        vector = th.randn(matrix.shape[0])
        th.testing.assert_close(fisher(vector), matrix @ vector, rtol=1e-4, atol=1e-5)
    # The scores, hence the policy gradient, are the empirical ones.
    th.testing.assert_close(fisher.transpose_product(advantages), empirical.transpose_product(advantages))


def test_closed_form_analytic_fisher_matches_the_generic_one():
    log_likelihood, params, advantages = small_problem([])
    generic = AnalyticGaussianFisher(log_likelihood, mean_and_log_std_of([]), params, damping=1e-3)
    closed = LinearGaussianAnalyticFisher(
        log_likelihood.features, log_likelihood.actions, params, LINEAR_NAMES, damping=1e-3
    )
    for _ in range(3):
        vector = th.randn(flatten(params).shape[0])
        th.testing.assert_close(closed(vector), generic(vector), rtol=1e-4, atol=1e-5)
    th.testing.assert_close(closed.transpose_product(advantages), generic.transpose_product(advantages))


def test_empirical_fisher_averages_to_the_analytic_one_over_actions():
    """E_a[s s^T] is the Fisher information: the empirical Fisher of many action draws per state converges to it."""
    th.manual_seed(1)
    features = th.randn(8, 4).repeat(20_000, 1)
    weight, bias, log_std = 0.3 * th.randn(2, 4), 0.1 * th.randn(2), th.tensor([-0.2, 0.4])
    actions = features @ weight.T + bias + th.exp(log_std) * th.randn(features.shape[0], 2)
    params = {"action_net.weight": weight, "action_net.bias": bias, "log_std": log_std}
    empirical = LinearGaussianFisher(features, actions, params, LINEAR_NAMES, damping=0.0)
    analytic = LinearGaussianAnalyticFisher(features, actions, params, LINEAR_NAMES, damping=0.0)
    vector = th.randn(flatten(params).shape[0])
    th.testing.assert_close(empirical(vector), analytic(vector), rtol=0.05, atol=0.05)


def test_line_search_keeps_the_first_fraction_that_improves_within_the_trust_region():
    tried = []

    def improvement_and_kl(fraction):
        tried.append(fraction)
        return 1.0 - 2.0 * fraction, 0.01 * fraction  # improves only below half the step

    fraction = backtracking_line_search(improvement_and_kl, max_kl=0.05, max_iter=10)
    assert fraction == pytest.approx(LINE_SEARCH_SHRINK**4)  # 0.41: the first of 1, 0.8, 0.64, 0.51, 0.41 below 1/2
    assert tried == pytest.approx([LINE_SEARCH_SHRINK**k for k in range(5)])


def test_line_search_rejects_a_step_beyond_the_trust_region_or_without_improvement():
    def too_far(fraction):
        return 1.0, 1.0 * fraction  # improves, but KL above 0.05 for every fraction tried

    def worse(fraction):
        return -fraction, 0.0

    def not_finite(fraction):
        return float("nan"), 0.0

    for improvement_and_kl in (too_far, worse, not_finite):
        assert backtracking_line_search(improvement_and_kl, max_kl=0.05, max_iter=5) is None
