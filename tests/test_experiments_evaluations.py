"""
The experiments' evaluations registry: the entries the experiments name, the specs that name them (and those
written before they did), a new entry run, checked by the resume logic and reported without touching the rest, the
get-up entry on a tiny Diverse Hopper run (the race has its own tests).
"""

import dataclasses
import json
import shutil
from pathlib import Path

import pandas as pd
import pytest
from runner_helpers import FAST, TABLE1_RUNS, saved_spec

from sb3_npg.experiments import EXPERIMENTS, RunSpec, build_grid
from sb3_npg.experiments.__main__ import main
from sb3_npg.experiments.context import Context
from sb3_npg.experiments.evaluations import EVALUATIONS, GETUP_STARTS, Evaluation, Section, get_evaluation
from sb3_npg.experiments.evaluator import evaluate_run
from sb3_npg.experiments.layout import MARKER_FILE, SPEC_FILE, write_json
from sb3_npg.experiments.report import write_report
from sb3_npg.experiments.resume import pending_evaluations, run_damage, run_state


def test_evaluations_hold_returns_robustness_getup_race_clock_and_every_experiment_names_registered_ones() -> None:
    assert list(EVALUATIONS) == ["returns", "robustness", "getup", "race", "clock"]
    assert all(name == evaluation.name for name, evaluation in EVALUATIONS.items())
    assert EVALUATIONS["robustness"].files == ("robustness.csv",) and EVALUATIONS["returns"].files == ()
    for name, experiment in EXPERIMENTS.items():
        # A clocked experiment's runs are measured during their training (the clock evaluation reads it).
        first = "clock" if experiment.clock_s is not None else "returns"
        assert experiment.evaluations[0] == first and set(experiment.evaluations) <= set(EVALUATIONS), name
        for spec in build_grid(name, seeds=1):
            assert spec.evaluations == tuple(e for e in experiment.evaluations if EVALUATIONS[e].applies(spec.env_id))
    assert EXPERIMENTS["robustness"].evaluations == ("returns", "robustness", "getup")
    getup = {spec.env_id for spec in build_grid("robustness", seeds=1) if "getup" in spec.evaluations}
    assert getup == {"SimpleHopperDiverse-v0", "SimpleWalkerDiverse-v0"}
    assert EXPERIMENTS["table1"].evaluations == EXPERIMENTS["table2"].evaluations == ("returns", "race")
    assert EVALUATIONS["race"].files == ("race.csv",)
    with pytest.raises(
        ValueError, match="Unknown evaluation 'getup2': expected one of returns, robustness, getup, race, clock"
    ):
        get_evaluation("getup2")


def test_specs_written_before_specs_named_evaluations_read_as_the_same_runs() -> None:
    for name in ("table1", "robustness"):
        spec = build_grid(name, seeds=1)[0]
        old = spec.to_dict()
        del old["evaluations"]
        # They got the returns (and the robustness where they name its env): a table1 run of then lacks the race.
        got = ("returns",) if name == "table1" else spec.evaluations
        assert RunSpec.from_dict(old) == dataclasses.replace(spec, evaluations=got)
        assert RunSpec.from_dict(old).training() == spec.training()  # so the runner evaluates it, never trains it
        assert RunSpec.from_dict(json.loads(json.dumps(spec.to_dict()))) == spec


