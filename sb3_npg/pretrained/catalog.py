"""
The catalog of the shipped policies: ``catalog.json`` in the folder of :mod:`sb3_npg.pretrained`, one entry per env
and policy kind, the zips in its ``models/`` folder. An entry says how the policy was trained (seed, commit, command,
steps) and what it measured (its mean-action return, the get-up figures of ``python -m simplepol_envs.getup`` on
the tasks with lying starts, the turn-back of Figure 5's turn test on the tasks whose body can turn, and a short
:class:`Check` that a fresh install can repeat).

The JSON mirrors the dataclasses (``dataclasses.asdict``, a tuple as a list); a figure that is not a number (a NaN
time to get up when the policy never got up) is written as ``null``.
"""

from __future__ import annotations

import dataclasses
import json
import math
import types
import typing
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

from sb3_npg.hyperparameters import is_number
from sb3_npg.policies import POLICY_KINDS

if TYPE_CHECKING:
    from importlib.resources.abc import Traversable

#: The catalog's file, in the folder of :mod:`sb3_npg.pretrained` (or the folder given to ``add`` and ``gallery``).
CATALOG_FILE = "catalog.json"
#: The folder of the model zips, beside the catalog.
MODELS_FOLDER = "models"
#: The catalog's format; a catalog of another format is refused.
FORMAT = 3
#: What the older formats meant, for the error that refuses them.
OLDER_FORMATS: dict[int, str] = {
    1: "its checks are the mean return of whole episodes, which a tiny change of the observations can flip",
    2: "its checks compare returns only, which a policy can keep while it acts otherwise: a stock Hopper's return "
    "moves by 0.5% when its actor is scaled by 0.9",
}
#: Policy kind -> the policy class of its models: the kinds the policies registered (``register_policy(kind=...)``).
KINDS: dict[str, str] = {kind: policy.__name__ for kind, policy in POLICY_KINDS.items()}


@dataclass(frozen=True)
class Evaluation:
    """
    The return with mean actions over ``episodes`` episodes of the registered env, reset with seeds ``seed``,
    ``seed + 1``, ...

    :param episodes: number of episodes
    :param seed: seed of the first reset
    :param return_mean: mean of the returns
    :param return_std: their standard deviation
    """

    episodes: int
    seed: int
    return_mean: float
    return_std: float


class CheckFigures(NamedTuple):
    """
    What one run of a :class:`Check` measures, one number per episode.

    :param returns: the return of each episode's first ``steps`` steps
    :param action_energies: the mean square of the (clipped) mean action over those steps: how hard the policy
        pushes, which moves when it acts otherwise even where the return stays (a robust gait)
    """

    returns: tuple[float, ...]
    action_energies: tuple[float, ...]


def _relative_change(measured: Sequence[float], recorded: Sequence[float], name: str) -> float:
    """:return: the largest change of one episode's figure, relative to the recorded figures' mean magnitude"""
    if len(measured) != len(recorded):
        raise ValueError(f"expected {len(recorded)} {name}, one per episode of the check, got {len(measured)}")
    scale = math.fsum(abs(value) for value in recorded) / len(recorded)
    changes = (abs(float(new) - old) for new, old in zip(measured, recorded, strict=True))
    return max(changes) / max(scale, 1e-12)


@dataclass(frozen=True)
class Check:
    """
    A short deterministic evaluation that tells that a shipped policy loads and acts as it did when measured: over
    the first ``steps`` steps (fewer where the episode ends sooner) of each of ``episodes`` episodes of the
    registered env, reset with seeds ``seed``, ``seed + 1``, ..., mean actions, the return and the mean square of
    the actions (:class:`CheckFigures`). Short, so that it measures how the policy acts and not where a chaotic whole
    episode ends up; both figures, because a robust policy can keep its return while acting otherwise.

    :param episodes: number of episodes
    :param seed: seed of the first reset
    :param steps: steps of each episode that count
    :param returns: the return of each episode's first ``steps`` steps, measured when the policy was added
    :param action_energies: the mean square of the mean actions over those steps, measured then
    :param rel_tol: the tolerance of a new measurement: each episode's return must come within ``rel_tol`` times
        the recorded returns' mean magnitude of its recorded one, and its action energy likewise. Twice the largest
        :meth:`deviation` that noise at float32 resolution on the observations caused when it was measured, at
        least 1%
    """

    episodes: int
    seed: int
    steps: int
    returns: tuple[float, ...]
    action_energies: tuple[float, ...]
    rel_tol: float

    @property
    def seeds(self) -> list[int]:
        """:return: the reset seeds of the episodes"""
        return list(range(self.seed, self.seed + self.episodes))

    @property
    def return_mean(self) -> float:
        """:return: the mean of the recorded returns"""
        return math.fsum(self.returns) / len(self.returns)

    @property
    def figures(self) -> CheckFigures:
        """:return: the recorded figures"""
        return CheckFigures(self.returns, self.action_energies)

    def deviation(self, measured: CheckFigures) -> float:
        """
        :param measured: a new measurement, one return and one action energy per episode
        :return: the largest change of an episode's return or action energy from the recorded one, relative to the
            recorded ones' mean magnitude (so that one episode's return near 0 does not make it tight)
        :raise ValueError: when ``measured`` has not one figure of each per episode
        """
        return max(
            _relative_change(measured.returns, self.returns, "returns"),
            _relative_change(measured.action_energies, self.action_energies, "action energies"),
        )

    def accepts(self, measured: CheckFigures) -> bool:
        """
        :param measured: a new measurement, one return and one action energy per episode
        :return: whether each is within ``rel_tol`` of the recorded one (:meth:`deviation`)
        """
        return self.deviation(measured) <= self.rel_tol


