"""
The experiment runner's resume path on tiny budgets: an interrupted grid finishes only the rest, a run continues from
its newest intact checkpoint, damaged runs are detected and redone (never used), and a killed runner takes its
training with it.
"""

import dataclasses
import hashlib
import json
import os
import select
import shutil
import signal
import subprocess
import zipfile
from pathlib import Path

import pandas as pd
import pytest
from runner_helpers import (
    ROOT,
    TABLE1_ARGS,
    TABLE1_RUNS,
    file_digests,
    hold_env,
    is_alive,
    run_here,
    scalars,
    start_runner,
    wait_for_held_training,
)
from tensorboard.backend.event_processing.event_accumulator import SCALARS, EventAccumulator

from sb3_npg import NPG
from sb3_npg.configs import read_config
from sb3_npg.experiments import build_grid, results
from sb3_npg.experiments.__main__ import main
from sb3_npg.experiments.execution import execute_run
from sb3_npg.experiments.grid import parse_params
from sb3_npg.experiments.layout import (
    MARKER_FILE,
    SPEC_FILE,
    event_files,
    events_damage,
    model_path,
    write_json,
)
from sb3_npg.experiments.resume import checkpoint_freq, newest_checkpoint, run_state


@pytest.mark.slow
def test_interrupted_grid_resumes_and_finishes_only_the_rest(table1_out: Path, tmp_path: Path) -> None:
    out = tmp_path / "results"
    shutil.copytree(table1_out / "table1", out / "table1")
    done, redo = (out / "table1" / run_id for run_id in TABLE1_RUNS)
    shutil.rmtree(redo)
    kept = {path: path.stat().st_mtime_ns for path in done.rglob("*") if path.is_file()}

    # Interrupt (Ctrl-C) the grid while the second run trains: it is left half-written. Its training blocks
    # until signalled and says when it started, so the interrupt always arrives while it runs.
    hold = tmp_path / "hold"
    runner = start_runner("run", *TABLE1_ARGS, "--parallel-runs", "1", "--out", str(out), env=hold_env(hold))
    training = wait_for_held_training(hold, runner)
    runner.send_signal(signal.SIGINT)
    output, _ = runner.communicate(timeout=120)
    assert runner.returncode == 130, output
    assert "1 done, 1 to run" in output and "run the same command again" in output
    assert not is_alive(training)  # the runner stopped its training before it ended
    assert redo.is_dir() and not (redo / MARKER_FILE).exists()
    assert not (redo / "npg" / "Hopper-v5_1" / "Hopper-v5.zip").exists()

    rerun = run_here("run", *TABLE1_ARGS, "--parallel-runs", "2", "--out", str(out))
    assert rerun.returncode == 0, rerun.stdout + rerun.stderr
    assert "1 done, 1 to run" in rerun.stdout and f"done {redo.name}" in rerun.stdout
    assert {path: path.stat().st_mtime_ns for path in done.rglob("*") if path.is_file()} == kept
    assert (redo / MARKER_FILE).is_file()
    # The redone run gives the numbers of the first one: training and evaluation are seeded.
    assert main(["report", "table1", "--out", str(out)]) == 0
    pd.testing.assert_frame_equal(
        pd.read_csv(out / "report" / "table1_curves.csv"), pd.read_csv(table1_out / "report" / "table1_curves.csv")
    )
    pd.testing.assert_frame_equal(
        pd.read_csv(out / "report" / "table1.csv"), pd.read_csv(table1_out / "report" / "table1.csv")
    )
    again = run_here("run", *TABLE1_ARGS, "--out", str(out))
    assert again.returncode == 0 and "2 done, 0 to run" in again.stdout


