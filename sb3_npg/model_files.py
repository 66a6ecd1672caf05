"""The integrity check of a saved model's zip, before SB3 reads it: the one check of sb3_npg (``NPG.load``,
``NPG.set_parameters`` and the experiment runner's damaged runs)."""

import base64
import json
import pickletools
import zipfile
from pathlib import Path
from typing import Any


def model_damage(path: Path) -> str | None:
    """
    Check an SB3 model file: its zip opens, every member passes its CRC check and its ``data`` member (the model's
    attributes) is readable JSON. The last check matters: SB3 stores ``policy.pth`` and the other torch files
    uncompressed, and they are zip archives too, so a model cut short often still opens, as the archive it was cut in.

    :param path: the model's ``.zip``
    :return: what is wrong with it, or ``None`` when it is intact
    """
    if not path.is_file():
        return "missing"
    try:
        with zipfile.ZipFile(path) as archive:
            bad = archive.testzip()
            if bad is not None:
                return f"damaged (its member {bad} fails its CRC check)"
            if "data" not in archive.namelist():
                return "damaged (no 'data' member: cut short, or not an SB3 model)"
            data = json.loads(archive.read("data"))
    except Exception as error:  # a damaged zip raises many kinds of errors (BadZipFile, EOFError, zlib.error, ...)
        return f"damaged ({type(error).__name__}: {error})"
    if not isinstance(data, dict):
        return "damaged (its 'data' member is not an SB3 model's attributes)"
    return None


def check_model_file(path: Any, reader: str = "NPG.load") -> None:
    """
    Raise a ``ValueError`` naming a model file that is not an intact zip (truncated, damaged, without SB3's ``data``;
    see :func:`model_damage`).

    A file object is left to SB3; so is a missing file (SB3's ``FileNotFoundError`` names it). As SB3 does, a path
    without its ``.zip`` suffix is looked up with it.

    :param path: the model: a path (str or ``Path``), or a file object
    :param reader: who reads the file, named in the error
    """
    if not isinstance(path, str | Path):
        return
    file = Path(path)
    if not file.is_file() and Path(f"{file}.zip").is_file():
        file = Path(f"{file}.zip")
    if not file.is_file():
        return
    damage = model_damage(file)
    if damage is not None:
        raise ValueError(f"{reader}: {file} is not an intact model zip (truncated?): {damage}")


def saved_policy_class(path: Any) -> str | None:
    """
    :param path: a model zip
    :return: the ``module.Class`` of the policy it was saved with, read from its ``data`` without unpickling
        anything; ``None`` when that cannot be read (a file object, a damaged zip, a class pickled by value)
    """
    if not isinstance(path, str | Path):
        return None
    file = Path(path) if Path(path).is_file() else Path(f"{path}.zip")
    try:
        with zipfile.ZipFile(file) as archive:
            entry = json.loads(archive.read("data"))["policy_class"]
        module = entry["__module__"]
        pickled = base64.b64decode(entry[":serialized:"])
        strings = [arg for _, arg, _ in pickletools.genops(pickled) if isinstance(arg, str)]
    except Exception:  # anything unreadable: nothing to tell
        return None
    if module not in strings[:-1]:
        return None
    return f"{module}.{strings[strings.index(module) + 1]}"


def check_saved_policy(path: Any, policy_class: type, reader: str) -> None:
    """
    :param path: a model zip
    :param policy_class: the policy class of the model it is to be read into
    :param reader: who reads the file, named in the error
    :raises ValueError: when the zip names another policy class (a model of another algorithm, such as PPO's
        ``ActorCriticPolicy``, or another NPG policy)
    """
    saved = saved_policy_class(path)
    expected = f"{policy_class.__module__}.{policy_class.__qualname__}"
    if saved is not None and saved != expected:
        raise ValueError(
            f"{reader}: {path} was saved with the policy {saved}, not this model's {expected}: it is a model of "
            "another algorithm or policy; load it with the algorithm and policy that saved it"
        )
