"""The notebooks in ``notebooks/``: how they are installed (the ``notebooks`` extra) and where they read results."""

from importlib import metadata
from pathlib import Path

import nbformat
import pytest
from runner_helpers import ROOT

NOTEBOOKS = sorted((ROOT / "notebooks").glob("*.ipynb"))


def test_the_notebooks_extra_installs_jupyter_lab() -> None:
    requires = metadata.requires("sb3-npg") or []
    assert 'jupyterlab; extra == "notebooks"' in requires
    assert 'sb3-npg[plots]; extra == "notebooks"' in requires  # pandas and matplotlib, which the notebooks import


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda path: path.stem)
def test_a_notebook_reads_its_results_folder_with_results_folder(path: Path) -> None:
    # A relative SB3_NPG_RESULTS is read against the folder Jupyter was started in, not the kernel's notebooks/
    # (sb3_npg.experiments.results.results_folder; executed end to end in tests/test_experiments.py).
    book = nbformat.read(path, as_version=4)
    setup = next(cell.source for cell in book.cells if cell.cell_type == "code")
    assert 'RESULTS = results.results_folder("../results")' in setup
    assert "os.environ" not in "".join(cell.source for cell in book.cells)
