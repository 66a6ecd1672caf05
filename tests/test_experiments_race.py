"""
Tests of sb3_npg.experiments.race: the tasks it applies to, its figures and table (worst seed first), and the race on
tiny NPG and TRPO Hopper runs with checkpoints: a row per checkpoint, each evaluated with its own VecNormalize
statistics, runs without checkpoints and runs finished before the race.
"""

import dataclasses
import io
import json
import math
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from runner_helpers import RACE_ARGS, RACE_RUNS, file_digests, saved_spec

from sb3_npg.experiments import build_grid, paper, results
from sb3_npg.experiments.__main__ import main
from sb3_npg.experiments.context import EVAL_SEED, frozen_env
from sb3_npg.experiments.evaluations import EVALUATIONS
from sb3_npg.experiments.evaluator import evaluate_run
from sb3_npg.experiments.layout import MARKER_FILE, SPEC_FILE, monitor_episodes, write_json
from sb3_npg.experiments.race import NoCheckpoints, plot_race, race_figures, race_markdown, race_table
from sb3_npg.experiments.report import write_report
from sb3_npg.experiments.resume import pending_evaluations, run_damage, run_state

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def test_the_race_applies_to_the_six_stock_tasks_and_table1_and_table2_name_it() -> None:
    applies = EVALUATIONS["race"].applies
    assert [env for env in paper.THRESHOLDS if applies(env)] == list(paper.THRESHOLDS)
    assert not any(applies(env) for env in ("SimpleHopperDiverse-v0", "SimpleWalkerDiverse-v0", "Pendulum-v1"))
    for name in ("table1", "table2"):
        assert {spec.evaluations for spec in build_grid(name, seeds=1)} == {("returns", "race")}
    assert all("race" not in spec.evaluations for spec in build_grid("capacity", seeds=1))


