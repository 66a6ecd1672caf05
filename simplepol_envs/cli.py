"""
The command-line convention shared by ``play``, ``getup``, ``filmstrip`` and ``robustness``: one parent parser
(:func:`common_parser`) with the env id (first, or ``--env``), ``--model`` (or ``--policy KIND``: a policy an
installed package ships, see :func:`parse_command_line`), ``--algo``, ``--vecnormalize``/``--no-vecnormalize``,
``--env-kwargs key:value ...`` (read like rl-zoo's ``StoreDict``), ``--seed``, ``--episodes`` and ``--out DIR``
(the folder a tool writes its files into, ``<out>/<name>.<suffix>``), and the argparse ``type`` functions that turn
a bad number into a usage error (exit status 2) instead of a traceback.

The old spellings still work for one release, with a deprecation warning on stderr: ``--out-dir DIR``
(robustness), a JSON dict as the single ``--env-kwargs`` value, and ``--out FILE`` naming the file itself
(``getup.csv``, ``filmstrip.png``, ``play.mp4``; see :func:`output_file`).
"""

from __future__ import annotations

import argparse
import ast
import json
import os
from collections.abc import Callable, Iterator, Sequence
from typing import Any

import gymnasium as gym

from simplepol_envs.loading import EvaluatedModel, load_for_evaluation
from simplepol_envs.pretrained import pretrained_kinds, pretrained_model
from simplepol_envs.vocabulary import (  # noqa: F401  (the number types, still importable from here)
    DeprecatedAlias,
    add_deprecated_alias,
    deprecated,
    finite_float,
    folder_problem,
    non_negative_float,
    non_negative_int,
    positive_float,
    positive_int,
)
from simplepol_envs.zoo_runs import zoo_run

#: The files the tools write in ``--out`` (the old spelling ``--out FILE`` ends in one of them).
FILE_SUFFIXES = (".csv", ".png", ".mp4", ".md")


def parse_pairs(values: Sequence[str]) -> dict[str, Any]:
    """
    Read ``key:value`` pairs as rl-zoo's ``StoreDict`` does (the key ends at the first ``:``), each value a Python
    literal (``ast.literal_eval``: ``1``, ``0.5``, ``True``, ``None``, ``"'text'"``, ``[1, 2]``).

    :param values: the pairs
    :return: the dict
    :raise ValueError: naming a pair without ``:`` or a value that is not a literal
    """
    parsed = {}
    for pair in values:
        key, colon, text = pair.partition(":")
        if not (colon and key):
            raise ValueError(f"expected key:value, got {pair!r}")
        try:
            parsed[key] = ast.literal_eval(text)
        except (ValueError, SyntaxError, TypeError, MemoryError, RecursionError):
            raise ValueError(
                f"the value of {key!r}, {text!r}, is not a Python literal (quote a string: {key}:\"'{text}'\")"
            ) from None
    return parsed


class StoreDict(argparse.Action):
    """
    ``--env-kwargs key:value ...`` as a dict (see :func:`parse_pairs`); a single value that starts with ``{`` is
    read as the JSON dict of the old spelling, with a deprecation warning.
    """

    def __call__(
        self,
        parser: argparse.ArgumentParser,
        namespace: argparse.Namespace,
        values: str | Sequence[Any] | None,
        option_string: str | None = None,
    ) -> None:
        values = [values] if isinstance(values, str) else list(values or [])
        if len(values) == 1 and values[0].lstrip().startswith("{"):
            try:
                parsed = json.loads(values[0])
            except json.JSONDecodeError as error:
                parser.error(f"argument {option_string}: {values[0]!r} is not a JSON dict ({error})")
            if not isinstance(parsed, dict):
                parser.error(f"argument {option_string}: {values[0]!r} is not a JSON dict")
            deprecated(f"{option_string} as a JSON dict", f"{option_string} key:value ... (e.g. max_episode_steps:100)")
        else:
            try:
                parsed = parse_pairs(values)
            except ValueError as error:
                parser.error(f"argument {option_string}: {error}")
        setattr(namespace, self.dest, parsed)


def add_model_arguments(
    parser: argparse.ArgumentParser | argparse._ArgumentGroup, vecnormalize: bool = True, many: bool = False
) -> None:
    """
    Add the options that say how to load a model: ``--algo``, ``--vecnormalize`` and ``--no-vecnormalize``.

    :param parser: a command line's parser, or one of its argument groups
    :param vecnormalize: add ``--vecnormalize``
    :param many: for a command of several models: ``--algo`` and ``--vecnormalize`` take one value or one per model
    """
    nargs, each = ("+", " (one, or one per model)") if many else (None, "")
    parser.add_argument(
        "--algo", nargs=nargs, help=f"ppo, sac, ... or module:Class such as sb3_npg:NPG{each} (default: detected)"
    )
    if vecnormalize:
        parser.add_argument(
            "--vecnormalize", nargs=nargs, help=f"VecNormalize .pkl{each} (default: found beside the model)"
        )
    parser.add_argument("--no-vecnormalize", action="store_true", help="do not look for VecNormalize files")


