"""The integrity check of a saved model's zip, before SB3 reads it."""

import zipfile
from pathlib import Path
from typing import Any


def check_model_file(path: Any, reader: str = "NPG.load") -> None:
    """
    Raise a ``ValueError`` naming a model file that is not an intact zip (truncated, damaged, without SB3's ``data``).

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
    try:
        with zipfile.ZipFile(file) as archive:
            damaged = archive.testzip()
            missing = "data" not in archive.namelist()
    except (OSError, zipfile.BadZipFile, EOFError) as error:
        raise ValueError(f"{reader}: {file} is not an intact model zip (truncated or damaged?): {error}") from error
    if damaged is not None or missing:
        problem = f"member {damaged} is damaged" if damaged is not None else "it has no 'data' member"
        raise ValueError(f"{reader}: {file} is not an intact model zip: {problem}")
