"""Headless play: the command records a playable mp4 with scripted perturbations."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import argparse
import shutil
import subprocess
import sys

import imageio.v3 as iio
import numpy as np
import pytest
from stable_baselines3 import PPO

from simplepol_envs import play


@pytest.fixture(scope="module")
def swimmer_model(tmp_path_factory):
    path = str(tmp_path_factory.mktemp("models") / "ppo_swimmer.zip")
    model = PPO("MlpPolicy", "SimpleSwimmerPeaked-v0", n_steps=128, batch_size=64, n_epochs=1, seed=0, device="cpu")
    model.learn(256)
    model.save(path)
    return path


@pytest.mark.slow
def test_record_command_writes_a_playable_mp4(swimmer_model, tmp_path):
    video = tmp_path / "videos" / "play.mp4"
    command = [sys.executable, "-m", "simplepol_envs.play", "--model", swimmer_model]
    command += ["--env", "SimpleSwimmerPeaked-v0", "--out", str(video.parent), "--max-episode-steps", "40"]
    command += ["--width", "96", "--height", "64", "--turn", "1.5@0.4", "--push", "20@0.2"]
    result = subprocess.run(
        command, capture_output=True, text=True, timeout=300, env={**os.environ, "MUJOCO_GL": "egl"}, cwd=tmp_path
    )
    assert result.returncode == 0, result.stderr
    assert f"wrote {video}" in result.stdout
    frames = iio.imread(video)
    assert frames.ndim == 4 and frames.shape[0] > 0 and frames.shape[1:] == (64, 96, 3)
    assert frames.std() > 0


@pytest.mark.slow
def test_record_in_process_with_default_script(swimmer_model, tmp_path, capsys):
    video = tmp_path / "default.mp4"
    args = ["--model", swimmer_model, "--env", "SimpleSwimmerPeaked-v0", "--out", str(tmp_path), "--name", "default"]
    play.main(
        [*args, "--max-episode-steps", "60", "--width", "32", "--height", "32"]
    )  # 2.4 s: the default turn at 2 s happens
    assert "turns [(1.5707963267948966, 2.0)]" in capsys.readouterr().out  # a body that turns gets a turn
    assert iio.imread(video).shape[0] == 61  # first frame + 60 steps (25 fps render, no frame dropped)


def test_record_function_drops_frames_to_the_target_rate(tmp_path):
    import gymnasium as gym

    env = gym.make("SimpleHopperPeaked-v0", render_mode="rgb_array", width=32, height=32)
    frames = play.record(env, lambda obs: np.zeros(3, dtype=np.float32), str(tmp_path / "h.mp4"), n_steps=40)
    assert frames == 1 + 40 // 4  # 125 fps render -> every 4th frame for about 30 fps
    assert iio.imread(tmp_path / "h.mp4").shape[0] == frames


def test_bad_arguments(swimmer_model, tmp_path):
    with pytest.raises(argparse.ArgumentTypeError, match="MAGNITUDE@TIME"):
        play.parse_event("100")
    assert play.parse_event("-1.5@3") == (-1.5, 3.0)
    base = ["--model", swimmer_model, "--out", str(tmp_path)]
    with pytest.raises(ValueError, match="Observation space mismatch"):
        play.main([*base, "--env", "SimpleHopperPeaked-v0"])
    with pytest.raises(ValueError, match="Unknown environment"):
        play.main([*base, "--env", "SimpleSwimer-v0"])


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--turn", "2@1"], r"argument --turn: Turn angle must be in [-pi/2, pi/2]"),
        (["--push", "10@-1"], "argument --push: the time must be a finite number of seconds >= 0, got '10@-1'"),
        (["--push", "nan@1"], "argument --push: the magnitude must be finite, got 'nan@1'"),
        (["--turn", "1@inf"], "argument --turn: the time must be a finite number of seconds >= 0, got '1@inf'"),
        (["--push-duration", "-0.5"], "argument --push-duration: must be a finite number >= 0, got '-0.5'"),
        (["--fps", "0"], "argument --fps: must be a finite number > 0, got '0'"),
        (["--max-episode-steps", "0"], "argument --max-episode-steps: must be an integer >= 1, got '0'"),
        (["--episodes", "0"], "argument --episodes: must be an integer >= 1, got '0'"),
        (["--width", "-16"], "argument --width: must be an integer >= 1, got '-16'"),
        (["--record", "a.mp4", "--out", "videos"], "argument --record: give --out DIR alone"),
    ],
)
def test_bad_values_are_usage_errors(extra, message, capsys):
    with pytest.raises(SystemExit) as stopped:
        play.parse_args(["--model", "m.zip", "--env", "SimpleSwimmerPeaked-v0", *extra])
    assert stopped.value.code == 2 and message in capsys.readouterr().err


def test_out_is_the_folder_of_the_video(tmp_path, capsys):
    argv = ["--model", "m.zip", "--env", "SimpleSwimmerPeaked-v0"]
    assert play.parse_args(argv).mp4 is None  # no --out: the viewer
    assert play.parse_args([*argv, "--out", str(tmp_path)]).mp4 == str(tmp_path / "play.mp4")
    assert play.parse_args([*argv, "--out", str(tmp_path), "--name", "swim"]).mp4 == str(tmp_path / "swim.mp4")
    assert capsys.readouterr().err == ""
    assert play.parse_args([*argv, "--out", str(tmp_path / "a.mp4")]).mp4 == str(tmp_path / "a.mp4")
    assert f"--out {tmp_path / 'a.mp4'} (a file) is deprecated" in capsys.readouterr().err


def test_the_old_record_option_still_records_that_file_with_a_deprecation_warning(swimmer_model, tmp_path, capsys):
    video = tmp_path / "old.mp4"
    args = [
        "--model",
        swimmer_model,
        "--env",
        "SimpleSwimmerPeaked-v0",
        "--record",
        str(video),
        "--max-episode-steps",
        "3",
    ]
    play.main([*args, "--no-perturbation", "--width", "16", "--height", "16"])
    printed = capsys.readouterr()
    assert f"--record {video} is deprecated" in printed.err and f"wrote {video}" in printed.out
    assert iio.imread(video).shape[0] == 4


def test_viewer_without_display_fails_clearly(swimmer_model, monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr(sys, "platform", "linux")
    with pytest.raises(RuntimeError, match="--out DIR"):
        play.main(["--model", swimmer_model, "--env", "SimpleSwimmerPeaked-v0"])


def test_record_films_with_the_tracking_camera_or_the_one_named(swimmer_model, tmp_path, monkeypatch):
    cameras = []
    make_render_env = play.make_render_env

    def spy(*args, **kwargs):
        env = make_render_env(*args, **kwargs)
        cameras.append(env.unwrapped.mujoco_renderer.camera_id)
        return env

    monkeypatch.setattr(play, "make_render_env", spy)
    args = [
        "--model",
        swimmer_model,
        "--env",
        "SimpleSwimmerPeaked-v0",
        "--max-episode-steps",
        "2",
        "--no-perturbation",
    ]
    play.main([*args, "--out", str(tmp_path), "--width", "16", "--height", "16"])
    assert cameras == [0]  # the model's "track" camera, not gymnasium's fixed default view (-1)
    with pytest.raises(ValueError, match="no camera 'side'"):
        play.main([*args, "--out", str(tmp_path), "--camera", "side"])


def test_negative_push_and_turn_values_are_read_as_values():
    argv = ["--model", "m.zip", "--env", "SimpleHopperPeaked-v0", "--push", "-150@5", "--push", "150@2"]
    args = play.parse_args([*argv, "--turn", "-1.57@3", "--push=-20@1", "--push", "-.5@0.25", "--push", "-1e2@4"])
    assert args.push == [(-150.0, 5.0), (150.0, 2.0), (-20.0, 1.0), (-0.5, 0.25), (-100.0, 4.0)]
    assert args.turn == [(-1.57, 3.0)]
    assert play.attach_negative_events(["--push", "--", "--push", "-1@2"]) == ["--push", "--", "--push", "-1@2"]


def test_record_a_zoo_run_folder_with_a_backward_push(swimmer_model, tmp_path, capsys):
    run = tmp_path / "logs" / "ppo" / "SimpleSwimmerPeaked-v0_1"
    (run / "SimpleSwimmerPeaked-v0").mkdir(parents=True)
    shutil.copy(swimmer_model, run / "SimpleSwimmerPeaked-v0.zip")
    video = tmp_path / "play.mp4"
    args = ["--model", str(run), "--env", "SimpleSwimmerPeaked-v0", "--out", str(tmp_path), "--max-episode-steps", "5"]
    play.main([*args, "--push", "-150@0.1", "--width", "16", "--height", "16", "--env-kwargs", "max_episode_steps:50"])
    assert "pushes [(-150.0, 0.1)]" in capsys.readouterr().out
    assert iio.imread(video).shape[0] == 6
