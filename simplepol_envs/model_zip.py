"""A saved Stable-Baselines3 model zip, read without loading the model: whether it is intact, and its saved data."""

from __future__ import annotations

import json
import zipfile
from typing import Any


def saved_data(model_path: str) -> dict[str, Any]:
    """
    :param model_path: path of the ``.zip``
    :return: the attributes that ``save`` wrote (its ``data`` entry: hyperparameters, ``policy_class``, ...)
    """
    with zipfile.ZipFile(model_path) as archive:
        return json.loads(archive.read("data"))


def check_intact(model_path: str) -> None:
    """
    Fail clearly on a truncated or damaged model zip, before a loader reports it as something else.

    :param model_path: path of the ``.zip``
    :raise ValueError: when the file is not a readable zip whose members are intact and that has SB3's ``data``
    """
    try:
        with zipfile.ZipFile(model_path) as archive:
            intact = archive.testzip() is None and "data" in archive.namelist()
    except (OSError, zipfile.BadZipFile, EOFError):
        intact = False
    if not intact:
        raise ValueError(f"Model file {model_path!r} is not an intact SB3 model zip (truncated or damaged?)")
