"""
The commands of ``python -m sb3_npg.pretrained`` (see :mod:`sb3_npg.pretrained.__main__`): ``add``, ``gallery``,
``check`` and ``list``, each run on its parsed arguments with its parser for usage errors.
"""

from __future__ import annotations

import argparse
import dataclasses
import shutil
import tempfile
from collections.abc import Sequence
from pathlib import Path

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
from sb3_npg.pretrained.gallery import (
    angle_text,
    check_rendering,
    filmstrip_start,
    image_name,
    markdown,
    relative_image,
    replace_between_markers,
    turned,
    write_filmstrip,
)
from sb3_npg.pretrained.measure import run_check
from sb3_npg.pretrained.shipping import check_package_size, figures, load_npg, shippable_model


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
        try:
            check_package_size(folder, staged, replaced)
        except ValueError as error:
            parser.error(f"argument --model: {error}")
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
            write_filmstrip(load_npg(zip_path), entry, png)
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
        measured = run_check(load_npg(folder / MODELS_FOLDER / entry.file), entry.env_id, entry.check)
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