@pytest.mark.slow
def test_a_finished_run_with_other_evaluation_settings_is_evaluated_again_with_its_model_kept(
    table1_out: Path, tmp_path: Path
) -> None:
    out = tmp_path / "results"
    shutil.copytree(table1_out / "table1", out / "table1")
    run_dir = out / "table1" / TABLE1_RUNS[0]
    trained = file_digests(run_dir / "npg")
    before = {name: (run_dir / name).read_bytes() for name in ("run.json", "evaluation.json", SPEC_FILE)}
    args = [*TABLE1_ARGS[:-2], TABLE1_RUNS[0], "--eval-episodes", "3", "--out", str(out)]  # was 2
    (spec,) = build_grid("table1", budget=1e-4, seeds=1, only=TABLE1_RUNS[:1], extra_params={"n_steps": "1000"})
    assert run_state(dataclasses.replace(spec, eval_episodes=3), out) == "unevaluated"
    assert run_here("list", *args).stdout.startswith(f"unevaluated {TABLE1_RUNS[0]}:")
    assert main(["run", *args]) == 0
    assert run_state(dataclasses.replace(spec, eval_episodes=3), out) == "done"
    assert run_state(dataclasses.replace(spec, eval_episodes=2), out) == "unevaluated"
    evaluation = json.loads((run_dir / "evaluation.json").read_text())
    assert (
        len(evaluation["stoc"]["returns"]) == 3 and json.loads((run_dir / SPEC_FILE).read_text())["eval_episodes"] == 3
    )
    assert file_digests(run_dir / "npg") == trained and sorted(path.name for path in run_dir.glob("train*.log")) == [
        "train.log"
    ]
    # The finished evaluation is kept, never overwritten: copied aside before the new one.
    (kept,) = (run_dir / "previous_evaluations").iterdir()
    assert {name: (kept / name).read_bytes() for name in before} == before
    # Another budget trains another model: still refused.
    assert run_state(dataclasses.replace(spec, n_timesteps=2 * spec.n_timesteps), out) == "different"


def _rollout_steps(path: Path) -> list[int]:
    accumulator = EventAccumulator(str(path), size_guidance={SCALARS: 0})
    accumulator.Reload()
    return [event.step for event in accumulator.Scalars("rollout/ep_rew_mean")]


def test_checkpoint_frequency_is_whole_iterations() -> None:
    (npg,) = build_grid("table1", seeds=1, only=["linear__Hopper-v5__seed0"], extra_params={"n_steps": "1000"})
    (trpo,) = build_grid("table1", seeds=1, only=["trpo__Hopper-v5__seed0"])
    assert npg.rollout_steps() == 1000 and trpo.rollout_steps() == 2048  # n_steps 1024, n_envs 2
    assert checkpoint_freq(npg, 1500) == 2000 and checkpoint_freq(npg, 1000) == 1000
    assert checkpoint_freq(trpo, 500_000) == 501_760 and checkpoint_freq(trpo, 0) == -1
    assert npg.normalized() and trpo.normalized()
    assert not dataclasses.replace(npg, params=(("normalize", "False"),)).normalized()


def test_params_give_each_run_sampling_workers() -> None:
    workers = parse_params(["n_workers:2"])
    (spec,) = build_grid("table1", seeds=1, only=["rff__Humanoid-v5__seed0"], extra_params=workers)
    command = spec.command("out")
    assert command[command.index("-params") + 1 :] == ["n_workers:2"]
    # The zoo spreads the env copies to the workers and keeps the batch: the config entry's n_steps x n_envs.
    entry = read_config("npg_rff.yml")["Humanoid-v5"]
    assert spec.rollout_steps() == entry["n_steps"] * entry["n_envs"]