def common_parser(
    many_models: bool = False,
    vecnormalize: bool = True,
    episodes: int | None = 1,
    out: str | None = None,
    name: str | None = None,
) -> argparse.ArgumentParser:
    """
    The parent parser of the tools (``argparse.ArgumentParser(parents=[common_parser()])``); a new one each call,
    so that a tool's ``set_defaults`` changes only its own. Parse with :func:`parse_command_line`, which settles
    the env id (given first or as ``--env``) and the model (``--model``, else a shipped one: ``--policy``).

    :param many_models: ``--model`` and ``--policy`` take several models, ``--algo`` and ``--vecnormalize`` one
        or one per model
    :param vecnormalize: add ``--vecnormalize``
    :param episodes: the default of ``--episodes`` (``None``: no ``--episodes``, for a tool of one episode)
    :param out: the default of ``--out`` (``None``: no files unless asked for)
    :param name: the default of ``--name``, the stem of the files in ``--out`` (``None``: the tool chooses)
    :return: the parser, without ``-h``
    """
    parser = argparse.ArgumentParser(add_help=False)
    parser.set_defaults(many_models=many_models)
    group = parser.add_argument_group("options shared by the simplepol commands")
    group.add_argument("env_id", nargs="?", metavar="ENV", help="gymnasium id (or --env)")
    group.add_argument(
        "--model",
        nargs="+" if many_models else None,
        help="saved SB3 model" + ("s" if many_models else "") + " (.zip) or rl-zoo run folder(s) holding <env>.zip "
        "(default: the policy shipped for the env, see --policy)",
    )
    kinds = {
        "nargs": "+" if many_models else None,
        "choices": pretrained_kinds() or None,
    }  # none: see parse_command_line
    group.add_argument(
        "--policy",
        help="instead of --model, the policy of this kind shipped for the env"
        + (" (several: one each)" if many_models else "")
        + " (default: the best kind shipped)",
        **kinds,
    )
    add_deprecated_alias(group, "--pretrained", "--policy", **kinds)
    add_model_arguments(group, vecnormalize=vecnormalize, many=many_models)
    group.add_argument("--env", help="gymnasium id (or given first)")
    group.add_argument(
        "--env-kwargs",
        nargs="+",
        action=StoreDict,
        default={},
        metavar="KEY:VALUE",
        help="constructor arguments of the env, each value a Python literal (e.g. max_episode_steps:100 "
        "prone_fraction:0.5 \"name:'text'\")",
    )
    group.add_argument("--seed", type=non_negative_int, default=0, help="seed of the first episode (default: 0)")
    if episodes is not None:
        group.add_argument(
            "--episodes", type=positive_int, default=episodes, help="number of episodes (default: %(default)s)"
        )
    written = "%(default)s" if out is not None else "none written"
    group.add_argument("--out", metavar="DIR", default=out, help=f"folder to write the files into (default: {written})")
    group.add_argument("--name", default=name, help="stem of the files written in --out (default: %(default)s)")
    return parser


def parse_command_line(parser: argparse.ArgumentParser, argv: Sequence[str] | None = None) -> argparse.Namespace:
    """
    Parse a tool's command line (a parser built on :func:`common_parser`) and settle what the shared options leave
    open, with a usage error for what does not fit: the env id, given first or as ``--env``; and the model,
    ``--model`` or else the policy an installed package ships for the env (``--policy KIND``, or its best kind;
    see :func:`~simplepol_envs.pretrained.pretrained_model`), whose file becomes ``args.model`` and whose algorithm
    ``args.algo`` (unless given). A shipped policy normalizes its observations itself: ``--vecnormalize`` with it is
    a usage error, and no statistics are looked for.

    A model from an rl-zoo run is played on the env its run was trained on, as rl-zoo's ``enjoy`` does: the run's
    ``env_kwargs`` (see :meth:`~simplepol_envs.zoo_runs.ZooRun.env_kwargs`) updated by ``--env-kwargs``; models
    whose runs made their envs differently are a usage error.

    :param parser: the tool's parser
    :param argv: arguments (``None``: ``sys.argv``)
    :return: the parsed arguments; ``args.env`` is the env id
    """
    args = parser.parse_args(argv)
    if args.out is not None:
        # The old spelling --out FILE<suffix> names the file: its folder is the one to check.
        old_file = args.out.lower().endswith(FILE_SUFFIXES) and not os.path.isdir(args.out)
        problem = folder_problem(os.path.dirname(args.out) or "." if old_file else args.out)
        if problem is not None:
            parser.error(f"argument --out: {problem}")
    models = _listed(args.model)
    if args.env_id is not None and args.env is not None and args.env_id != args.env:
        parser.error(f"the env id is given twice, {args.env_id!r} and --env {args.env!r}: give it once")
    args.env = args.env or args.env_id
    if args.env is None:
        misread = [model for model in models if model in gym.registry]
        hint = f" ({misread[0]!r} after --model is read as a model: give the env id first)" if misread else ""
        parser.error(f"the env id is required: give it first (e.g. SimpleHopperDiverse-v0) or as --env{hint}")
    if models and args.policy:
        parser.error("argument --policy: not allowed with argument --model (it loads the policy shipped for the env)")
    if not models:
        if getattr(args, "vecnormalize", None):
            parser.error(
                "argument --vecnormalize: not allowed without --model (a shipped policy normalizes its observations)"
            )
        kinds = args.policy if isinstance(args.policy, list) else [args.policy]
        try:
            found = [pretrained_model(args.env, kind) for kind in kinds]
        except ValueError as error:
            parser.error(f"argument --policy: {error}" if args.policy else f"no --model given, and {error}")
        paths, algos = [path for path, _ in found], [algo for _, algo in found]
        args.model = paths if args.many_models else paths[0]
        if args.algo is None:
            args.algo = algos if args.many_models else algos[0]
        args.no_vecnormalize = True
    else:
        args.env_kwargs = {**_runs_env_kwargs(parser, models), **args.env_kwargs}
    return args


