"""
The optional dependencies of the ``sb3-npg`` distribution (which ships ``sb3_npg`` and ``simplepol_envs``): the
core install trains; tables and plots need the ``plots`` extra (pandas, matplotlib), videos the ``video`` extra
(imageio, imageio-ffmpeg, moviepy). A command that needs one says which extra to install::

    pd = import_extra("pandas", "plots", "the robustness evaluation")
"""

from __future__ import annotations

import importlib
from types import ModuleType

#: The extras of setup.cfg and what each one installs.
EXTRAS: dict[str, tuple[str, ...]] = {
    "plots": ("matplotlib", "pandas"),
    "video": ("imageio", "imageio-ffmpeg", "moviepy"),
}


def missing_extra(package: str, extra: str, needed_by: str) -> ImportError:
    """
    The error to raise when an optional dependency is missing.

    :param package: the package that could not be imported
    :param extra: the extra of ``sb3-npg`` that installs it, a key of :data:`EXTRAS`
    :param needed_by: what needs it, for the message
    :return: an ``ImportError`` naming the package and the extra
    """
    if extra not in EXTRAS:
        raise ValueError(f"Unknown extra {extra!r}: expected one of {', '.join(EXTRAS)}")
    return ImportError(f'{needed_by} needs {package}, which is not installed: pip install "sb3-npg[{extra}]"')


def import_extra(module: str, extra: str, needed_by: str, package: str | None = None) -> ModuleType:
    """
    Import an optional dependency, or fail naming the extra that installs it.

    :param module: the module to import (``"pandas"``, ``"matplotlib.figure"``)
    :param extra: the extra of ``sb3-npg`` that installs it, a key of :data:`EXTRAS`
    :param needed_by: what needs it, for the message
    :param package: the package to name in the message (default: the module's top-level package)
    :return: the module
    :raise ImportError: naming the package and the extra (see :func:`missing_extra`)
    """
    try:
        return importlib.import_module(module)
    except ImportError as error:
        raise missing_extra(package or module.partition(".")[0], extra, needed_by) from error