def _interrupted_run(out: Path, args: list[str]) -> Path:
    """The files an interrupted ``run ARGS`` leaves after a few checkpoints (no model, no evaluation, no marker)."""
    (spec,) = build_grid(
        "table1", seeds=1, steps=200_000, only=["linear__Swimmer-v5__seed0"], extra_params=parse_params(args)
    )
    spec = dataclasses.replace(spec, eval_episodes=1)
    run_dir = spec.folder(out)
    zoo = run_dir / "npg" / "Swimmer-v5_1"
    zoo.mkdir(parents=True)
    write_json(run_dir / SPEC_FILE, spec.to_dict())
    (run_dir / "train.log").write_text("$ python -m sb3_npg.zoo train ...\n")
    for steps in (2048, 4096, 6144):
        with zipfile.ZipFile(zoo / f"rl_model_{steps}_steps.zip", "w") as archive:
            archive.writestr("data", json.dumps({"num_timesteps": steps}))
    (zoo / "0.monitor.csv").write_text('#{"t_start": 0}\nr,l,t\n1.0,1000,1.0\n')
    events = run_dir / "tb" / "Swimmer-v5" / "NPG_1"
    events.mkdir(parents=True)
    (events / "events.out.tfevents.0").write_bytes(b"")
    return run_dir