def _runs_env_kwargs(parser: argparse.ArgumentParser, models: Sequence[str]) -> dict[str, Any]:
    """:return: the ``env_kwargs`` of the rl-zoo runs the models belong to (the same for all of them)"""
    found: dict[str, dict[str, Any]] = {}
    for model in models:
        run = zoo_run(model)
        if run is not None:
            try:
                found[model] = run.env_kwargs()
            except ValueError as error:
                parser.error(f"argument --model: {error}")
    first = next(iter(found.values()), {})
    if any(kwargs != first for kwargs in found.values()):
        listed = "; ".join(f"{model}: {kwargs}" for model, kwargs in found.items())
        parser.error(f"argument --model: the runs made their envs with different env_kwargs ({listed})")
    return first


def output_file(out: str | None, name: str, suffix: str, option: str = "--out") -> str | None:
    """
    The file a tool writes: ``<out>/<name><suffix>``; or, for the old spelling ``--out FILE<suffix>`` (when ``out``
    ends in ``suffix`` and is not a folder), that file, with a deprecation warning.

    :param out: the ``--out`` folder, or ``None``
    :param name: the file name's stem
    :param suffix: its suffix, such as ``".csv"``
    :param option: the option, for the warning
    :return: the path, or ``None`` when ``out`` is ``None``
    """
    if out is None:
        return None
    if out.lower().endswith(suffix) and not os.path.isdir(out):
        folder = os.path.dirname(out) or "."
        deprecated(f"{option} {out} (a file)", f"{option} {folder} (the folder; it writes {name}{suffix} there)")
        return out
    return os.path.join(out, name + suffix)


def per_model(values: Sequence[Any] | None, n_models: int, flag: str) -> list[Any]:
    """
    :param values: the values of an option that takes one value or one per model, or ``None``
    :param n_models: the number of models
    :param flag: the option, for the error
    :return: one value per model (``None`` each when not given)
    :raise ValueError: when there are neither one nor ``n_models`` values
    """
    if not values:
        return [None] * n_models
    if len(values) == 1:
        return list(values) * n_models
    if len(values) != n_models:
        raise ValueError(f"{flag} takes one value or one per model ({n_models}), got {len(values)}")
    return list(values)


def _listed(values: str | Sequence[Any] | None) -> list[Any]:
    """:return: the values of an option that takes one value or several, as a list (empty when not given)"""
    return [values] if isinstance(values, str) else list(values or [])


def load_models(
    args: argparse.Namespace, make_env: Callable[[], gym.Env] | None = None
) -> Iterator[tuple[str, EvaluatedModel]]:
    """
    The models of a command line parsed by :func:`parse_command_line`: each ``--model`` with its ``--algo`` and
    ``--vecnormalize`` (one, or one per model; see :func:`per_model`), loaded one at a time as they are iterated
    (see :func:`~simplepol_envs.loading.load_for_evaluation`).

    :param args: the parsed command line
    :param make_env: builds the env each model is to act in (``None``: none is made)
    :return: each ``--model`` as given and the model loaded with its statistics
    :raise ValueError: at once, when ``--algo`` or ``--vecnormalize`` has neither one value nor one per model
    """
    models = _listed(args.model)
    algos = per_model(_listed(args.algo), len(models), "--algo")
    statistics = per_model(_listed(getattr(args, "vecnormalize", None)), len(models), "--vecnormalize")
    search, env_kwargs = not args.no_vecnormalize, args.env_kwargs
    return (
        (model, load_for_evaluation(model, args.env, algo, path, search, env_kwargs, make_env))
        for model, algo, path in zip(models, algos, statistics, strict=True)
    )
