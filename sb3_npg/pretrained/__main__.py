"""
``sb3-npg pretrained`` (also ``python -m sb3_npg.pretrained``; the old script ``sb3-npg-pretrained`` is a
deprecated alias): the shipped policies' catalog.

- ``list``: the shipped policies and their figures.
- ``check [--env ENV] [--policy KIND]``: repeat their checks on the shipped zips (exit status 1 when one is out of
  its tolerance).
- ``add --model RUN.zip|ZOO_RUN_FOLDER --env ENV --commit C --command "..." [--seed S] [--steps N] [--policy KIND]
  [--vecnormalize FILE | --no-vecnormalize] [--replace]``: copy a trained NPG model into ``models/`` (its VecNormalize
  statistics, named or found beside it as the simplepol commands find them, folded into the policy: see
  :func:`sb3_npg.pretrained.folding.fold_vecnormalize`), measure it and write its catalog entry.
- ``gallery [--readme README.md] [--out docs/pretrained]``: measure every shipped policy again, rewrite the
  catalog's figures, write a filmstrip per policy of a Diverse task (from a lying start where it has them) into
  ``--out`` and rewrite the README's table between ``<!-- pretrained:begin -->`` and ``<!-- pretrained:end -->``.

``--dir`` names another catalog folder than the package's own (``sb3_npg/pretrained``, where a source checkout
writes); ``--episodes``, ``--check-episodes``, ``--check-steps``, ``--getup-episodes`` and ``--turn-episodes`` change
the measurements (default 20, 3, 200, 20, 5).
"""

from __future__ import annotations

import argparse
import os
import re
import sys
from collections.abc import Sequence
from pathlib import Path

import gymnasium as gym

import simplepol_envs  # noqa: F401  (registers the tasks)
from sb3_npg.pretrained import policy_kind
from sb3_npg.pretrained.catalog import KINDS
from sb3_npg.pretrained.commands import add, check, gallery, list_entries
from sb3_npg.pretrained.measure import (
    CHECK_EPISODES,
    CHECK_STEPS,
    EVALUATION_EPISODES,
    GETUP_EPISODES,
    SHORT_CHECK_STEPS,
    TURN_EPISODES,
)
from simplepol_envs.vocabulary import non_negative_int, output_folder, positive_int, vocabulary

#: The package's own catalog folder (in a source checkout: the repository's ``sb3_npg/pretrained``).
PACKAGE_FOLDER = Path(__file__).resolve().parent
#: A git commit: 7 to 40 hexadecimal digits.
COMMIT = re.compile(r"[0-9a-f]{7,40}")


def _commit(text: str) -> str:
    if not COMMIT.fullmatch(text):
        raise argparse.ArgumentTypeError(f"expected a git commit (7 to 40 lower-case hexadecimal digits), got {text!r}")
    return text


def _text(text: str) -> str:
    if not text.strip():
        raise argparse.ArgumentTypeError("must not be empty")
    return text


def _kind(text: str) -> str:
    try:
        return policy_kind(text)
    except ValueError as error:
        raise argparse.ArgumentTypeError(str(error)) from None


def _env_id(text: str) -> str:
    try:
        gym.spec(text)
    except gym.error.Error as error:
        raise argparse.ArgumentTypeError(f"{text!r} is not a registered gymnasium id ({error})") from None
    return text


def _catalog_folder(text: str) -> str:
    if not os.path.exists(text):
        raise argparse.ArgumentTypeError(
            f"no folder {text}: --dir names a catalog folder (catalog.json and models/; default: the package's)"
        )
    if not os.path.isdir(text):
        raise argparse.ArgumentTypeError(f"{text} is a file, not a catalog folder")
    return text


