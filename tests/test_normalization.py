"""Tests of sb3_npg.normalization: the policy's running observation statistics and their NumPy form."""

import numpy as np
import torch as th

from sb3_npg.normalization import RunningObservationNormalizer


def _fitted_normalizer(obs_dim: int = 5) -> RunningObservationNormalizer:
    normalizer = RunningObservationNormalizer(obs_dim)
    normalizer.update(np.random.default_rng(0).normal(3.0, 2.0, size=(200, obs_dim)))
    return normalizer


def test_forward_is_bitwise_the_out_of_place_arithmetic_and_clips():
    normalizer = _fitted_normalizer()
    observations = th.as_tensor(np.random.default_rng(1).normal(3.0, 30.0, size=(64, 5)), dtype=th.float32)
    expected = (observations.to(th.float64) - normalizer.mean) / th.sqrt(normalizer.var + normalizer.epsilon)
    expected = expected.clamp(-normalizer.clip_obs, normalizer.clip_obs).to(th.float32)
    normalized = normalizer(observations)
    assert normalized.dtype == th.float32
    assert th.equal(normalized, expected)
    assert float(normalized.abs().max()) == normalizer.clip_obs


def test_forward_leaves_a_float64_input_unchanged():
    normalizer = _fitted_normalizer()
    observations = th.as_tensor(np.random.default_rng(2).normal(size=(8, 5)))
    before = observations.clone()
    normalized = normalizer(observations)
    assert th.equal(observations, before)
    assert not th.equal(normalized, before)


def test_numpy_form_matches_forward():
    normalizer = _fitted_normalizer()
    observations = np.random.default_rng(3).normal(3.0, 2.0, size=(16, 5))
    from_numpy = normalizer.numpy_form()(observations)
    from_torch = normalizer(th.as_tensor(observations)).numpy().astype(np.float32)
    np.testing.assert_array_equal(from_numpy, from_torch)
