"""
The race on the clock (the ``peers`` experiment): its grid and the callback its runs' zoo trainings get, the
training clock (:mod:`sb3_npg.experiments.clock`) on a fake clock, evaluations outside it, the stop at the budget
and the continuation from a checkpoint's clock, the ranking rule, and ``run peers`` / ``report peers`` end to end on
a tiny budget.
"""

import csv
import dataclasses
import hashlib
import json
import subprocess
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest
from runner_helpers import ROOT
from sb3_contrib import ARS
from stable_baselines3 import PPO

from sb3_npg.experiments import EXPERIMENTS, build_grid, clock, peers
from sb3_npg.experiments.__main__ import main
from sb3_npg.experiments.clock import CLOCK_COLUMNS, BudgetSpent, ClockCallback, read_clock
from sb3_npg.experiments.layout import (
    CLOCK_CHECKPOINTS_FILE,
    CLOCK_FILE,
    ENV_STEPS_FILE,
    MARKER_FILE,
    SPEC_FILE,
    read_json_object,
    write_json,
)
from sb3_npg.experiments.peers import peers_markdown, rank_key, record_env_steps, worst_and_median
from sb3_npg.experiments.resume import run_state
from sb3_npg.experiments.spec import CLOCK_CALLBACK

#: A fake evaluation takes this many seconds of the fake clock.
EVALUATION_S = 100.0


class FakeClock:
    """``time.process_time`` that advances by ``tick`` seconds at each call: the clock of a test, deterministic."""

    def __init__(self, tick: float = 0.01) -> None:
        self.now, self.tick = 0.0, tick

    def process_time(self) -> float:
        self.now += self.tick
        return self.now


@pytest.fixture
def fake_clock(monkeypatch: pytest.MonkeyPatch) -> FakeClock:
    """The clock module on a fake clock, with evaluations of two episodes that take :data:`EVALUATION_S` each."""
    fake = FakeClock()

    def evaluate(model: Any, env: Any, n_eval_episodes: int, **kwargs: Any) -> tuple[list[float], list[int]]:
        fake.now += EVALUATION_S
        return [1.0, 3.0], [10, 10]

    monkeypatch.setattr(clock, "time", fake)
    monkeypatch.setattr(clock, "evaluate_policy", evaluate)
    return fake


def _ppo() -> PPO:
    return PPO("MlpPolicy", "Hopper-v5", n_steps=32, batch_size=32, n_epochs=1, seed=0, device="cpu")


def test_the_grid_gives_every_algorithm_the_same_clock_and_sac_its_seconds_between_evaluations() -> None:
    specs = build_grid("peers", seeds=[0, 1, 2])
    assert len(specs) == 3 * 5 * 3
    assert {spec.algo for spec in specs} == {"npg", "ars", "trpo", "ppo", "sac"}
    assert {spec.env_id for spec in specs} == {"Hopper-v5", "HalfCheetah-v5", "Walker2d-v5"}
    assert {spec.config for spec in specs if spec.algo == "npg"} == {"npg_rff.yml"}
    assert {spec.clock_s for spec in specs} == {1200.0}
    assert {(spec.eval_steps, spec.eval_s) for spec in specs if spec.algo == "sac"} == {(None, 120.0)}
    assert {(spec.eval_steps, spec.eval_s) for spec in specs if spec.algo != "sac"} == {(25_000, None)}
    assert {spec.evaluations for spec in specs} == {("clock",)}
    assert {spec.clock_s for spec in build_grid("peers", seeds=1, clock_s=5)} == {5}
    with pytest.raises(ValueError, match="table1 trains for steps: a budget of clock seconds applies to a clocked"):
        build_grid("table1", clock_s=5)


def test_a_clocked_runs_training_gets_the_clock_callback_as_the_zoo_reads_it(tmp_path: Path) -> None:
    import rl_zoo3.utils

    (spec,) = build_grid("peers", seeds=1, only=["ppo__Hopper-v5__seed0"], clock_s=30)
    command = spec.command(tmp_path, save_freq=50_000)
    (item,) = [value for value in command if value.startswith("callback:")]
    callbacks = rl_zoo3.utils.get_callback_list(
        {"callback": eval(item.removeprefix("callback:"), dict(vars(rl_zoo3.utils)))}
    )
    (callback,) = callbacks
    assert f"{type(callback).__module__}.{type(callback).__name__}" == CLOCK_CALLBACK
    assert (callback.env_id, callback.budget_s, callback.eval_steps, callback.eval_s) == ("Hopper-v5", 30, 25_000, None)
    assert (callback.run_dir, callback.save_freq, callback.eval_seed) == (spec.folder(tmp_path), 50_000, 10_000)
    # A clocked run's evaluation episodes are part of its training: another count is another run.
    assert dataclasses.replace(spec, eval_episodes=3).training() != spec.training()