def build_parser() -> argparse.ArgumentParser:
    """:return: the parser of ``sb3-npg pretrained``"""
    parser = argparse.ArgumentParser(
        prog="sb3-npg pretrained",
        description="The policies shipped with sb3-npg: list, check, add one, rebuild the gallery.",
    )
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument(
        "--dir",
        type=_catalog_folder,
        default=str(PACKAGE_FOLDER),
        help="the catalog folder (default: the package's, %(default)s)",
    )
    measuring = vocabulary(episodes={"default": EVALUATION_EPISODES, "help": "episodes of the return"})
    measuring.add_argument(
        "--check-episodes", type=positive_int, default=CHECK_EPISODES, help="episodes of the check (default: 3)"
    )
    measuring.add_argument(
        "--check-steps",
        type=positive_int,
        default=None,
        help=f"steps of each episode of the check (default: {SHORT_CHECK_STEPS}, {CHECK_STEPS} or whole episodes, "
        "whichever gives the tightest tolerance)",
    )
    measuring.add_argument(
        "--getup-episodes",
        type=positive_int,
        default=GETUP_EPISODES,
        help="lying and standing starts of the get-up figures (default: 20)",
    )
    measuring.add_argument(
        "--turn-episodes",
        type=positive_int,
        default=TURN_EPISODES,
        help=f"episodes per angle of the turn-back (default: {TURN_EPISODES})",
    )
    commands = parser.add_subparsers(dest="action", required=True, metavar="{list,check,add,gallery}")
    listing = commands.add_parser("list", parents=[common], help="the shipped policies and their figures")
    listing.set_defaults(run=list_entries, parser=listing)
    chosen = vocabulary(
        env={"type": _env_id, "help": "only this env's policies"},
        policy={"type": _kind, "help": f"only this kind ({', '.join(KINDS)})"},
    )
    checking = commands.add_parser("check", parents=[common, chosen], help="repeat the shipped policies' checks")
    checking.set_defaults(run=check, parser=checking)
    new_catalog = argparse.ArgumentParser(add_help=False)
    new_catalog.add_argument(
        "--dir",
        type=output_folder,
        default=str(PACKAGE_FOLDER),
        help="the catalog folder, made if missing (default: the package's, %(default)s)",
    )
    adding = commands.add_parser("add", parents=[new_catalog, measuring], help="add a trained NPG model to the catalog")
    adding.add_argument("--model", required=True, help="the model .zip, or an rl-zoo run folder")
    statistics = adding.add_mutually_exclusive_group()
    statistics.add_argument("--vecnormalize", help="its VecNormalize .pkl (default: found beside the model)")
    statistics.add_argument(
        "--no-vecnormalize", action="store_true", help="it was trained on raw observations: look for no statistics"
    )
    adding.add_argument("--env", required=True, type=_env_id, help="the gymnasium id it was trained on")
    adding.add_argument("--policy", type=_kind, help=f"its kind ({', '.join(KINDS)}; default: its policy class's)")
    adding.add_argument(
        "--seed", type=non_negative_int, help="its training seed (default: the one the model records; must match it)"
    )
    adding.add_argument("--commit", required=True, type=_commit, help="the git commit that trained it")
    adding.add_argument("--command", required=True, type=_text, help="the command that trained it")
    adding.add_argument("--steps", type=positive_int, help="its training budget (default: the model's step count)")
    adding.add_argument("--replace", action="store_true", help="replace the catalog's policy of that env and kind")
    adding.set_defaults(run=add, parser=adding)
    building = commands.add_parser(
        "gallery", parents=[common, measuring], help="re-measure every shipped policy and rebuild the README's table"
    )
    building.add_argument("--readme", default="README.md", help="the README with the markers (default: README.md)")
    building.add_argument(
        "--out",
        type=output_folder,
        metavar="DIR",
        default="docs/pretrained",
        help="folder of the filmstrips (default: docs/pretrained)",
    )
    building.set_defaults(run=gallery, parser=building)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """
    Entry point of ``python -m sb3_npg.pretrained`` and ``sb3-npg-pretrained``.

    :param argv: command-line arguments (``None``: ``sys.argv``)
    :return: the exit status
    """
    import torch

    torch.set_num_threads(1)
    parser = build_parser()
    args = parser.parse_args(argv)
    return args.run(args, args.parser)


if __name__ == "__main__":
    sys.exit(main())
