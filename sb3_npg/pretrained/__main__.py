"""
``python -m sb3_npg.pretrained`` (also ``sb3-npg-pretrained``): the shipped policies' catalog.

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
import dataclasses
import hashlib
import re
import shutil
import sys
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from sb3_npg.pretrained import ALGO, policy_kind
from sb3_npg.pretrained.catalog import (
    CATALOG_FILE,
    KINDS,
    MODELS_FOLDER,
    CheckFigures,
    PretrainedPolicy,
    entry_file_name,
    read_catalog,
    write_catalog,
)
from sb3_npg.pretrained.gallery import angle_text, turned
from sb3_npg.pretrained.measure import (
    CHECK_EPISODES,
    CHECK_STEPS,
    EVALUATION_EPISODES,
    GETUP_EPISODES,
    SHORT_CHECK_STEPS,
    TURN_EPISODES,
    measure,
    run_check,
)
from simplepol_envs.cli import non_negative_int, positive_int
from simplepol_envs.loading import check_spaces, load_model, model_file
from simplepol_envs.vecnormalize import find_vecnormalize, load_vecnormalize, normalizes_inside, vecnormalize_candidates
from simplepol_envs.zoo_runs import normalizes_observations, zoo_run

if TYPE_CHECKING:
    from sb3_npg.npg import NPG

#: The package's own catalog folder (in a source checkout: the repository's ``sb3_npg/pretrained``).
PACKAGE_FOLDER = Path(__file__).resolve().parent
#: The most the catalog and the models may weigh together (bytes), so that the wheel stays small.
SIZE_LIMIT = 5_000_000
#: A git commit: 7 to 40 hexadecimal digits.
COMMIT = re.compile(r"[0-9a-f]{7,40}")


def sha256(path: Path) -> str:
    """:return: the SHA-256 of a file, in hexadecimal"""
    return hashlib.sha256(path.read_bytes()).hexdigest()


def package_data_size(folder: Path) -> int:
    """:return: the bytes of the catalog and of the models of a catalog folder"""
    files = [folder / CATALOG_FILE, *(folder / MODELS_FOLDER).glob("*.zip")]
    return sum(path.stat().st_size for path in files if path.is_file())


def _load_npg(path: Path | str) -> NPG:
    from sb3_npg.npg import NPG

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
    import simplepol_envs
    from sb3_npg.pretrained.folding import fold_vecnormalize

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
    model = _load_npg(zip_path)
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


def describe(entry: PretrainedPolicy) -> str:
    """:return: one line of an entry's figures"""
    text = (
        f"{entry.env_id} {entry.policy}: return {entry.evaluation.return_mean:.1f} +- {entry.evaluation.return_std:.1f}"
    )
    text += f" ({entry.evaluation.episodes} episodes)"
    if entry.getup is not None:
        getup = entry.getup
        text += (
            f"; up {getup.up_share:.0%} within {getup.within:g} s, {getup.speed_after_up:.2f} m/s once up, "
            f"{getup.speed_standing:.2f} m/s from standing"
        )
    if entry.turn is not None:
        text += f"; after a +-{angle_text(entry.turn.angle)} turn {turned(entry.turn)}"
    recorded = entry.check
    return text + f"; check {_figures(recorded.figures)} over {recorded.steps} steps (rel_tol {recorded.rel_tol:g})"


def _figures(figures: CheckFigures) -> str:
    def numbers(values: Sequence[float]) -> str:
        return "[" + ", ".join(f"{value:.4g}" for value in values) + "]"

    return f"returns {numbers(figures.returns)}, action energies {numbers(figures.action_energies)}"


