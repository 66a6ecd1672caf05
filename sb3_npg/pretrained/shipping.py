"""
A trained NPG model made ready to ship with sb3-npg (``python -m sb3_npg.pretrained add``): its VecNormalize
statistics folded into its policy (:func:`shippable_model`), the package data kept under :data:`SIZE_LIMIT`, and the
figures of its catalog entry measured on the zip as shipped (:func:`figures`).
"""

from __future__ import annotations

import argparse
import hashlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import simplepol_envs
from sb3_npg.npg import NPG
from sb3_npg.pretrained import ALGO
from sb3_npg.pretrained.catalog import CATALOG_FILE, MODELS_FOLDER
from sb3_npg.pretrained.folding import fold_vecnormalize
from sb3_npg.pretrained.measure import measure
from simplepol_envs.loading import check_spaces, load_model, model_file
from simplepol_envs.vecnormalize import find_vecnormalize, load_vecnormalize, normalizes_inside, vecnormalize_candidates
from simplepol_envs.zoo_runs import normalizes_observations, zoo_run

#: The most the catalog and the models may weigh together (bytes), so that the wheel stays small.
SIZE_LIMIT = 5_000_000


def sha256(path: Path) -> str:
    """:return: the SHA-256 of a file, in hexadecimal"""
    return hashlib.sha256(path.read_bytes()).hexdigest()


def package_data_size(folder: Path) -> int:
    """:return: the bytes of the catalog and of the models of a catalog folder"""
    files = [folder / CATALOG_FILE, *(folder / MODELS_FOLDER).glob("*.zip")]
    return sum(path.stat().st_size for path in files if path.is_file())


def check_package_size(folder: Path, added: Path, replaced: int = 0) -> None:
    """
    :param folder: a catalog folder
    :param added: a model zip to add to it
    :param replaced: the bytes of the models it replaces
    :raise ValueError: when with it the catalog and models would weigh more than :data:`SIZE_LIMIT`
    """
    size = package_data_size(folder) - replaced + added.stat().st_size
    if size > SIZE_LIMIT:
        raise ValueError(
            f"with it the catalog and models would weigh {size:,} bytes, over the limit of {SIZE_LIMIT:,} that keeps "
            "the wheel small"
        )


def load_npg(path: Path | str) -> NPG:
    """:return: the NPG model saved in ``path``, on the CPU"""
    return NPG.load(path, device="cpu")


@dataclass(frozen=True)
class Shippable:
    """
    A trained model made ready to ship: an NPG model whose ``predict`` takes raw observations.

    :param model: the model
    :param path: the model file it was loaded from
    :param folded: the VecNormalize statistics folded into its policy (``None``: shipped as it was saved)
    :param description: how it was made ready, for the command's output
    """

    model: NPG
    path: str
    folded: str | None
    description: str

    def write(self, target: Path) -> None:
        """
        :param target: the zip to ship: the model saved there, without the training machine's TensorBoard folder
            (a path that means nothing where the package is installed)
        """
        self.model.tensorboard_log = None
        self.model.save(target)


def shippable_model(
    model: str, env_id: str, vecnormalize: str | None = None, no_vecnormalize: bool = False
) -> Shippable:
    """
    The model to ship. A model whose policy normalizes its observations itself is shipped as it is. Otherwise its
    VecNormalize statistics (``vecnormalize``, else found beside it or in its zoo run folder, unless
    ``no_vecnormalize``) are folded into its policy; without any, it must be said to have been trained on raw
    observations (``no_vecnormalize``), and a zoo run whose config says ``normalize`` is refused.

    :param model: a model zip or an rl-zoo run folder
    :param env_id: the env it was trained on
    :param vecnormalize: its VecNormalize statistics (``.pkl``), or ``None``
    :param no_vecnormalize: it was trained on raw observations: look for no statistics
    :return: the model to ship
    :raise ValueError: naming the file or setting that is missing or does not fit
    """
    path = model_file(model, env_id)
    run = zoo_run(path)
    env_kwargs = run.env_kwargs() if run is not None else {}
    if env_kwargs:
        raise ValueError(
            f"{path!r} was trained on {env_id} made with env_kwargs {env_kwargs} (its rl-zoo run says so); a "
            f"shipped policy is measured and loaded for gym.make({env_id!r}) as registered: ship one trained "
            "without env_kwargs"
        )
    loaded = load_model(path, ALGO)
    env = simplepol_envs.make(env_id)
    try:
        check_spaces(loaded, env, model_name=path, env_name=env_id)
    finally:
        env.close()
    statistics = vecnormalize or (None if no_vecnormalize else find_vecnormalize(path, env_id))
    inside = normalizes_inside(path)
    if statistics is not None:
        if inside:
            raise ValueError(
                f"{path!r} normalizes its observations itself (normalize_observations=True) and has VecNormalize "
                f"statistics {statistics!r}: it saw them normalized twice; ship it with --no-vecnormalize only if "
                "it was trained without them"
            )
        vec_normalize = load_vecnormalize(statistics, lambda: simplepol_envs.make(env_id))
        if not vec_normalize.norm_obs:
            return Shippable(loaded, path, None, f"{path} (its VecNormalize {statistics} normalizes no observations)")
        folded = fold_vecnormalize(loaded, vec_normalize)
        return Shippable(folded, path, statistics, f"{path} with {statistics} folded into its policy")
    if inside:
        return Shippable(loaded, path, None, f"{path} (its policy normalizes its observations)")
    source, setting = run.normalize_setting() if run is not None else (None, None)
    if source is not None and normalizes_observations(setting):
        raise ValueError(
            f"{path!r} was trained on normalized observations ({source} says normalize: {setting!r}) but its "
            f"VecNormalize statistics are missing: pass --vecnormalize FILE"
        )
    if not no_vecnormalize:
        raise ValueError(
            f"{path!r} does not normalize its observations and has no VecNormalize statistics (looked for "
            f"{', '.join(vecnormalize_candidates(path, env_id))}): pass --vecnormalize FILE, or --no-vecnormalize "
            "if it was trained on raw observations"
        )
    return Shippable(loaded, path, None, f"{path} (trained on raw observations)")


def figures(env_id: str, zip_path: Path, args: argparse.Namespace) -> dict[str, Any]:
    """
    :param env_id: the env id of the entry
    :param zip_path: its zip, as shipped
    :param args: the command line (``--episodes``, ``--check-episodes``, ``--check-steps``, ``--getup-episodes``,
        ``--turn-episodes``)
    :return: the fields of a catalog entry that the zip gives, measured now: ``sha256``, ``num_timesteps``,
        ``evaluation``, ``check``, ``getup``, ``turn``
    """
    model = load_npg(zip_path)
    evaluation, check, getup, turn = measure(
        model,
        env_id,
        args.episodes,
        args.check_episodes,
        args.getup_episodes,
        check_steps=args.check_steps,
        turn_episodes=args.turn_episodes,
    )
    return {
        "sha256": sha256(zip_path),
        "num_timesteps": int(model.num_timesteps),
        "evaluation": evaluation,
        "check": check,
        "getup": getup,
        "turn": turn,
    }