@dataclass(frozen=True)
class GetUp:
    """
    The get-up figures of ``python -m simplepol_envs.getup`` (:func:`simplepol_envs.getup.summarize`): ``episodes``
    lying and as many standing starts, reset with seeds ``seed``, ``seed + 1``, ..., mean actions.

    :param episodes: starts of each kind
    :param seed: seed of the first reset
    :param within: seconds a lying start has to get up
    :param up_share: share of the lying starts up within ``within`` seconds
    :param time_to_up: mean time until up (s), over those (NaN when none)
    :param speed_after_up: their mean forward speed once up (m/s)
    :param speed_standing: the mean forward speed from standing starts (m/s)
    :param ratio: ``speed_after_up / speed_standing``
    """

    episodes: int
    seed: int
    within: float
    up_share: float
    time_to_up: float
    speed_after_up: float
    speed_standing: float
    ratio: float


@dataclass(frozen=True)
class TurnBack:
    """
    Whether a policy turns back to its desired direction (+x) after its heading is changed: Figure 5's turn test
    (:func:`simplepol_envs.robustness.evaluate_robustness`, mean actions) on the task's Peaked configuration (the
    stock start facing +x), the body turned about the vertical by ``angle`` and by ``-angle`` at 2 s, ``episodes``
    episodes per angle (and as many unturned), reset with seeds ``seed``, ``seed + 1``, ...

    :param episodes: episodes per angle
    :param seed: seed of the first reset
    :param angle: the turn (rad)
    :param distance_unturned: the mean distance along +x over an unturned episode (m)
    :param distance_turned: the mean over the episodes turned by ``angle`` and by ``-angle`` (m)
    :param ratio: ``distance_turned / distance_unturned`` (NaN when the latter is 0)
    """

    episodes: int
    seed: int
    angle: float
    distance_unturned: float
    distance_turned: float
    ratio: float


@dataclass(frozen=True)
class PretrainedPolicy:
    """
    One shipped policy.

    :param env_id: the gymnasium id it was trained on
    :param policy: its kind, a key of :data:`KINDS`
    :param file: its zip's name in the ``models/`` folder
    :param sha256: the zip's SHA-256 (the figures were measured on exactly this file)
    :param seed: the training seed
    :param commit: the git commit of sb3-npg that trained it
    :param command: the command that trained it
    :param steps: the training budget the command named (env steps)
    :param num_timesteps: the env steps the model counts (whole iterations: at least ``steps``)
    :param evaluation: its mean-action return
    :param check: the short evaluation a fresh install repeats
    :param getup: the get-up figures (``None`` for a task without lying starts)
    :param turn: the turn-back (``None`` for a task whose body cannot turn; a catalog entry without it reads so)
    """

    env_id: str
    policy: str
    file: str
    sha256: str
    seed: int
    commit: str
    command: str
    steps: int
    num_timesteps: int
    evaluation: Evaluation
    check: Check
    getup: GetUp | None = None
    turn: TurnBack | None = None

    @property
    def policy_class(self) -> str:
        """:return: the name of the policy class of its model (``RFFPolicy``, ``LinearPolicy``)"""
        return KINDS[self.policy]

    def to_dict(self) -> dict[str, Any]:
        """:return: the entry as the catalog's JSON holds it (NaN as ``None``)"""
        return _to_json(dataclasses.asdict(self))

    @classmethod
    def from_dict(cls, data: Any, where: str = "entry") -> PretrainedPolicy:
        """
        :param data: an entry of the catalog's JSON
        :param where: what to call it in an error
        :return: the entry
        :raise ValueError: naming a missing, unknown or mistyped field, or an unknown policy kind
        """
        entry = _from_dict(cls, data, where)
        check = entry.check
        if (
            check.episodes < 1
            or check.steps < 1
            or len(check.returns) != check.episodes
            or len(check.action_energies) != check.episodes
        ):
            raise ValueError(
                f"{where}.check: needs at least 1 episode and 1 step and one return and one action energy per "
                f"episode, got {check.episodes} episode(s), {check.steps} step(s), {len(check.returns)} return(s), "
                f"{len(check.action_energies)} action energies"
            )
        if entry.turn is not None and entry.turn.episodes < 1:
            raise ValueError(f"{where}.turn: needs at least 1 episode per angle, got {entry.turn.episodes}")
        if entry.policy not in KINDS:
            raise ValueError(f"{where}: policy {entry.policy!r} is not a kind of policy: expected one of {list(KINDS)}")
        if Path(entry.file).name != entry.file or not entry.file.endswith(".zip"):
            raise ValueError(f"{where}: file {entry.file!r} must be the name of a .zip in {MODELS_FOLDER}/")
        return entry