def test_the_clock_leaves_its_evaluations_out_and_stops_at_the_budget(fake_clock: FakeClock, tmp_path: Path) -> None:
    model = _ppo()
    callback = ClockCallback(env_id="Hopper-v5", eval_steps=64, budget_s=3.0, n_eval_episodes=2, run_dir=tmp_path)
    model.learn(100_000, callback=callback)
    with open(tmp_path / CLOCK_FILE) as file:
        assert tuple(next(csv.reader(file))) == CLOCK_COLUMNS
    rows = read_clock(tmp_path / CLOCK_FILE)
    train_s = [row["train_s"] for row in rows]
    # The clock stopped at the first step past the budget, with a last evaluation there, and stopped the training.
    assert all(seconds < 3.0 for seconds in train_s[:-1]) and 3.0 <= train_s[-1] < 3.0 + 0.1
    assert model.num_timesteps == rows[-1]["steps"]
    assert [row["steps"] for row in rows[:-1]] == [64 * (index + 1) for index in range(len(rows) - 1)]
    # Every evaluation took 100 s of the fake clock, none of them on the training clock.
    assert [row["eval_s"] for row in rows] == pytest.approx([EVALUATION_S * (i + 1) for i in range(len(rows))], abs=1)
    assert np.all(np.diff(train_s) > 0) and np.all(np.diff([row["episodes"] for row in rows]) >= 0)
    assert {row["return_mean"] for row in rows} == {2.0}
    assert rows[-1]["steps_per_s"] == pytest.approx(rows[-1]["steps"] / train_s[-1])


def test_an_algorithm_that_ignores_the_stop_is_interrupted_at_its_next_step(
    fake_clock: FakeClock, tmp_path: Path
) -> None:
    """sb3-contrib ARS goes on after ``on_step`` returns False: a ``KeyboardInterrupt``, after which the zoo saves."""
    model = ARS("LinearPolicy", "Hopper-v5", n_delta=2, n_top=1, seed=0, device="cpu")
    callback = ClockCallback(env_id="Hopper-v5", eval_steps=64, budget_s=1.0, run_dir=tmp_path)
    with pytest.raises(BudgetSpent, match="the training went on after the clock stopped it at 1 s"):
        model.learn(100_000, callback=callback)
    rows = read_clock(tmp_path / CLOCK_FILE)
    assert rows[-1]["train_s"] >= 1.0 and model.num_timesteps == rows[-1]["steps"] + 1


def test_a_continued_training_goes_on_from_the_clock_of_its_checkpoint(fake_clock: FakeClock, tmp_path: Path) -> None:
    # The first part: checkpoints every 64 steps (the clock kept at each), stopped at 192 steps by its step budget.
    model = _ppo()
    first = ClockCallback(env_id="Hopper-v5", eval_steps=96, budget_s=1000.0, run_dir=tmp_path, save_freq=64)
    model.learn(192, callback=first)
    ticks = read_json_object(tmp_path / CLOCK_CHECKPOINTS_FILE)
    assert sorted(ticks, key=int) == ["64", "128", "192"]
    assert [row["steps"] for row in read_clock(tmp_path / CLOCK_FILE)] == [96, 192]
    # Continued from the checkpoint at 128 (as the zoo's -i loads it): the row at 192 and the tick at 192 belong to
    # a training thrown away; the clock, the episodes and the evaluation seconds go on from 128's.
    model.num_timesteps = 128
    second = ClockCallback(env_id="Hopper-v5", eval_steps=96, budget_s=1000.0, run_dir=tmp_path, save_freq=64)
    model.learn(160, callback=second, reset_num_timesteps=False)
    rows = read_clock(tmp_path / CLOCK_FILE)
    assert [row["steps"] for row in rows] == [96, 192, 288]
    kept = ticks["128"]
    assert rows[1]["train_s"] > kept["train_s"] and rows[1]["episodes"] >= kept["episodes"]
    assert rows[1]["eval_s"] == pytest.approx(kept["eval_s"] + EVALUATION_S, abs=1)
    assert sorted(read_json_object(tmp_path / CLOCK_CHECKPOINTS_FILE), key=int) == ["64", "128", "192", "256"]
    assert np.all(np.diff([row["eval_s"] for row in rows]) > 0)


