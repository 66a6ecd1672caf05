"""
The optional dependencies (``simplepol_envs/extras.py``): every command that needs one says which extra installs it.
A missing package is simulated with ``sys.modules[name] = None``, which makes its import fail.
"""

import configparser
import importlib
import sys
from collections.abc import Callable
from pathlib import Path

import pandas as pd
import pytest

from sb3_npg import zoo
from simplepol_envs import filmstrip
from simplepol_envs._utils import video_writer
from simplepol_envs.extras import EXTRAS, missing_extra
from simplepol_envs.robustness import plot_robustness


def _hide(monkeypatch: pytest.MonkeyPatch, package: str) -> None:
    """Make ``import package`` (and of its submodules) fail for the rest of the test."""
    for name in [name for name in sys.modules if name == package or name.startswith(f"{package}.")] + [package]:
        monkeypatch.setitem(sys.modules, name, None)


def _reimport(monkeypatch: pytest.MonkeyPatch, *modules: str) -> Callable[[], object]:
    """:return: a call that imports the first of ``modules`` afresh (all of them are forgotten until teardown)"""
    for module in modules:
        parent, _, child = module.rpartition(".")
        if module in sys.modules:  # the package's attribute too, which a successful import would replace
            monkeypatch.setattr(sys.modules[parent], child, sys.modules[module])
        monkeypatch.delitem(sys.modules, module, raising=False)
    return lambda: importlib.import_module(modules[0])


REPORT_MODULES = [
    f"sb3_npg.experiments.{name}" for name in ("report", "results", "tables", "plots", "markdown", "pandas_extra")
]
SUMMARY = pd.DataFrame({"perturbation": ["push"], "magnitude": [0.0], "distance_mean": [1.0], "distance_std": [0.0]})

#: The commands that are whole modules: importing them is what fails.
MODULES = {
    "simplepol-robustness": ["simplepol_envs.robustness"],
    "simplepol-getup": ["simplepol_envs.getup"],
    "experiments report": REPORT_MODULES,
}


def _command(name: str, monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> Callable[[], object]:
    """:return: a call that runs the command ``name`` (for a module: imports it afresh)"""
    if name in MODULES:
        return _reimport(monkeypatch, *MODULES[name])
    hopper = ["--algo", "npg", "--env", "Hopper-v5"]
    return {
        "robustness plot": lambda: plot_robustness(SUMMARY),
        "filmstrip image": lambda: filmstrip.save_filmstrip(filmstrip.Filmstrip(dt=0.1), str(tmp_path / "f.png")),
        "video writer": lambda: video_writer(str(tmp_path / "v.mp4"), 25.0),
        "zoo record_video": lambda: zoo.main(["record_video", *hopper]),
        "zoo record_training": lambda: zoo.main(["record_training", *hopper]),
    }[name]


@pytest.mark.parametrize(
    ("command", "package", "extra"),
    [
        ("simplepol-robustness", "pandas", "plots"),
        ("simplepol-getup", "pandas", "plots"),
        ("experiments report", "pandas", "plots"),
        ("experiments report", "matplotlib", "plots"),
        ("robustness plot", "matplotlib", "plots"),
        ("filmstrip image", "matplotlib", "plots"),
        ("video writer", "imageio_ffmpeg", "video"),
        ("zoo record_video", "moviepy", "video"),
        ("zoo record_training", "moviepy", "video"),
    ],
)
def test_a_missing_optional_package_names_its_extra(
    command: str, package: str, extra: str, monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    call = _command(command, monkeypatch, tmp_path)
    _hide(monkeypatch, package)
    message = rf'needs {package}, which is not installed: pip install "sb3-npg\[{extra}\]"'
    with pytest.raises(ImportError, match=message):
        call()


def test_extras_are_the_setup_cfg_ones() -> None:
    setup = configparser.ConfigParser()
    setup.read(Path(__file__).resolve().parent.parent / "setup.cfg")
    for extra, packages in EXTRAS.items():
        assert setup["options.extras_require"][extra].split() == list(packages)
    assert not set(setup["options"]["install_requires"].split()) & {"matplotlib", "pandas", "imageio", "moviepy"}
    with pytest.raises(ValueError, match="Unknown extra 'plot'"):
        missing_extra("pandas", "plot", "x")
