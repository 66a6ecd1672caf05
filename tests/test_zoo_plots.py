"""Tests of sb3_npg.zoo_plots through ``sb3_npg.zoo``: plot_train, all_plots and plot_from_file on hand-made run
folders, headless."""

from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import numpy as np
import pytest
from matplotlib import pyplot as plt

from sb3_npg import zoo


def _monitor_folder(folder: Path, episodes: int) -> None:
    folder.mkdir(parents=True)
    rows = "".join(f"{float(index)},1000,{float(index)}\n" for index in range(episodes))
    (folder / "0.monitor.csv").write_text('#{"t_start": 0.0, "env_id": "Hopper-v5"}\nr,l,t\n' + rows)


def test_plot_train_names_the_runs_it_does_not_draw(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    logs = tmp_path / "logs"
    _monitor_folder(logs / "npg" / "Hopper-v5_1", 150)
    _monitor_folder(logs / "npg" / "Hopper-v5_2", 40)
    (logs / "npg" / "Hopper-v5_3").mkdir()
    plt.close("all")
    zoo.main(["plot_train", "-a", "npg", "-e", "Hopper-v5", "-f", str(logs)])
    err = capsys.readouterr().err
    assert f"{logs / 'npg' / 'Hopper-v5_1'}" not in err  # drawn
    assert (
        f"sb3-npg zoo plot_train: {logs / 'npg' / 'Hopper-v5_2'}: 40 finished episodes, fewer than the rolling "
        "window of 100 (-w/--episode-window): not drawn; -w 40 draws it"
    ) in err
    assert f"sb3-npg zoo plot_train: {logs / 'npg' / 'Hopper-v5_3'} has no Monitor files (*.monitor.csv)" in err
    (axes,) = plt.gcf().axes
    assert len(axes.lines) == 1
    plt.close("all")
    with pytest.raises(SystemExit) as excinfo:
        zoo.main(["plot_train", "-a", "trpo", "-e", "Hopper-v5", "-f", str(logs)])
    assert excinfo.value.code == 2 and f"no folder {logs / 'trpo'}" in capsys.readouterr().err


def test_all_plots_says_that_it_needs_evaluations(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    logs = tmp_path / "logs"
    _monitor_folder(logs / "npg" / "Hopper-v5_1", 10)  # trained with --eval-freq -1: no evaluations.npz
    with pytest.raises(SystemExit) as excinfo:
        zoo.main(["all_plots", "-a", "npg", "-e", "Hopper-v5", "-f", str(logs), "--no-display"])
    assert excinfo.value.code == 2
    assert (
        f"sb3-npg zoo all_plots: error: no evaluations.npz in any run folder of Hopper-v5 (npg) in {logs}: all_plots "
        "draws the evaluations made during training, which the zoo writes only with --eval-freq N > 0 (every N "
        "steps; --eval-freq -1 turns them off). Train with --eval-freq, or draw the training episodes (Monitor "
        "files) with `sb3-npg zoo plot_train`"
    ) in capsys.readouterr().err


def _evaluated_folder(folder: Path) -> None:
    """A run folder with the evaluations ``all_plots`` reads: two evaluations of two episodes."""
    folder.mkdir(parents=True)
    results = [[10.0, 12.0], [20.0, 22.0]]
    np.savez(folder / "evaluations.npz", timesteps=[1000, 2000], results=results, ep_lengths=[[1000] * 2] * 2)


def test_plot_train_writes_its_figure_headless(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    logs = tmp_path / "logs"
    _monitor_folder(logs / "npg" / "Hopper-v5_1", 5)
    plt.close("all")
    zoo.main(["plot_train", "-a", "npg", "-e", "Hopper-v5", "-f", str(logs), "-w", "1"])
    assert (logs / "npg" / "plot_train.png").read_bytes().startswith(b"\x89PNG")
    assert f"sb3-npg zoo plot_train: wrote {logs / 'npg' / 'plot_train.png'}" in capsys.readouterr().err
    output = tmp_path / "figures" / "train.png"
    zoo.main(["plot_train", "-a", "npg", "-e", "Hopper-v5", "-f", str(logs), "-w", "1", "-o", str(output)])
    assert output.read_bytes().startswith(b"\x89PNG")
    plt.close("all")


def test_all_plots_then_plot_from_file_write_the_format_the_file_name_asks_for(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    logs = tmp_path / "logs"
    for run in (1, 2):
        _evaluated_folder(logs / "npg" / f"Hopper-v5_{run}")
    results, plot = tmp_path / "results", tmp_path / "plot.png"
    plt.close("all")
    zoo.main(["all_plots", "-a", "npg", "-e", "Hopper-v5", "-f", str(logs), "-o", str(results)])
    assert results.with_suffix(".pkl").is_file() and results.with_suffix(".png").is_file()  # headless: saved
    zoo.main(["plot_from_file", "-i", str(results.with_suffix(".pkl")), "-o", str(plot)])
    assert plot.read_bytes().startswith(b"\x89PNG")  # not an SVG named plot.png
    plt.close("all")


def test_plot_from_file_of_single_runs_is_a_clear_usage_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    logs = tmp_path / "logs"
    _evaluated_folder(logs / "npg" / "Hopper-v5_1")
    results = tmp_path / "results"
    zoo.main(["all_plots", "-a", "npg", "-e", "Hopper-v5", "-f", str(logs), "--no-display", "-o", str(results)])
    with pytest.raises(SystemExit) as excinfo:
        zoo.main(["plot_from_file", "-i", f"{results}.pkl", "-o", str(tmp_path / "plot.png")])
    assert excinfo.value.code == 2
    assert "has one final score per env, not one per run" in capsys.readouterr().err
    plt.close("all")