def test_run_help_says_the_race_has_a_point_per_checkpoint(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        main(["run", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "one point per checkpoint and one for the final model, so --save-freq 50000 gives a point every 50k" in text


def test_race_figures_reach_the_threshold_at_the_first_row_that_does() -> None:
    curve = pd.DataFrame(
        {
            "steps": [1000, 2000, 3000, 4000, 4000],
            "episodes": [10.0, 18.0, 25.0, 30.0, 30.0],
            "return_mean": [100.0, 300.0, 250.0, 400.0, 380.0],
        }
    )
    figures = race_figures(curve, 300.0)
    assert figures == {
        "steps_to_threshold": 2000,
        "episodes_to_threshold": 18,
        "best_return": 400.0,
        "final_return": 380.0,
        "worst_after": pytest.approx(250 / 300),
        "checkpoints": 5,
    }
    assert race_figures(curve, 100.0)["steps_to_threshold"] == 1000
    assert race_figures(curve, 100.0)["worst_after"] == pytest.approx(2.5)
    above = race_figures(curve, 400.5)
    assert above["steps_to_threshold"] is None and above["episodes_to_threshold"] is None
    assert above["worst_after"] is None and above["best_return"] == 400.0
    assert race_figures(curve.iloc[:4], 400.0)["worst_after"] is None  # reached at the last row: nothing later
    unmonitored = race_figures(curve.assign(episodes=math.nan), 300.0)
    assert unmonitored["steps_to_threshold"] == 2000 and unmonitored["episodes_to_threshold"] is None


def _write_race(folder: Path, returns: list[float]) -> None:
    folder.mkdir(parents=True)
    curve = {"steps": [1000, 2000, 3000, 3000], "episodes": [10.0, 20.0, 30.0, 30.0], "return_mean": returns}
    pd.DataFrame(curve | {"return_std": 1.0, "model": "model.zip"}).to_csv(folder / "race.csv", index=False)


def test_the_race_table_names_the_worst_seed_first_and_the_seeds_reaching_of_the_seeds_run(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setitem(paper.THRESHOLDS, "Hopper-v5", 300.0)
    curves = {
        ("linear", 0): [100.0, 300.0, 350.0, 400.0],  # reached at 2000
        ("linear", 1): [100.0, 200.0, 320.0, 280.0],  # at 3000, then 93% of it
        ("linear", 2): [50.0, 150.0, 250.0, 290.0],  # never: the worst seed
        ("rff", 0): [310.0, 320.0, 330.0, 340.0],
        ("rff", 1): [100.0, 305.0, 310.0, 320.0],
        ("rff", 2): [150.0, 200.0, 300.0, 300.0],  # the slowest: the worst seed
    }
    runs = []
    for spec in build_grid("table1", seeds=3, only=["linear__Hopper-v5__*", "rff__Hopper-v5__*"]):
        _write_race(tmp_path / spec.run_id, curves[spec.variant, spec.seed])
        runs.append(results.Run(spec, tmp_path / spec.run_id, {}))
    old = dataclasses.replace(runs[0].spec, seed=7, evaluations=("returns",))  # trained before the race: no file
    runs.append(results.Run(old, tmp_path / "old", {}))
    rows, summary = race_table(runs)
    assert len(rows) == 6 * 4 and list(rows.columns[:3]) == ["env", "variant", "seed"]
    assert (rows["threshold"] == 300.0).all() and set(rows["seed"]) == {0, 1, 2}
    linear, rff = (row._asdict() for row in summary.itertuples(index=False))
    assert linear | {"worst_steps": 0} == {
        "env": "Hopper-v5",
        "variant": "linear",
        "threshold": 300.0,
        "seeds": 3,
        "reached": 2,
        "worst_seed": 2,
        "worst_steps": 0,
        "worst_final": 290.0,
        "steps": 2500.0,
        "episodes": 25.0,
        "best_worst": 290.0,
        "best_median": 320.0,
        "worst_after": pytest.approx(280 / 300),
    }
    assert math.isnan(linear["worst_steps"])
    assert (rff["reached"], rff["worst_seed"], rff["worst_steps"], rff["steps"]) == (3, 2, 3000, 2000.0)
    assert rff["worst_after"] == pytest.approx(1.0)
    markdown = race_markdown(summary)
    assert (
        "| Hopper-v5 | linear | 300 | 2/3 | seed 2: not reached (final 290) | 2500 | 25 | 290 / 320 | 93% |" in markdown
    )
    assert "| Hopper-v5 | rff | 300 | 3/3 | seed 2: 3000 | 2000 | 20 | 300 / 320 | 100% |" in markdown
    figure = plot_race(rows, summary)
    (axis,) = [axis for axis in figure.axes if axis.get_visible()]
    assert axis.get_title() == "Hopper-v5" and len(axis.get_lines()) == 6 + 1  # a line per seed, the threshold
    png = io.BytesIO()
    figure.savefig(png, format="png")
    assert png.getvalue()[:8] == PNG_SIGNATURE


@pytest.fixture(scope="module")
def race_out(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The race's NPG linear and TRPO Hopper runs (see ``RACE_ARGS``), a checkpoint after each iteration."""
    out = tmp_path_factory.mktemp("race")
    assert main(["run", *RACE_ARGS, "--save-freq", "1024", "--parallel-runs", "2", "--out", str(out)]) == 0
    return out


@pytest.mark.slow
def test_the_race_has_a_row_per_checkpoint_and_one_for_the_final_model_in_step_order(race_out: Path) -> None:
    for run_id, checkpoints in ((RACE_RUNS[0], [1024, 2048, 3072]), (RACE_RUNS[1], [2048, 4096])):
        run_dir = race_out / "table1" / run_id
        spec = saved_spec(run_dir)
        curve = pd.read_csv(run_dir / "race.csv")
        zoo = f"{spec.algo}/Hopper-v5_1"
        assert curve["steps"].tolist() == [*checkpoints, checkpoints[-1]]
        assert curve["model"].tolist() == [f"{zoo}/rl_model_{n}_steps.zip" for n in checkpoints] + [
            f"{zoo}/Hopper-v5.zip"
        ]
        evaluation = json.loads((run_dir / "evaluation.json").read_text())
        assert evaluation["num_timesteps"] == checkpoints[-1] and evaluation["evaluated"] == ["returns", "race"]
        # The final model on the starts of the returns' mean-action episodes, with the same statistics: its return.
        assert curve["return_mean"].iloc[-1] == pytest.approx(evaluation["mean"]["return_mean"])
        counted = monitor_episodes(run_dir, spec, curve["steps"].to_numpy())
        assert curve["episodes"].tolist() == counted.tolist() and curve["episodes"].is_monotonic_increasing
        assert evaluation["race"] == {"threshold": 3120.0, **race_figures(curve, 3120.0)}
        assert evaluation["race"]["steps_to_threshold"] is None and evaluation["race"]["checkpoints"] == len(curve)
        marker = json.loads((run_dir / MARKER_FILE).read_text())
        assert marker["steps_to_threshold"] is None
        assert marker["best_return"] == pytest.approx(curve["return_mean"].max())
    # NPG's episodes, by hand: the Monitor rows whose cumulative length is within the checkpoint's steps.
    run_dir = race_out / "table1" / RACE_RUNS[0]
    ends = pd.read_csv(run_dir / "npg" / "Hopper-v5_1" / "0.monitor.csv", skiprows=1)["l"].cumsum()
    curve = pd.read_csv(run_dir / "race.csv")
    assert curve["episodes"].tolist() == [float((ends <= steps).sum()) for steps in curve["steps"]]


@pytest.mark.slow
def test_each_checkpoint_is_evaluated_with_its_own_vecnormalize_statistics(race_out: Path) -> None:
    from stable_baselines3.common.evaluation import evaluate_policy

    from sb3_npg import NPG

    run_dir = race_out / "table1" / RACE_RUNS[0]
    zoo = run_dir / "npg" / "Hopper-v5_1"
    curve = pd.read_csv(run_dir / "race.csv")

    def by_hand(steps: int, statistics: int) -> float:
        model = NPG.load(zoo / f"rl_model_{steps}_steps.zip", device="cpu")
        env = frozen_env("Hopper-v5", zoo / f"rl_model_vecnormalize_{statistics}_steps.pkl")
        env.seed(EVAL_SEED + 0)
        returns, _ = evaluate_policy(model, env, n_eval_episodes=2, deterministic=True, return_episode_rewards=True)
        return float(np.mean(returns))

    second, third = (frozen_env("Hopper-v5", zoo / f"rl_model_vecnormalize_{n}_steps.pkl") for n in (2048, 3072))
    assert not second.training and not second.norm_reward
    assert not np.allclose(second.obs_rms.mean, third.obs_rms.mean)  # the statistics moved between them
    for index, steps in enumerate((1024, 2048, 3072)):
        assert curve["return_mean"].iloc[index] == pytest.approx(by_hand(steps, steps), rel=1e-9)
    # The second checkpoint with the third's statistics acts otherwise: another number. (Not the first checkpoint:
    # written before the first update, its linear policy's mean action is 0 whatever it observes.)
    assert by_hand(2048, 3072) != pytest.approx(curve["return_mean"].iloc[1], rel=1e-6)


@pytest.mark.slow
def test_the_race_reaches_a_threshold_at_the_first_checkpoint_at_or_above_it_and_reports_it(
    race_out: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    out = tmp_path / "results"
    shutil.copytree(race_out / "table1", out / "table1")
    run_dir = out / "table1" / RACE_RUNS[0]
    curve = pd.read_csv(run_dir / "race.csv")
    returns = curve["return_mean"].tolist()
    best = max(returns)
    first = returns.index(best)
    monkeypatch.setitem(paper.THRESHOLDS, "Hopper-v5", best)
    race = evaluate_run(run_dir, ["race"])["race"]
    pd.testing.assert_frame_equal(pd.read_csv(run_dir / "race.csv"), curve)  # evaluated again: the same numbers
    assert race["threshold"] == best and race["best_return"] == best
    assert race["steps_to_threshold"] == curve["steps"].iloc[first]
    assert race["episodes_to_threshold"] == curve["episodes"].iloc[first]
    later = returns[first + 1 :]
    assert race["worst_after"] == (pytest.approx(min(later) / best) if later else None)

    # Every run reaches the lowest return of all at its first checkpoint; none reaches one above the highest.
    trpo = pd.read_csv(out / "table1" / RACE_RUNS[1] / "race.csv")
    everything = [*returns, *trpo["return_mean"]]
    monkeypatch.setitem(paper.THRESHOLDS, "Hopper-v5", min(everything))
    markdown = write_report("table1", out)["markdown"].read_text()
    assert (
        "## Race to the threshold" in markdown
        and "![mean-action return at each checkpoint](table1_race.png)" in markdown
    )
    assert f"| Hopper-v5 | linear | {min(everything):.0f} | 1/1 | seed 0: 1024 | 1024 |" in markdown
    assert f"| Hopper-v5 | trpo | {min(everything):.0f} | 1/1 | seed 0: 2048 | 2048 |" in markdown
    monkeypatch.setitem(paper.THRESHOLDS, "Hopper-v5", max(everything) + 1)
    written = write_report("table1", out)
    markdown = written["markdown"].read_text()
    for variant, final in (("linear", returns[-1]), ("trpo", trpo["return_mean"].iloc[-1])):
        assert f"| {variant} | {max(everything) + 1:.0f} | 0/1 | seed 0: not reached (final {final:.0f}) | n/a |" in (
            markdown
        )
    summary = pd.read_csv(written["race_csv"])
    assert summary["reached"].tolist() == [0, 0] and summary["seeds"].tolist() == [1, 1]
    assert len(pd.read_csv(out / "report" / "table1_race_episodes.csv")) == len(curve) + len(trpo)
    assert written["race_png"].read_bytes()[:8] == PNG_SIGNATURE


@pytest.mark.slow
def test_a_run_without_checkpoints_races_its_final_model_alone(race_out: Path, tmp_path: Path) -> None:
    run_dir = tmp_path / RACE_RUNS[0]
    shutil.copytree(race_out / "table1" / RACE_RUNS[0], run_dir)
    for path in (run_dir / "npg" / "Hopper-v5_1").glob("rl_model_*"):
        path.unlink()
    with pytest.warns(NoCheckpoints, match="has no checkpoints"):
        evaluation = evaluate_run(run_dir, ["race"])
    curve = pd.read_csv(run_dir / "race.csv")
    assert curve["steps"].tolist() == [3072] and evaluation["race"]["checkpoints"] == 1
    assert curve["return_mean"].iloc[0] == pytest.approx(evaluation["mean"]["return_mean"])


def _as_before_the_race(run_dir: Path) -> None:
    """Make a finished run look trained before table1 named the race: no race.csv, no race in its files."""
    marker = json.loads((run_dir / MARKER_FILE).read_text())
    del marker["steps_to_threshold"], marker["best_return"]
    marker["spec"]["evaluations"] = ["returns"]
    write_json(run_dir / MARKER_FILE, marker)
    write_json(run_dir / SPEC_FILE, marker["spec"])
    evaluation = json.loads((run_dir / "evaluation.json").read_text())
    del evaluation["race"], evaluation["evaluated"]  # as written before evaluation.json listed its evaluations
    write_json(run_dir / "evaluation.json", evaluation)
    (run_dir / "race.csv").unlink()


@pytest.mark.slow
def test_a_run_finished_before_the_race_gets_the_race_alone(race_out: Path, tmp_path: Path) -> None:
    out = tmp_path / "results"
    shutil.copytree(race_out / "table1", out / "table1")
    run_dir = out / "table1" / RACE_RUNS[0]
    expected = pd.read_csv(run_dir / "race.csv")
    _as_before_the_race(run_dir)
    args = [*RACE_ARGS[: RACE_ARGS.index("--only")], "--out", str(out), "--only"]
    (spec,) = build_grid("table1", seeds=1, steps=3072, only=RACE_RUNS[:1], extra_params={"n_steps": "1024"})
    spec = dataclasses.replace(spec, eval_episodes=2)
    assert run_state(spec, out) == "unevaluated" and pending_evaluations(spec, run_dir) == ("race",)
    trained, events = file_digests(run_dir / "npg"), file_digests(run_dir / "tb")
    before = json.loads((run_dir / "evaluation.json").read_text())
    assert main(["run", *args, RACE_RUNS[0]]) == 0
    assert run_state(spec, out) == "done"
    assert (run_dir / "evaluate.log").read_text().splitlines()[0].endswith(f"{run_dir} --evaluations race")
    pd.testing.assert_frame_equal(pd.read_csv(run_dir / "race.csv"), expected)
    evaluation = json.loads((run_dir / "evaluation.json").read_text())
    assert evaluation["stoc"] == before["stoc"] and evaluation["evaluated"] == ["returns", "race"]
    # Neither the model nor the returns' TensorBoard scalars were made again.
    assert file_digests(run_dir / "npg") == trained and file_digests(run_dir / "tb") == events
    assert json.loads((run_dir / MARKER_FILE).read_text())["steps_to_threshold"] is None

    # Its race.csv lost: evaluated again, not damaged; the report leaves it out until then.
    (run_dir / "race.csv").unlink()
    assert run_damage(run_dir) is None and run_state(spec, out) == "unevaluated"
    with pytest.warns(results.LeftOut, match=r"lacks files of its evaluations \(race\): it is left out"):
        assert [run.spec.run_id for run in results.load_runs(out, "table1")] == [RACE_RUNS[1]]
    assert main(["run", *args, RACE_RUNS[0]]) == 0
    assert run_state(spec, out) == "done" and file_digests(run_dir / "npg") == trained

    # The evaluate command adds the race to an old run; the runner then only records it in the marker.
    other = out / "table1" / RACE_RUNS[1]
    _as_before_the_race(other)
    assert main(["evaluate", str(other), "--evaluations", "getup"]) == 2  # not for Hopper-v5
    assert main(["evaluate", str(other), "--evaluations", "race"]) == 0
    assert saved_spec(other).evaluations == ("returns", "race") and (other / "race.csv").is_file()
    (trpo,) = build_grid("table1", seeds=1, steps=3072, only=RACE_RUNS[1:], extra_params={"n_steps": "1024"})
    trpo = dataclasses.replace(trpo, eval_episodes=2)
    assert run_state(trpo, out) == "unevaluated" and pending_evaluations(trpo, other) == ()
    log = (other / "evaluate.log").read_text()
    assert main(["run", *args, RACE_RUNS[1]]) == 0
    assert (other / "evaluate.log").read_text() == log  # nothing evaluated again
    marker = json.loads((other / MARKER_FILE).read_text())
    assert marker["spec"]["evaluations"] == ["returns", "race"] and "best_return" in marker
    assert run_state(trpo, out) == "done"


@pytest.mark.slow
def test_a_run_trained_with_env_kwargs_is_evaluated_and_raced_on_the_env_they_make(tmp_path: Path) -> None:
    from sb3_npg import NPG

    # Hopper-v5 with its x position observed: 12 observations instead of 11, so the default env would not fit.
    kwargs = "env_kwargs:dict(exclude_current_positions_from_observation=False)"
    args = ["table1", "--seeds", "0", "--steps", "2048", "-params", "n_steps:1024", kwargs, "--eval-episodes", "2"]
    assert main(["run", *args, "--save-freq", "1024", "--only", RACE_RUNS[0], "--out", str(tmp_path)]) == 0
    run_dir = tmp_path / "table1" / RACE_RUNS[0]
    model = NPG.load(run_dir / "npg" / "Hopper-v5_1" / "Hopper-v5.zip", device="cpu")
    assert model.observation_space.shape == (12,)
    curve = pd.read_csv(run_dir / "race.csv")
    assert curve["steps"].tolist() == [1024, 2048, 2048] and curve["return_mean"].gt(0).all()
    evaluation = json.loads((run_dir / "evaluation.json").read_text())
    assert evaluation["mean"]["return_mean"] == pytest.approx(curve["return_mean"].iloc[-1])
