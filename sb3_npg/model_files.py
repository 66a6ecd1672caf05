"""The integrity check of a saved model's zip, before SB3 reads it: the one check of sb3_npg (``NPG.load``,
``NPG.set_parameters`` and the experiment runner's damaged runs)."""

import json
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