def add(args: argparse.Namespace, parser: argparse.ArgumentParser) -> int:
    """
    The ``add`` command.

    :param args: its arguments
    :param parser: its parser, for usage errors
    :return: the exit status
    """
    folder = Path(args.dir)
    try:
        entries = read_catalog(folder)
    except ValueError as error:
        parser.error(f"argument --dir: {error}")
    try:
        shippable = shippable_model(args.model, args.env, args.vecnormalize, args.no_vecnormalize)
    except ValueError as error:
        parser.error(f"argument --model: {error}")
    class_name = type(shippable.model.policy).__name__
    kinds = {name: kind for kind, name in KINDS.items()}
    if class_name not in kinds:
        parser.error(f"argument --model: its policy is a {class_name}; sb3-npg ships {', '.join(KINDS.values())}")
    kind = kinds[class_name]
    if args.policy is not None and args.policy != kind:
        parser.error(f"argument --policy: the model's policy is a {class_name}, a {kind} policy, not {args.policy}")
    seed, saved_seed = args.seed, shippable.model.seed
    if seed is None:
        if saved_seed is None:
            parser.error("argument --seed: the model does not record the seed it was trained with: give it")
        seed = int(saved_seed)
    elif saved_seed is not None and seed != saved_seed:
        parser.error(f"argument --seed: the model was trained with seed {saved_seed}, not {seed}")
    if shippable.model.num_timesteps == 0:
        parser.error("argument --model: the model has not been trained (it counts 0 steps)")
    if args.steps is not None and args.steps > shippable.model.num_timesteps:
        parser.error(
            f"argument --steps: the model counts {shippable.model.num_timesteps:,} steps, fewer than {args.steps:,}: "
            "is it the finished model?"
        )
    old = [entry for entry in entries if (entry.env_id, entry.policy) == (args.env, kind)]
    if old and not args.replace:
        parser.error(
            f"the catalog already ships a {kind} policy for {args.env} (seed {old[0].seed}, commit {old[0].commit}): "
            "pass --replace to replace it"
        )
    name = entry_file_name(args.env, kind)
    models = folder / MODELS_FOLDER
    with tempfile.TemporaryDirectory() as temporary:
        staged = Path(temporary) / name
        shippable.write(staged)
        replaced = sum((models / entry.file).stat().st_size for entry in old if (models / entry.file).is_file())
        size = package_data_size(folder) - replaced + staged.stat().st_size
        if size > SIZE_LIMIT:
            parser.error(
                f"argument --model: with it the catalog and models would weigh {size:,} bytes, over the limit of "
                f"{SIZE_LIMIT:,} that keeps the wheel small"
            )
        print(f"measuring {shippable.description} on {args.env} ...")
        measured = figures(args.env, staged, args)
        entry = PretrainedPolicy(
            env_id=args.env,
            policy=kind,
            file=name,
            seed=seed,
            commit=args.commit,
            command=args.command,
            steps=args.steps if args.steps is not None else measured["num_timesteps"],
            **measured,
        )
        models.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(staged, models / name)
    kept = [item for item in entries if (item.env_id, item.policy) != (args.env, kind)]
    write_catalog(folder, [*kept, entry])
    print(describe(entry))
    print(
        f"wrote {models / name} and {folder / CATALOG_FILE}; `python -m sb3_npg.pretrained gallery` rebuilds the README"
    )
    return 0


def gallery(args: argparse.Namespace, parser: argparse.ArgumentParser) -> int:
    """
    The ``gallery`` command.

    :param args: its arguments
    :param parser: its parser, for usage errors
    :return: the exit status
    """
    from sb3_npg.pretrained.gallery import (
        check_rendering,
        filmstrip_start,
        image_name,
        markdown,
        relative_image,
        replace_between_markers,
        write_filmstrip,
    )

    folder, readme, out = Path(args.dir), Path(args.readme), Path(args.out)
    try:
        entries = read_catalog(folder)
    except ValueError as error:
        parser.error(f"argument --dir: {error}")
    if not entries:
        parser.error(f"argument --dir: {folder} ships no policy (no {CATALOG_FILE}, or an empty one)")
    if not readme.is_file():
        parser.error(f"argument --readme: {readme} does not exist")
    text = readme.read_text()
    try:
        replace_between_markers(text, "", str(readme))  # a README without its markers stops before any measurement
    except ValueError as error:
        parser.error(f"argument --readme: {error}")
    filmed = [entry for entry in entries if filmstrip_start(entry) is not None]
    if filmed:
        try:
            check_rendering(filmed[0].env_id)
        except RuntimeError as error:
            parser.error(str(error))
    measured, images = [], {}
    for entry in entries:
        zip_path = folder / MODELS_FOLDER / entry.file
        if not zip_path.is_file():
            parser.error(f"argument --dir: the catalog names {zip_path}, which does not exist")
        entry = dataclasses.replace(entry, **figures(entry.env_id, zip_path, args))
        print(describe(entry))
        if filmstrip_start(entry) is not None:
            png = out / image_name(entry)
            write_filmstrip(_load_npg(zip_path), entry, png)
            images[(entry.env_id, entry.policy)] = relative_image(png, readme)
            print(f"wrote {png}")
        measured.append(entry)
    write_catalog(folder, measured)
    readme.write_text(replace_between_markers(text, markdown(measured, images), str(readme)))
    print(f"wrote {folder / CATALOG_FILE} and the table of {readme}")
    return 0


