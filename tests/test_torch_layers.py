"""Tests of sb3_npg.torch_layers: random Fourier features and the bandwidth estimate."""

import math

import pytest
import torch as th

from sb3_npg.torch_layers import QuadraticFeatures, RandomFourierFeatures, mean_pairwise_distance


def test_rff_features_match_the_formula():
    th.manual_seed(0)
    layer = RandomFourierFeatures(obs_dim=3, n_features=7, bandwidth=2.5)
    observations = th.randn(5, 3)
    expected = th.sin(observations @ layer.projection.T / 2.5 + layer.phase)
    th.testing.assert_close(layer(observations), expected)
    assert layer.projection.shape == (7, 3)
    assert bool(((layer.phase >= -math.pi) & (layer.phase < math.pi)).all())


def test_rff_random_parameters_have_the_right_distributions():
    th.manual_seed(0)
    layer = RandomFourierFeatures(obs_dim=50, n_features=400)
    assert float(layer.projection.mean()) == pytest.approx(0.0, abs=0.02)
    assert float(layer.projection.std()) == pytest.approx(1.0, abs=0.02)
    assert float(layer.phase.std()) == pytest.approx(math.pi / math.sqrt(3), rel=0.1)  # U[-pi, pi)


def test_rff_numpy_forward_matches_torch():
    th.manual_seed(1)
    layer = RandomFourierFeatures(obs_dim=4, n_features=16, bandwidth=1.7)
    observations = th.randn(10, 4)
    th.testing.assert_close(th.as_tensor(layer.numpy_form()(observations.numpy())), layer(observations))


def test_bandwidth_estimate_is_the_mean_pairwise_distance():
    corners = th.tensor([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [1.0, 1.0]])
    expected = (4 * 1.0 + 2 * math.sqrt(2.0)) / 6
    assert mean_pairwise_distance(corners) == pytest.approx(expected)
    layer = RandomFourierFeatures(obs_dim=2, n_features=3)
    assert not layer.bandwidth_is_set
    assert layer.fit_bandwidth(corners) == pytest.approx(expected)
    assert float(layer.bandwidth) == pytest.approx(expected)


def test_unset_bandwidth_raises_a_clear_error():
    layer = RandomFourierFeatures(obs_dim=2, n_features=3)
    with pytest.raises(RuntimeError, match="bandwidth is not set"):
        layer(th.zeros(1, 2))


def test_identical_observations_cannot_give_a_bandwidth():
    layer = RandomFourierFeatures(obs_dim=2, n_features=3)
    with pytest.raises(ValueError, match="identical"):
        layer.fit_bandwidth(th.ones(5, 2))


@pytest.mark.parametrize("kwargs", [{"n_features": 0}, {"bandwidth": -1.0}, {"bandwidth": math.nan}])
def test_rff_rejects_bad_parameters(kwargs):
    with pytest.raises(ValueError, match=r"n_features|bandwidth"):
        RandomFourierFeatures(obs_dim=2, **kwargs)


def test_rff_parameters_are_buffers_not_trained():
    layer = RandomFourierFeatures(obs_dim=2, n_features=3, bandwidth=1.0)
    assert list(layer.parameters()) == []
    assert {"projection", "phase", "bandwidth"} <= set(layer.state_dict())


def test_quadratic_features():
    features = QuadraticFeatures(obs_dim=2, clip=10.0)(th.tensor([[1.0, -20.0]]))
    th.testing.assert_close(features, th.tensor([[1.0, -10.0, 1.0, 100.0]]))