@pytest.mark.parametrize(
    ("settings", "differs"),
    [
        (["--steps", "300000", "-params", "n_steps:512"], "n_timesteps 200000 in the folder, 300000 here"),
        (["--steps", "200000", "-params", "n_steps:1024"], "params n_steps:512 in the folder, n_steps:1024 here"),
    ],
)
def test_an_interrupted_run_is_refused_never_overwritten_when_rerun_with_other_settings(
    settings: list[str], differs: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    run_dir = _interrupted_run(tmp_path, ["n_steps:512"])
    before = file_digests(run_dir)
    grid = ["table1", "--seeds", "0", "--only", "linear__Swimmer-v5__seed0", *settings, "--eval-episodes", "1"]
    assert main(["list", *grid, "--out", str(tmp_path)]) == 0
    assert capsys.readouterr().out.startswith("different  linear__Swimmer-v5__seed0:")
    assert main(["run", *grid, "--save-freq", "2048", "--parallel-runs", "1", "--out", str(tmp_path)]) == 2
    error = capsys.readouterr().err
    assert "made with other settings; they are kept" in error and f"{run_dir}: {differs}" in error
    assert "use another --out, or delete them" in error
    assert file_digests(run_dir) == before
    # The unit of work of both executors refuses it too (a Ray task, a runner of an older command line).
    (spec,) = build_grid(
        "table1",
        seeds=1,
        steps=int(settings[1]),
        only=["linear__Swimmer-v5__seed0"],
        extra_params=parse_params(settings[3:]),
    )
    result = execute_run(dataclasses.replace(spec, eval_episodes=1).to_dict(), str(tmp_path), save_freq=2048)
    assert result["status"] == "failed" and differs in result["message"] and "it is kept" in result["message"]
    assert file_digests(run_dir) == before


@pytest.mark.slow
def test_interrupted_run_continues_from_its_newest_intact_checkpoint(tmp_path: Path) -> None:
    # NPG linear on Hopper-v5, iterations of 1000 steps, a 4000-step budget (4e-3 of the config's 1e6).
    args = ["table1", "--seeds", "0", "--budget", "4e-3", "-params", "n_steps:1000", "--eval-episodes", "2"]
    args += ["--only", TABLE1_RUNS[0], "--out", str(tmp_path), "--save-freq", "1000"]
    (spec,) = build_grid("table1", budget=4e-3, seeds=1, only=TABLE1_RUNS[:1], extra_params={"n_steps": "1000"})
    spec = dataclasses.replace(spec, eval_episodes=2)
    assert spec.n_timesteps == 4000
    run_dir = spec.folder(tmp_path)
    first_part = run_dir / "npg" / "Hopper-v5_1"

    # The first part, stopped explicitly: the runner's own command for this run with a 3000-step budget exits
    # normally after checkpoints at 1000, 2000 and 3000 steps, leaving the run unfinished (no marker).
    run_dir.mkdir(parents=True)
    write_json(run_dir / SPEC_FILE, spec.to_dict())
    command = dataclasses.replace(spec, n_timesteps=3000).command(tmp_path, save_freq=1000)
    trained = subprocess.run(command, capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert trained.returncode == 0, trained.stdout + trained.stderr
    assert run_state(spec, tmp_path) == "incomplete"
    for steps in (1000, 2000, 3000):
        assert (first_part / f"rl_model_{steps}_steps.zip").is_file()
        assert (first_part / f"rl_model_vecnormalize_{steps}_steps.pkl").is_file()
    # The newest checkpoint is damaged (as by a kill while it was written): the continuation falls back to 2000.
    newest = first_part / "rl_model_3000_steps.zip"
    newest.write_bytes(newest.read_bytes()[:500])
    assert newest_checkpoint(spec, run_dir)[2] == 2000
    kept = file_digests(first_part)
    (first_events,) = (run_dir / "tb").glob("*/*/events.out.tfevents.*")
    assert _rollout_steps(first_events) == [1000, 2000, 3000]
    first_events_digest = hashlib.sha256(first_events.read_bytes()).hexdigest()

    assert main(["run", *args]) == 0
    marker = json.loads((run_dir / MARKER_FILE).read_text())
    assert marker["continued_from"] == [2000] and marker["num_timesteps"] == 4000
    path = model_path(run_dir, spec)
    assert path == run_dir / "npg" / "Hopper-v5_2" / "Hopper-v5.zip"

    assert NPG.load(path, device="cpu").num_timesteps == spec.n_timesteps
    log = (run_dir / "train.from2000.log").read_text()
    assert " -i " in log and "-n 2000" in log
    assert "Loading pretrained agent" in log and "Loading saved VecNormalize stats" in log
    # The checkpoint's own statistics were put where the zoo reads them, beside the model it continued.
    assert (run_dir / "resume" / "Hopper-v5" / "vecnormalize.pkl").read_bytes() == (
        first_part / "rl_model_vecnormalize_2000_steps.pkl"
    ).read_bytes()

    # The first part is untouched; the continuation went on in the same TensorBoard run from step 2000.
    assert file_digests(first_part) == kept
    assert hashlib.sha256(first_events.read_bytes()).hexdigest() == first_events_digest
    events = sorted(first_events.parent.glob("events.out.tfevents.*"))
    assert events[0] == first_events and _rollout_steps(events[1]) == [3000, 4000]
    tags = scalars(run_dir)
    assert sorted({step for step, _ in tags["rollout/ep_rew_mean"]}) == [1000, 2000, 3000, 4000]
    (run,) = results.load_runs(tmp_path, "table1")
    curve = results.learning_curve(run)
    assert curve["step"].tolist() == [1000, 2000, 3000, 4000]
    assert curve["return"].iloc[2] == pytest.approx(tags["rollout/ep_rew_mean"][-2][1])  # the continuation's
    # The episode count goes on from the checkpoint's; counted from both parts' Monitor files it is the same.
    assert curve["episodes"].is_monotonic_increasing
    del run.scalars["time/episodes"]
    assert results.learning_curve(run)["episodes"].tolist() == curve["episodes"].tolist()
    # The race evaluates the checkpoints of the training that made the model: the first part's up to the step it was
    # continued from (not its damaged 3000), then the continuation's, then the final model.
    race = pd.read_csv(run_dir / "race.csv")
    assert race["steps"].tolist() == [1000, 2000, 3000, 4000, 4000]
    assert [model.split("/")[1] for model in race["model"]] == ["Hopper-v5_1"] * 2 + ["Hopper-v5_2"] * 3
    assert race["episodes"].tolist() == [*curve["episodes"], curve["episodes"].iloc[-1]]  # each step's count
    # The continuation checkpoints too: a later interruption would go on from its newest checkpoint.
    assert newest_checkpoint(spec, run_dir)[0] == run_dir / "npg" / "Hopper-v5_2" / "rl_model_3000_steps.zip"

    # A run trained to its budget but not evaluated (stopped during the evaluation) is only evaluated.
    (run_dir / MARKER_FILE).unlink()
    (run_dir / "evaluation.json").unlink()
    trained_files = file_digests(run_dir / "npg")
    assert main(["run", *args]) == 0
    assert run_state(spec, tmp_path) == "done" and file_digests(run_dir / "npg") == trained_files
    assert sorted(path.name for path in run_dir.glob("train*.log")) == ["train.from2000.log"]


def test_an_emptied_or_truncated_events_file_is_damaged_and_a_whole_one_is_not(tmp_path: Path) -> None:
    from torch.utils.tensorboard import SummaryWriter

    writer = SummaryWriter(str(tmp_path))
    for step in range(3):
        writer.add_scalar("rollout/ep_rew_mean", float(step), step)
    writer.close()
    (events,) = tmp_path.glob("events.out.tfevents.*")
    assert events_damage(events) is None
    whole = events.read_bytes()
    events.write_bytes(whole[:-5])
    assert events_damage(events).startswith("cut short")
    events.write_bytes(whole[:10])
    assert events_damage(events).startswith("cut short")
    events.write_bytes(b"")
    assert events_damage(events) == "empty"


@pytest.mark.slow
def test_damaged_runs_are_detected(table1_out: Path, tmp_path: Path) -> None:
    fast = {"seeds": 1, "only": TABLE1_RUNS[:1], "extra_params": {"n_steps": "1000"}, "eval_episodes": 2}
    (spec,) = build_grid("table1", budget=1e-4, **fast)
    assert run_state(spec, table1_out) == "done"

    def damaged(damage: str) -> str:
        out = tmp_path / damage
        shutil.copytree(spec.folder(table1_out), spec.folder(out))
        run_dir = spec.folder(out)
        if damage == "truncated-marker":
            (run_dir / MARKER_FILE).write_text((run_dir / MARKER_FILE).read_text()[:50])
        elif damage == "truncated-model":
            path = model_path(run_dir, spec)
            path.write_bytes(path.read_bytes()[:1000])
        elif damage == "model-cut-to-a-third":  # still opens as a zip: the torch archive it was cut in
            path = model_path(run_dir, spec)
            path.write_bytes(path.read_bytes()[: path.stat().st_size // 3])
        elif damage == "no-events":
            shutil.rmtree(run_dir / "tb")
        elif damage == "emptied-events":
            for events in event_files(run_dir):
                events.write_bytes(b"")
        elif damage == "truncated-events":
            for events in event_files(run_dir):
                events.write_bytes(events.read_bytes()[:-7])
        elif damage == "no-evaluation":
            (run_dir / "evaluation.json").unlink()
        return run_state(spec, out)

    # A finished run with a damaged marker or file is "damaged": kept, never redone without --redo-damaged.
    damages = ("truncated-marker", "truncated-model", "model-cut-to-a-third", "no-events")
    for damage in (*damages, "emptied-events", "truncated-events"):
        assert damaged(damage) == "damaged", damage
    # Its evaluation is derived from the model: without it the run is evaluated again, not trained.
    assert damaged("no-evaluation") == "unevaluated"
    assert run_state(spec, tmp_path / "empty") == "missing"
    # The same folder with another budget: finished, but not this run; `run` refuses instead of deleting it.
    (other,) = build_grid("table1", budget=2e-4, **fast)
    assert run_state(other, table1_out) == "different"
    refused = run_here(
        "run",
        "table1",
        "--seeds",
        "0",
        "--budget",
        "2e-4",
        "-params",
        "n_steps:1000",
        "--eval-episodes",
        "2",
        "--only",
        TABLE1_RUNS[0],
        "--out",
        str(table1_out),
    )
    assert refused.returncode == 2 and "other settings" in refused.stderr
    listed = run_here("list", *TABLE1_ARGS, "--out", str(table1_out))
    assert listed.returncode == 0 and listed.stdout.count("done ") == 2


@pytest.mark.slow
def test_a_model_cut_to_a_third_is_reported_as_damaged_and_never_used(table1_out: Path, tmp_path: Path) -> None:
    out = tmp_path / "results"
    shutil.copytree(table1_out / "table1", out / "table1")
    run_dir = out / "table1" / TABLE1_RUNS[1]
    (spec,) = build_grid("table1", budget=1e-4, seeds=1, only=TABLE1_RUNS[1:], extra_params={"n_steps": "1000"})
    model = model_path(run_dir, dataclasses.replace(spec, eval_episodes=2))
    model.write_bytes(model.read_bytes()[: model.stat().st_size // 3])
    damage = f"its model {model} is damaged (no 'data' member: cut short, or not an SB3 model)"

    with pytest.warns(results.LeftOut) as left_out:
        assert main(["report", "table1", "--out", str(out)]) == 0
    assert [str(warning.message) for warning in left_out] == [
        f"{run_dir} is damaged: {damage}; it is left out (`python -m sb3_npg.experiments run table1 ... "
        "--redo-damaged` trains it again)"
    ]
    assert set(pd.read_csv(out / "report" / "table1.csv")["variant"]) == {"linear"}
    assert f"Left out of this report:\n\n- {run_dir} is damaged: {damage}" in (out / "report" / "table1.md").read_text()
    # The runner counts it as damaged, not done, and says what is damaged.
    listed = run_here("list", *TABLE1_ARGS, "--out", str(out))
    assert f"damaged    {TABLE1_RUNS[1]}:" in listed.stdout and f"done       {TABLE1_RUNS[0]}:" in listed.stdout
    refused = run_here("run", *TABLE1_ARGS, "--out", str(out))
    assert refused.returncode == 2 and f"{run_dir}: {damage}" in refused.stderr, refused.stderr


#: As runner_helpers' hold, but the zoo training blocks only once it watches its runner's pipe (the lifeline).
HOLD_WATCHING_SITECUSTOMIZE = """
import os, signal, sys
if "sb3_npg.zoo" in sys.orig_argv:
    from sb3_npg import lifeline

    watch = lifeline.watch_parent

    def held():
        if watch():
            folder = os.path.dirname(os.path.abspath(__file__))
            started = os.path.join(folder, f"{os.getpid()}.started")
            with open(started + ".tmp", "w"):
                pass
            os.replace(started + ".tmp", started)
        while True:
            signal.pause()

    lifeline.watch_parent = held
"""


def _wait_for_exit(pid: int, timeout: float) -> bool:
    """Wait until process ``pid`` (not a child of this one) has ended: its pidfd becomes readable then."""
    try:
        fd = os.pidfd_open(pid)
    except ProcessLookupError:
        return True
    try:
        readable, _, _ = select.select([fd], [], [], timeout)
        return bool(readable)
    finally:
        os.close(fd)


@pytest.mark.slow
def test_a_killed_runner_takes_its_training_with_it(tmp_path: Path) -> None:
    out, hold = tmp_path / "results", tmp_path / "hold"
    env = hold_env(hold)
    (hold / "sitecustomize.py").write_text(HOLD_WATCHING_SITECUSTOMIZE)
    runner = start_runner("run", *TABLE1_ARGS, "--parallel-runs", "1", "--out", str(out), env=env)
    training = None
    try:
        training = wait_for_held_training(hold, runner)  # it watches the pipe, and blocks
        runner.kill()  # SIGKILL: no handler of the runner runs
        runner.communicate(timeout=60)
        ended = _wait_for_exit(training, timeout=120)
    finally:
        if runner.poll() is None:
            runner.kill()
        if training is not None and is_alive(training):
            os.kill(training, signal.SIGKILL)  # only when the test fails: leave no stray training
    assert runner.returncode == -signal.SIGKILL
    assert ended and not is_alive(training)
    # Nothing goes on writing into the run folder, and the next runner may take it.
    assert not (out / "table1" / TABLE1_RUNS[0] / "npg" / "Hopper-v5_1" / "Hopper-v5.zip").exists()
    listed = run_here("list", *TABLE1_ARGS, "--out", str(out))
    assert listed.returncode == 0 and f"incomplete {TABLE1_RUNS[0]}:" in listed.stdout