def _figures(seconds: float | None, best: float) -> dict[str, Any]:
    return {"seconds_to_threshold": seconds, "best_return": best}


def test_a_run_short_of_the_threshold_ranks_behind_every_run_that_reached_it_then_by_its_best_return() -> None:
    runs = {0: _figures(100, 3200), 1: _figures(None, 3100), 2: _figures(50, 3150), 3: _figures(None, 2000)}
    assert sorted(runs, key=lambda seed: rank_key(runs[seed])) == [2, 0, 1, 3]
    (worst, _), (median, _) = worst_and_median(runs)
    assert (worst, median) == (3, 1)  # of four: the later of the two middle runs
    (worst, _), (median, _) = worst_and_median({seed: runs[seed] for seed in (0, 1, 2)})
    assert (worst, median) == (1, 0)
    (worst, _), (median, _) = worst_and_median({4: _figures(None, 10)})
    assert worst == median == 4  # one seed: its worst and its median


def test_the_table_says_not_within_the_budget_with_the_best_return() -> None:
    row = {"env": "Hopper-v5", "variant": "sac", "seeds": 1, "reached": 0, "budget_s": 1200.0}
    for name in ("worst", "median"):
        row |= {f"{name}_seed": 0, f"{name}_s": np.nan, f"{name}_steps": np.nan, f"{name}_episodes": np.nan}
        row |= {f"{name}_best": 2894.4}
    row |= {"steps_per_s": 50.0, "env_steps_per_s": 10_000.0, "share": 0.005, "beyond_us": 19_900.0}
    text = peers_markdown(pd.DataFrame([row]))
    assert "| Hopper-v5 | sac | 0/1 | seed 0: not within 20 min (best 2894) |" in text
    assert "| n/a / n/a | n/a / n/a | 50 | 10000 | 0.005 | 19900 |" in text


