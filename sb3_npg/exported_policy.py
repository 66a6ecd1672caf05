"""
Acting from an exported NPG policy (:func:`sb3_npg.export.export_policy`) with NumPy alone: no PyTorch, no
Stable-Baselines3, no gymnasium. The file stands alone; copy it next to the code that deploys the policy (a robot's
controller, say) and import it there::

    from exported_policy import load_exported

    policy = load_exported("hopper_linear.npz")
    action = policy.act(observation)  # what model.predict(observation, deterministic=True)[0] returns

(Importing it as ``sb3_npg.exported_policy`` works too, but runs ``sb3_npg/__init__.py``, which imports PyTorch.)

This module imports only the standard library and NumPy, nothing of ``sb3_npg``: the import-linter contract
``exported-policy-stands-alone`` keeps it so.

The file is a NumPy ``.npz`` archive, read with ``allow_pickle=False``: plain arrays, no code. Its keys:

- ``format_version`` (int), ``kind`` (``"linear"`` or ``"rff"``), ``observation_shape``, ``action_shape``;
- ``normalize`` (bool) and, if True, ``obs_mean``, ``obs_var`` (float64), ``obs_epsilon``, ``obs_clip``: the
  observation ``s`` becomes ``clip((s - mean) / sqrt(var + epsilon), -clip, clip)``, in float64, then float32;
- ``features``: ``"identity"`` (``y = s``) or ``"fourier"`` with ``projection`` ``P`` (n_features, obs_dim),
  ``phase`` ``phi`` and ``bandwidth`` ``nu`` (float32): ``y = sin(s P^T / nu + phi)``;
- ``weight`` ``W`` (action_dim, features_dim) and ``bias`` ``b`` (float32): the mean action ``W y + b``;
- ``action_low``, ``action_high`` and ``squash_output`` (bool): the mean action is clipped to ``[low, high]``
  (``False``, every NPG policy) or rescaled from ``[-1, 1]`` (``True``), as Stable-Baselines3's ``predict`` does.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

#: The version of the file's layout that this module reads.
FORMAT_VERSION = 1
#: The feature maps a file may name.
FEATURE_MAPS = ("identity", "fourier")
#: The keys every file holds; ``NORMALIZATION_KEYS`` only with ``normalize``, ``FOURIER_KEYS`` only for ``fourier``.
REQUIRED_KEYS = (
    "format_version",
    "kind",
    "observation_shape",
    "action_shape",
    "normalize",
    "features",
    "weight",
    "bias",
    "action_low",
    "action_high",
    "squash_output",
)
NORMALIZATION_KEYS = ("obs_mean", "obs_var", "obs_epsilon", "obs_clip")
FOURIER_KEYS = ("projection", "phase", "bandwidth")


@dataclass(frozen=True, eq=False)
class ExportedPolicy:
    """
    A deterministic linear or random-Fourier-feature policy: ``a = W phi(normalize(s)) + b``, clipped to the action
    bounds. Made by :func:`load_exported`; its :meth:`act` repeats the float32 (and float64 normalization)
    arithmetic of the trained policy's ``predict(observation, deterministic=True)``.

    :param kind: the policy kind it was exported from (``"linear"``, ``"rff"``)
    :param observation_shape: the shape of one observation
    :param action_shape: the shape of one action
    :param obs_mean: the normalization's mean (float64), or None without normalization
    :param obs_std: ``sqrt(var + epsilon)`` (float64), or None
    :param obs_clip: the normalized observation's bound, or None
    :param projection: the Fourier features' ``P`` (float32), or None for the identity
    :param phase: their phase ``phi`` (float32), or None
    :param bandwidth: their bandwidth ``nu`` (a float32 scalar), or None
    :param weight: the head's ``W`` (float32), shape (action_dim, features_dim)
    :param bias: the head's ``b`` (float32), shape (action_dim,)
    :param action_low: the action space's lower bound
    :param action_high: its upper bound
    :param squash_output: rescale the action from ``[-1, 1]`` to the bounds instead of clipping it
    """

    kind: str
    observation_shape: tuple[int, ...]
    action_shape: tuple[int, ...]
    obs_mean: np.ndarray | None
    obs_std: np.ndarray | None
    obs_clip: float | None
    projection: np.ndarray | None
    phase: np.ndarray | None
    bandwidth: np.ndarray | None
    weight: np.ndarray
    bias: np.ndarray
    action_low: np.ndarray
    action_high: np.ndarray
    squash_output: bool

    def features(self, observations: np.ndarray) -> np.ndarray:
        """
        :param observations: a batch of raw observations, shape ``(N, *observation_shape)``
        :return: the features ``phi(normalize(s))`` the head sees, float32, shape (N, features_dim)
        """
        flat = np.asarray(observations).reshape(len(observations), -1).astype(np.float32)
        if self.obs_mean is not None:
            normalized = (flat.astype(np.float64) - self.obs_mean) / self.obs_std
            flat = np.clip(normalized, -self.obs_clip, self.obs_clip).astype(np.float32)
        if self.projection is None:
            return flat
        return np.sin(flat @ self.projection.T / self.bandwidth + self.phase)

    def act(self, observation: np.ndarray) -> np.ndarray:
        """
        The deterministic action, as ``model.predict(observation, deterministic=True)[0]`` returns it.

        :param observation: one observation, shape ``observation_shape``, or a batch, shape ``(N, *observation_shape)``
        :return: the action, shape ``action_shape``, or the batch of actions, shape ``(N, *action_shape)``
        :raise ValueError: for an observation of another shape
        """
        observation = np.asarray(observation)
        if observation.shape == self.observation_shape:
            single = True
        elif observation.shape[1:] == self.observation_shape:
            single = False
        else:
            raise ValueError(
                f"Expected an observation of shape {self.observation_shape} or a batch of shape "
                f"(N, {', '.join(map(str, self.observation_shape))}), got shape {observation.shape}"
            )
        batch = observation.reshape((-1, *self.observation_shape))
        mean = self.features(batch) @ self.weight.T + self.bias
        actions = mean.reshape((-1, *self.action_shape))
        if self.squash_output:
            actions = self.action_low + (0.5 * (actions + 1.0) * (self.action_high - self.action_low))
        else:
            actions = np.clip(actions, self.action_low, self.action_high)
        return actions.squeeze(axis=0) if single else actions

    __call__ = act


def _scalar(archive: np.lib.npyio.NpzFile, key: str) -> object:
    return archive[key].item()


def load_exported(path: str | os.PathLike[str]) -> ExportedPolicy:
    """
    Read a policy written by ``sb3_npg.export.export_policy``.

    Example::

        import numpy as np
        from exported_policy import load_exported

        policy = load_exported("policy.npz")
        action = policy.act(np.zeros(policy.observation_shape))

    :param path: the ``.npz`` file
    :return: the policy, ready to :meth:`~ExportedPolicy.act`
    :raise ValueError: for a file of another format version or one that lacks a key
    """
    with np.load(path, allow_pickle=False) as archive:
        keys = set(archive.files)
        missing = [key for key in REQUIRED_KEYS if key not in keys]
        if missing:
            raise ValueError(f"{os.fspath(path)} is not an exported NPG policy: it lacks {', '.join(missing)}")
        version = _scalar(archive, "format_version")
        if version != FORMAT_VERSION:
            raise ValueError(
                f"{os.fspath(path)} has format version {version}; this module reads version {FORMAT_VERSION}"
            )
        features = str(_scalar(archive, "features"))
        if features not in FEATURE_MAPS:
            raise ValueError(f"{os.fspath(path)} names the feature map {features!r}, not one of {FEATURE_MAPS}")
        normalize = bool(_scalar(archive, "normalize"))
        needed = (NORMALIZATION_KEYS if normalize else ()) + (FOURIER_KEYS if features == "fourier" else ())
        missing = [key for key in needed if key not in keys]
        if missing:
            raise ValueError(f"{os.fspath(path)} lacks {', '.join(missing)}")
        fourier = features == "fourier"
        obs_mean = obs_std = obs_clip = None
        if normalize:
            obs_mean = archive["obs_mean"]
            obs_std = np.sqrt(archive["obs_var"] + float(_scalar(archive, "obs_epsilon")))
            obs_clip = float(_scalar(archive, "obs_clip"))
        return ExportedPolicy(
            kind=str(_scalar(archive, "kind")),
            observation_shape=tuple(int(n) for n in archive["observation_shape"]),
            action_shape=tuple(int(n) for n in archive["action_shape"]),
            obs_mean=obs_mean,
            obs_std=obs_std,
            obs_clip=obs_clip,
            projection=archive["projection"] if fourier else None,
            phase=archive["phase"] if fourier else None,
            bandwidth=archive["bandwidth"] if fourier else None,
            weight=archive["weight"],
            bias=archive["bias"],
            action_low=archive["action_low"],
            action_high=archive["action_high"],
            squash_output=bool(_scalar(archive, "squash_output")),
        )


__all__ = ["FORMAT_VERSION", "ExportedPolicy", "load_exported"]