def entry_file_name(env_id: str, policy: str) -> str:
    """
    :param env_id: the env id
    :param policy: the policy kind
    :return: the name of the zip of that env's policy of that kind (``SimpleHopperDiverse-v0_rff.zip``)
    """
    return f"{env_id}_{policy}.zip"


def _to_json(value: Any) -> Any:
    if isinstance(value, dict):
        return {key: _to_json(item) for key, item in value.items()}
    if isinstance(value, list | tuple):
        return [_to_json(item) for item in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _from_dict(cls: type, data: Any, where: str) -> Any:
    """Build the dataclass ``cls`` from its JSON dict, checking the fields' names and types."""
    if not isinstance(data, dict):
        raise ValueError(f"{where} must be a JSON object, got {data!r}")
    fields = {field.name: field for field in dataclasses.fields(cls)}
    unknown = sorted(set(data) - set(fields))
    missing = sorted(name for name, field in fields.items() if name not in data and field.default is not None)
    if unknown or missing:
        problems = ([f"unknown field(s) {unknown}"] if unknown else []) + ([f"missing {missing}"] if missing else [])
        raise ValueError(f"{where}: {'; '.join(problems)}")
    hints = typing.get_type_hints(cls)
    values = {}
    for name, value in data.items():
        kind, optional = hints[name], False
        if typing.get_origin(kind) in (typing.Union, types.UnionType):
            kind, optional = next(arg for arg in typing.get_args(kind) if arg is not type(None)), True
        if value is None and optional:
            values[name] = None
        elif dataclasses.is_dataclass(kind):
            values[name] = _from_dict(kind, value, f"{where}.{name}")
        elif kind is float and value is None:
            values[name] = math.nan
        elif kind is float and is_number(value):
            values[name] = float(value)
        elif kind in (int, str) and isinstance(value, kind) and not isinstance(value, bool):
            values[name] = value
        elif typing.get_origin(kind) is tuple:  # tuple[float, ...]: a list of numbers
            if not (isinstance(value, list) and all(is_number(item) for item in value)):
                raise ValueError(f"{where}: {name} must be a list of numbers, got {value!r}")
            values[name] = tuple(float(item) for item in value)
        else:
            raise ValueError(f"{where}: {name} must be {getattr(kind, '__name__', kind)}, got {value!r}")
    return cls(**values)


def read_catalog(folder: Path | Traversable) -> list[PretrainedPolicy]:
    """
    :param folder: the folder of the catalog (the package's, or one given to ``add``)
    :return: its entries, in the file's order (none when the folder has no catalog yet)
    :raise ValueError: naming what is wrong with the file: not JSON, another format (an older one: what it meant and
        how to measure its policies again), a bad entry, two entries for the same env and kind
    """
    source = folder / CATALOG_FILE
    if not source.is_file():
        return []
    try:
        content = json.loads(source.read_text())
    except json.JSONDecodeError as error:
        raise ValueError(f"{source} is not JSON: {error}") from None
    older = content.get("format") if isinstance(content, dict) else None
    if type(older) is int and older in OLDER_FORMATS:
        raise ValueError(
            f"{source} has format {older}, an older sb3-npg's ({OLDER_FORMATS[older]}); this one reads format "
            f"{FORMAT}: measure its policies again into a new folder (`python -m sb3_npg.pretrained add --dir NEW "
            "--model ZIP ...`, each zip as it is shipped, with its seed, commit, command and steps)"
        )
    if (
        not isinstance(content, dict)
        or content.get("format") != FORMAT
        or not isinstance(content.get("policies"), list)
    ):
        raise ValueError(f"{source} must be a JSON object with format {FORMAT} and a list of policies")
    entries = [
        PretrainedPolicy.from_dict(item, f"{source}: policies[{index}]")
        for index, item in enumerate(content["policies"])
    ]
    seen: set[tuple[str, str]] = set()
    for entry in entries:
        if (entry.env_id, entry.policy) in seen:
            raise ValueError(f"{source}: two entries for the {entry.policy} policy of {entry.env_id}")
        seen.add((entry.env_id, entry.policy))
    return entries


def write_catalog(folder: Path, entries: list[PretrainedPolicy]) -> Path:
    """
    Write the catalog, its entries sorted by env id and kind.

    :param folder: the folder of the catalog
    :param entries: the entries
    :return: the file
    """
    ordered = sorted(entries, key=lambda entry: (entry.env_id, entry.policy))
    content = {"format": FORMAT, "policies": [entry.to_dict() for entry in ordered]}
    target = Path(folder) / CATALOG_FILE
    target.write_text(json.dumps(content, indent=2, allow_nan=False) + "\n")
    return target