def check(args: argparse.Namespace, parser: argparse.ArgumentParser) -> int:
    """
    The ``check`` command.

    :param args: its arguments
    :param parser: its parser, for usage errors
    :return: 0 when every check is within its tolerance, else 1
    """
    folder = Path(args.dir)
    try:
        entries = read_catalog(folder)
    except ValueError as error:
        parser.error(f"argument --dir: {error}")
    chosen = [
        entry
        for entry in entries
        if (args.env is None or entry.env_id == args.env) and (args.policy is None or entry.policy == args.policy)
    ]
    if not chosen:
        parser.error(f"no shipped policy for --env {args.env} --policy {args.policy} in {folder}")
    failed = 0
    for entry in chosen:
        measured = run_check(_load_npg(folder / MODELS_FOLDER / entry.file), entry.env_id, entry.check)
        deviation, passed = entry.check.deviation(measured), entry.check.accepts(measured)
        failed += not passed
        print(
            f"{entry.env_id} {entry.policy}: {_figures(measured)} over {entry.check.steps} steps, recorded "
            f"{_figures(entry.check.figures)} (deviation {deviation:.2g}, rel_tol {entry.check.rel_tol:g}): "
            f"{'ok' if passed else 'FAILED'}"
        )
    return 1 if failed else 0


def list_entries(args: argparse.Namespace, parser: argparse.ArgumentParser) -> int:
    """
    The ``list`` command.

    :param args: its arguments
    :param parser: its parser, for usage errors
    :return: the exit status
    """
    try:
        entries = read_catalog(Path(args.dir))
    except ValueError as error:
        parser.error(f"argument --dir: {error}")
    for entry in entries:
        print(describe(entry))
    return 0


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
    import gymnasium as gym

    import simplepol_envs  # noqa: F401  (registers the tasks)

    try:
        gym.spec(text)
    except gym.error.Error as error:
        raise argparse.ArgumentTypeError(f"{text!r} is not a registered gymnasium id ({error})") from None
    return text


def build_parser() -> argparse.ArgumentParser:
    """:return: the parser of ``python -m sb3_npg.pretrained``"""
    parser = argparse.ArgumentParser(
        prog="python -m sb3_npg.pretrained",
        description="The policies shipped with sb3-npg: list, check, add one, rebuild the gallery.",
    )
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument(
        "--dir", default=str(PACKAGE_FOLDER), help="the catalog folder (default: the package's, %(default)s)"
    )
    measuring = argparse.ArgumentParser(add_help=False)
    measuring.add_argument(
        "--episodes", type=positive_int, default=EVALUATION_EPISODES, help="episodes of the return (default: 20)"
    )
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
    checking = commands.add_parser("check", parents=[common], help="repeat the shipped policies' checks")
    checking.add_argument("--env", type=_env_id, help="only this env's policies")
    checking.add_argument("--policy", type=_kind, help=f"only this kind ({', '.join(KINDS)})")
    checking.set_defaults(run=check, parser=checking)
    adding = commands.add_parser("add", parents=[common, measuring], help="add a trained NPG model to the catalog")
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
        "--out", default="docs/pretrained", help="folder of the filmstrips (default: docs/pretrained)"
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