def test_an_unknown_evaluation_is_named_before_any_training(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setitem(EXPERIMENTS, "gae", dataclasses.replace(EXPERIMENTS["gae"], evaluations=("returns", "x")))
    assert main(["run", "gae", "--seeds", "0", "--out", str(tmp_path)]) == 2
    assert "error: Unknown evaluation 'x': expected one of returns, robustness, getup, race" in capsys.readouterr().err
    assert not list(tmp_path.iterdir())


def _steps(context: Context) -> dict[str, int]:
    """A toy evaluation: the mean action's first coordinate over 3 env steps, written as steps.csv."""
    env = context.make_env(context.spec.env_id)
    env.seed(0)
    observation, rows = env.reset(), []
    for step in range(3):
        action, _ = context.model.predict(observation, deterministic=True)
        rows.append({"step": step, "action": float(action[0][0])})
        observation, *_ = env.step(action)
    pd.DataFrame(rows).to_csv(context.run_dir / "steps.csv", index=False)
    return {"steps_evaluated": 3}


def _steps_table(runs: list) -> tuple[pd.DataFrame, pd.DataFrame]:
    rows = pd.concat([pd.read_csv(run.folder / "steps.csv").assign(variant=run.spec.variant) for run in runs])
    return rows, rows.groupby("variant", as_index=False)["action"].mean()


@pytest.mark.slow
def test_a_registered_evaluation_runs_is_checked_on_resume_and_is_reported(
    table1_out: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    section = Section("steps", "## First actions", _steps_table, lambda table: table.to_string(index=False))
    monkeypatch.setitem(EVALUATIONS, "steps", Evaluation("steps", _steps, files=("steps.csv",), section=section))
    evaluations = ("returns", "steps")
    monkeypatch.setitem(EXPERIMENTS, "table1", dataclasses.replace(EXPERIMENTS["table1"], evaluations=evaluations))
    out = tmp_path / "results"
    shutil.copytree(table1_out / "table1", out / "table1")
    for run_id in TABLE1_RUNS:  # the finished runs, as if their experiment had always named the new evaluation
        run_dir = out / "table1" / run_id
        before = json.loads((run_dir / "evaluation.json").read_text())
        spec = dataclasses.replace(
            RunSpec.from_dict(json.loads((run_dir / SPEC_FILE).read_text())), evaluations=evaluations
        )
        write_json(run_dir / SPEC_FILE, spec.to_dict())
        assert run_damage(run_dir) is None
        marker = json.loads((run_dir / MARKER_FILE).read_text())
        write_json(run_dir / MARKER_FILE, marker | {"spec": spec.to_dict()})
        # Only an evaluation's files are missing: not damage, the run is evaluated again (its model kept).
        assert run_damage(run_dir) is None and run_state(spec, out) == "unevaluated"
        assert pending_evaluations(spec, run_dir) == ("steps",)
        evaluation = evaluate_run(run_dir)
        assert evaluation["steps_evaluated"] == 3 and evaluation["stoc"] == before["stoc"]  # the returns unchanged
        assert len(pd.read_csv(run_dir / "steps.csv")) == 3
        assert run_damage(run_dir) is None and run_state(spec, out) == "done"
    written = write_report("table1", out)
    summary = pd.read_csv(written["steps_csv"])
    assert written["steps_csv"] == out / "report" / "table1_steps.csv" and sorted(summary["variant"]) == [
        "linear",
        "rff",
    ]
    assert len(pd.read_csv(out / "report" / "table1_steps_episodes.csv")) == 6
    assert "steps_png" not in written
    markdown = written["markdown"].read_text()
    assert "## First actions\n\nvariant" in markdown and markdown.index("## First actions") > markdown.index(
        "table1_curves"
    )


@pytest.mark.slow
def test_an_evaluation_added_by_registration_runs_with_evaluate_on_a_trained_run(
    table1_out: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    # CONTRIBUTING's "add an evaluation": an Evaluation in EVALUATIONS (evaluations.py), named by the experiments that
    # want it (grid.py); `evaluate RUN --evaluations NAME` gives it to one trained run.
    monkeypatch.setitem(EVALUATIONS, "steps", Evaluation("steps", _steps, files=("steps.csv",)))
    run_dir = tmp_path / TABLE1_RUNS[0]
    shutil.copytree(table1_out / "table1" / TABLE1_RUNS[0], run_dir)
    before = json.loads((run_dir / "evaluation.json").read_text())
    assert main(["evaluate", str(run_dir), "--evaluations", "steps"]) == 0
    evaluation = json.loads((run_dir / "evaluation.json").read_text())
    assert evaluation["steps_evaluated"] == 3 and len(pd.read_csv(run_dir / "steps.csv")) == 3
    assert evaluation["stoc"] == before["stoc"] and evaluation["race"] == before["race"]  # the others' entries kept
    assert evaluation["evaluated"] == [*before["evaluated"], "steps"]
    assert saved_spec(run_dir).evaluations == (*before["evaluated"], "steps")
    assert "error" not in capsys.readouterr().err


def _fails(context: Context) -> dict[str, int]:
    raise RuntimeError("this evaluation fails")


@pytest.mark.slow
def test_a_failed_evaluation_leaves_the_runs_spec_as_it_was(
    table1_out: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setitem(EVALUATIONS, "fails", Evaluation("fails", _fails))
    run_dir = tmp_path / TABLE1_RUNS[0]
    shutil.copytree(table1_out / "table1" / TABLE1_RUNS[0], run_dir)
    before = {name: (run_dir / name).read_bytes() for name in (SPEC_FILE, "evaluation.json", MARKER_FILE)}
    with pytest.raises(RuntimeError, match="this evaluation fails"):
        evaluate_run(run_dir, ["fails"])
    assert {name: (run_dir / name).read_bytes() for name in before} == before
    # So the run's other evaluations still run: the next `evaluate RUN` does not meet the failed one.
    assert "fails" not in saved_spec(run_dir).evaluations


def test_robustness_on_a_task_it_does_not_apply_to_is_refused_and_leaves_the_spec_as_it_was(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    applies = EVALUATIONS["robustness"].applies
    assert all(applies(spec.env_id) for spec in build_grid("robustness", seeds=1))
    assert not any(applies(env) for env in ("Swimmer-v5", "Hopper-v5", "Pendulum-v1"))
    (spec,) = build_grid("table1", seeds=1, only=["linear__Swimmer-v5__seed0"])
    run_dir = spec.folder(tmp_path)
    run_dir.mkdir(parents=True)
    write_json(run_dir / SPEC_FILE, spec.to_dict())
    before = (run_dir / SPEC_FILE).read_bytes()
    for name in ("robustness", "getup"):
        assert main(["evaluate", str(run_dir), "--evaluations", name]) == 2
        assert f"error: The evaluation {name!r} does not apply to Swimmer-v5" in capsys.readouterr().err
        with pytest.raises(ValueError, match=f"The evaluation {name!r} does not apply to Swimmer-v5"):
            evaluate_run(run_dir, [name])
    assert (run_dir / SPEC_FILE).read_bytes() == before


def test_getup_applies_to_the_diverse_hopper_and_walker_only() -> None:
    applies = EVALUATIONS["getup"].applies
    assert applies("SimpleHopperDiverse-v0") and applies("SimpleWalkerDiverse-v0")
    assert not any(applies(env) for env in ("SimpleHopperPeaked-v0", "SimpleSwimmerDiverse-v0", "Hopper-v5"))


@pytest.mark.slow
def test_getup_writes_its_episodes_and_a_report_table(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from simplepol_envs.getup import summarize

    named = dataclasses.replace(EXPERIMENTS["robustness"], evaluations=("returns", "getup"))
    monkeypatch.setitem(EXPERIMENTS, "robustness", named)
    args = ["robustness", *FAST, "--only", "linear__SimpleHopperDiverse-v0__*", "linear__SimpleHopperPeaked-v0__*"]
    assert main(["run", *args, "--parallel-runs", "2", "--out", str(tmp_path)]) == 0
    diverse, peaked = (
        tmp_path / "robustness" / f"linear__SimpleHopper{name}-v0__seed0" for name in ("Diverse", "Peaked")
    )
    episodes = pd.read_csv(diverse / "getup.csv")
    assert sorted(episodes["start"].value_counts().items()) == [("lying", GETUP_STARTS), ("standing", GETUP_STARTS)]
    assert json.loads((diverse / "evaluation.json").read_text())["getup"] == pytest.approx(
        summarize(episodes), nan_ok=True
    )
    assert not (peaked / "getup.csv").exists() and not (peaked / "robustness.csv").exists()
    assert main(["report", "robustness", "--out", str(tmp_path)]) == 0
    (row,) = pd.read_csv(tmp_path / "report" / "robustness_getup.csv").itertuples()
    assert (row.env, row.variant, row.seeds, row.episodes) == ("SimpleHopperDiverse-v0", "linear", 1, GETUP_STARTS)
    assert row.up_share == pytest.approx(summarize(episodes)["up_share"])
    markdown = (tmp_path / "report" / "robustness.md").read_text()
    assert "## Getting up from lying starts" in markdown
    assert f"| SimpleHopperDiverse-v0 | linear | 1 | {GETUP_STARTS} | {row.up_share:.2f} |" in markdown
    (diverse / "getup.csv").unlink()
    spec = RunSpec.from_dict(json.loads((diverse / MARKER_FILE).read_text())["spec"])
    assert run_damage(diverse) is None and run_state(spec, tmp_path) == "unevaluated"
    assert pending_evaluations(spec, diverse) == ("getup",)
