"""
Tests of sb3_npg.export and sb3_npg.exported_policy: an exported linear or RFF policy acts as
``predict(deterministic=True)`` does, from a file of plain arrays, with NumPy alone; what cannot be exported is refused.
"""

import shutil
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.vec_env import VecNormalize

import sb3_npg.pretrained as pretrained
import simplepol_envs  # noqa: F401  (registers the shipped policies' tasks)
from sb3_npg import NPG
from sb3_npg.export import ACTING_MODULE, export_policy, policy_arrays
from sb3_npg.exported_policy import FORMAT_VERSION, load_exported
from sb3_npg.policies import LinearPolicy, MlpPolicy, NPGPolicy, RFFPolicy

SHIPPED = [(entry.env_id, entry.policy) for entry in pretrained.available()]
# Float32 rounding: the matrix products' sums run in another order than PyTorch's.
TOLERANCE = {"rtol": 1e-5, "atol": 1e-6}
OBS = gym.spaces.Box(-np.inf, np.inf, (2, 3), np.float32)
ACT = gym.spaces.Box(np.array([-2.0, -0.5], np.float32), np.array([3.0, 0.5], np.float32))
BLOCKED = ("torch", "stable_baselines3", "gymnasium", "sb3_npg", "simplepol_envs")


def constant(_):
    return 1e-3


def env_observations(env_id: str, steps: int = 300) -> np.ndarray:
    """:return: the observations of random-action episodes of the env (resets included), seeded"""
    env = gym.make(env_id)
    env.action_space.seed(0)
    observation, _ = env.reset(seed=0)
    observations = [observation]
    while len(observations) < steps:
        observation, _, terminated, truncated, _ = env.step(env.action_space.sample())
        observations.append(observation)
        if terminated or truncated:
            observations.append(env.reset()[0])
    env.close()
    return np.array(observations[:steps])


def trained_like(policy: NPGPolicy) -> NPGPolicy:
    """:return: ``policy`` with random head weights and, if it normalizes, random observation statistics"""
    generator = th.Generator().manual_seed(0)
    with th.no_grad():
        for parameter in (policy.actor.action_net.weight, policy.actor.action_net.bias):
            parameter.copy_(th.randn(parameter.shape, generator=generator))
        if policy.observation_normalizer is not None:
            size = policy.observation_normalizer.mean.shape
            policy.observation_normalizer.mean.copy_(th.randn(size, generator=generator, dtype=th.float64))
            policy.observation_normalizer.var.copy_(th.rand(size, generator=generator, dtype=th.float64) * 4)
    return policy


@pytest.mark.parametrize(("env_id", "kind"), SHIPPED)
def test_every_shipped_policy_acts_from_its_export_as_predict_does(env_id, kind, tmp_path):
    model = pretrained.load(env_id, kind)
    path = export_policy(model, tmp_path / "policy.npz")
    with np.load(path, allow_pickle=False) as archive:  # plain arrays: no pickled object
        assert all(archive[key].dtype != object for key in archive.files)
        assert (int(archive["format_version"]), str(archive["kind"])) == (FORMAT_VERSION, kind)
        assert bool(archive["normalize"])  # every shipped policy normalizes its raw observations itself
    policy = load_exported(path)
    observations = env_observations(env_id)
    expected = model.predict(observations, deterministic=True)[0]
    actions = policy.act(observations)
    assert actions.shape == expected.shape and actions.dtype == expected.dtype
    np.testing.assert_allclose(actions, expected, **TOLERANCE)
    for observation in observations[:5]:
        single = policy.act(observation)
        assert single.shape == model.action_space.shape
        np.testing.assert_allclose(single, model.predict(observation, deterministic=True)[0], **TOLERANCE)


@pytest.mark.parametrize(
    ("policy_class", "kwargs"),
    [
        (LinearPolicy, {}),
        (LinearPolicy, {"normalize_observations": True}),
        (RFFPolicy, {"n_features": 50, "bandwidth": 2.0}),
        (RFFPolicy, {"n_features": 50, "bandwidth": 2.0, "normalize_observations": True}),
    ],
)
def test_a_policy_acts_from_its_export_with_or_without_normalization_on_shaped_observations(
    policy_class, kwargs, tmp_path
):
    th.manual_seed(0)
    policy = trained_like(policy_class(OBS, ACT, constant, **kwargs))
    policy_file = load_exported(export_policy(policy, tmp_path / "policy"))  # the suffix is added
    assert policy_file.kind == ("rff" if policy_class is RFFPolicy else "linear")
    assert (policy_file.obs_mean is not None) == bool(kwargs.get("normalize_observations"))
    observations = np.random.default_rng(0).normal(scale=3.0, size=(200, *OBS.shape))
    expected = policy.predict(observations, deterministic=True)[0]
    assert np.any(expected == ACT.low) and np.any(expected == ACT.high)  # the clip to the bounds is exercised
    np.testing.assert_allclose(policy_file.act(observations), expected, **TOLERANCE)
    np.testing.assert_allclose(policy_file(observations[0]), expected[0], **TOLERANCE)
    with pytest.raises(ValueError, match=r"shape \(2, 3\)"):
        policy_file.act(np.zeros(6))