def test_each_start_adds_its_env_step_measurement_and_the_figure_is_their_median(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = tmp_path / "peers" / ENV_STEPS_FILE
    path.parent.mkdir()
    # As a file written before the measurements were kept: one measurement of the task, none of the list.
    write_json(path, {"Hopper-v5": {"steps_per_s": 9000.0, "host": "old", "measured": "2026-01-01T00:00:00+00:00"}})
    speeds = iter([5000.0, 8000.0])
    monkeypatch.setattr(peers, "measure_env_steps", lambda env_id, steps: next(speeds))
    specs = [spec for spec in build_grid("peers", seeds=(0,)) if spec.env_id == "Hopper-v5"][:2]
    record_env_steps(specs, tmp_path)  # two runs of one task: one measurement
    record_env_steps(specs, tmp_path)  # a resumed race measures again
    hopper = read_json_object(path)["Hopper-v5"]
    assert [entry["steps_per_s"] for entry in hopper["measurements"]] == [9000.0, 5000.0, 8000.0]
    assert hopper["measurements"][0]["host"] == "old"  # nothing measured before is lost
    assert hopper["steps_per_s"] == 8000.0  # the median of the three


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.mark.slow
def test_run_peers_races_on_a_tiny_clock_reports_and_skips_finished_runs(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setitem(EXPERIMENTS, "peers", dataclasses.replace(EXPERIMENTS["peers"], eval_steps=1000))
    monkeypatch.setattr(peers, "ENV_STEP_LOOP", 2000)  # the env.step loop, short
    runs = ("npg_rff__Hopper-v5__seed0", "ppo__Hopper-v5__seed0")
    args = ["peers", "--seeds", "0", "--budget-s", "3", "--eval-episodes", "2", "--only", *runs, "--out", str(tmp_path)]
    assert main(["run", *args, "--parallel-runs", "2"]) == 0
    speeds = read_json_object(tmp_path / "peers" / ENV_STEPS_FILE)
    assert list(speeds) == ["Hopper-v5"] and speeds["Hopper-v5"]["steps_per_s"] > 0
    for run in runs:
        folder = tmp_path / "peers" / run
        with open(folder / CLOCK_FILE) as file:
            assert tuple(next(csv.reader(file))) == CLOCK_COLUMNS
        rows = read_clock(folder / CLOCK_FILE)
        assert all(row["train_s"] < 3 for row in rows[:-1]) and rows[-1]["train_s"] >= 3, run
        assert np.all(np.diff([row["eval_s"] for row in rows]) > 0), run  # the evaluations' seconds, apart
        assert all(row["steps"] % 1000 == 0 for row in rows[:-1]), run

    # A finished run is skipped: nothing trains again.
    digests = {run: _digest(tmp_path / "peers" / run / CLOCK_FILE) for run in runs}
    capsys.readouterr()
    assert main(["run", *args]) == 0
    assert "peers: 2 runs, 2 done, 0 to run" in capsys.readouterr().out
    assert {run: _digest(tmp_path / "peers" / run / CLOCK_FILE) for run in runs} == digests

    assert main(["report", "peers", "--out", str(tmp_path)]) == 0
    table = pd.read_csv(tmp_path / "report" / "peers.csv")
    assert list(zip(table["env"], table["variant"], strict=True)) == [("Hopper-v5", "npg_rff"), ("Hopper-v5", "ppo")]
    assert (table["seeds"] == 1).all()  # the CSV keeps the env.step speed to its written precision
    assert list(table["env_steps_per_s"]) == pytest.approx([speeds["Hopper-v5"]["steps_per_s"]] * 2, rel=1e-6)
    assert table["share"].tolist() == pytest.approx((table["steps_per_s"] / table["env_steps_per_s"]).tolist())
    beyond = 1e6 * (1 / table["steps_per_s"] - 1 / table["env_steps_per_s"])
    assert table["beyond_us"].tolist() == pytest.approx(beyond.tolist())
    markdown = (tmp_path / "report" / "peers.md").read_text()
    assert "| Hopper-v5 | npg_rff | " in markdown and "| Hopper-v5 | ppo | " in markdown
    assert "training clock per run: 3 s" in markdown
    assert (tmp_path / "report" / "peers_clock.png").is_file()


@pytest.mark.slow
def test_an_interrupted_run_continues_from_its_checkpoint_on_the_clock_it_had_there(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setitem(EXPERIMENTS, "peers", dataclasses.replace(EXPERIMENTS["peers"], eval_steps=1500))
    monkeypatch.setattr(peers, "ENV_STEP_LOOP", 2000)  # the env.step loop, short
    run = "npg_rff__Hopper-v5__seed0"
    (spec,) = build_grid("peers", seeds=[0], only=[run], clock_s=4, extra_params={"n_steps": "1000"}, eval_episodes=2)
    run_dir = spec.folder(tmp_path)
    # The first part, stopped explicitly: the runner's command for this run with a 3000-step cap and a long clock
    # exits after checkpoints at 1000, 2000 and 3000 steps, leaving the run unfinished.
    run_dir.mkdir(parents=True)
    write_json(run_dir / SPEC_FILE, spec.to_dict())
    command = dataclasses.replace(spec, n_timesteps=3000, clock_s=1000.0).command(tmp_path, save_freq=1000)
    trained = subprocess.run(command, capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert trained.returncode == 0, trained.stdout + trained.stderr
    assert run_state(spec, tmp_path) == "incomplete"
    ticks = read_json_object(run_dir / CLOCK_CHECKPOINTS_FILE)
    assert sorted(ticks, key=int) == ["1000", "2000", "3000"]
    first = read_clock(run_dir / CLOCK_FILE)
    assert [row["steps"] for row in first] == [1500, 3000]

    args = [
        "peers",
        "--seeds",
        "0",
        "--budget-s",
        "4",
        "--eval-episodes",
        "2",
        "--only",
        run,
        "-params",
        "n_steps:1000",
    ]
    assert main(["run", *args, "--save-freq", "1000", "--out", str(tmp_path)]) == 0
    assert json.loads((run_dir / MARKER_FILE).read_text())["continued_from"] == [3000]
    assert "-i " in (run_dir / "train.from3000.log").read_text()
    rows = read_clock(run_dir / CLOCK_FILE)
    assert rows[:2] == first and rows[2]["steps"] > 3000
    # The clock, the episodes and the evaluations' seconds go on from those of the checkpoint at 3000.
    assert all(row["train_s"] > ticks["3000"]["train_s"] for row in rows[2:])
    assert all(row["episodes"] >= ticks["3000"]["episodes"] for row in rows[2:])
    assert np.all(np.diff([row["eval_s"] for row in rows]) > 0)
    assert rows[-1]["train_s"] >= 4 and all(row["train_s"] < 4 for row in rows[2:-1])