def test_a_squashing_policy_has_its_action_rescaled_not_clipped(tmp_path):
    policy = trained_like(LinearPolicy(OBS, ACT, constant))
    arrays = {**policy_arrays(policy), "squash_output": np.array(True)}
    np.savez(tmp_path / "squash.npz", **arrays)
    observations = np.random.default_rng(1).normal(size=(20, *OBS.shape)).astype(np.float32)
    with th.no_grad():
        mean = policy.mean_and_log_std(th.as_tensor(observations))[0].numpy()
    expected = policy.unscale_action(mean)  # what SB3's predict returns when its policy squashes
    np.testing.assert_allclose(load_exported(tmp_path / "squash.npz").act(observations), expected, **TOLERANCE)


def test_the_acting_module_acts_where_torch_and_sb3_cannot_be_imported(tmp_path):
    model = pretrained.load(*SHIPPED[0])
    export_policy(model, tmp_path / "policy.npz")
    shutil.copy(ACTING_MODULE, tmp_path / "exported_policy.py")  # what a user deploying the policy does
    observations = env_observations(SHIPPED[0][0], steps=20)
    np.save(tmp_path / "observations.npy", observations)
    code = (
        "import sys\n"
        f"sys.modules.update(dict.fromkeys({BLOCKED!r}))\n"  # `import torch` now raises ImportError
        "import numpy as np\n"
        "from exported_policy import load_exported\n"
        "policy = load_exported('policy.npz')\n"
        "np.save('actions.npy', policy.act(np.load('observations.npy')))\n"
        f"print([name for name, module in sys.modules.items() if module and name.split('.')[0] in {BLOCKED!r}])\n"
    )
    done = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, check=False)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "[]"  # none of them was imported
    expected = model.predict(observations, deterministic=True)[0]
    np.testing.assert_allclose(np.load(tmp_path / "actions.npy"), expected, **TOLERANCE)


def test_what_cannot_be_exported_is_refused_naming_why(tmp_path):
    path = tmp_path / "policy.npz"
    with pytest.raises(ValueError, match=r"MlpPolicy has hidden layers \(net_arch=\[64, 64\]\)"):
        export_policy(MlpPolicy(OBS, ACT, constant), path)
    with pytest.raises(ValueError, match=r"Only Box spaces .* action space is Discrete"):
        export_policy(ActorCriticPolicy(OBS, gym.spaces.Discrete(3), constant), path)
    with pytest.raises(ValueError, match=r"Only NPG's linear and RFF policies .* ActorCriticPolicy"):
        export_policy(ActorCriticPolicy(OBS, ACT, constant), path)
    with pytest.raises(ValueError, match="bandwidth is not set yet"):
        export_policy(RFFPolicy(OBS, ACT, constant, n_features=10), path)
    with pytest.raises(ValueError, match="takes an SB3 model or policy, got str"):
        export_policy("model.zip", path)

    class Shifted(LinearPolicy):
        def mean_and_log_std(self, obs):
            mean, log_std = super().mean_and_log_std(obs)
            return mean + 1, log_std

    with pytest.raises(ValueError, match="Shifted overrides mean_and_log_std"):
        export_policy(Shifted(OBS, ACT, constant), path)
    env = VecNormalize(make_vec_env("Pendulum-v1", n_envs=1), norm_reward=False)
    with pytest.raises(ValueError, match=r"VecNormalize, outside the policy.*fold_vecnormalize"):
        export_policy(NPG("LinearPolicy", env, n_steps=8), path)
    assert not path.exists()


def test_a_file_of_another_version_or_lacking_a_key_is_refused(tmp_path):
    arrays = policy_arrays(trained_like(LinearPolicy(OBS, ACT, constant)))
    np.savez(tmp_path / "future.npz", **{**arrays, "format_version": np.array(FORMAT_VERSION + 1)})
    with pytest.raises(ValueError, match=f"format version {FORMAT_VERSION + 1}"):
        load_exported(tmp_path / "future.npz")
    np.savez(tmp_path / "headless.npz", **{key: value for key, value in arrays.items() if key != "weight"})
    with pytest.raises(ValueError, match="not an exported NPG policy: it lacks weight"):
        load_exported(tmp_path / "headless.npz")
