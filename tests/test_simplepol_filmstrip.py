"""The get-up filmstrip: frames of one episode from a lying start in one PNG, and its mp4."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import gymnasium as gym
import imageio.v3 as iio
import numpy as np
import pytest
from stable_baselines3 import PPO
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

import simplepol_envs
from simplepol_envs import filmstrip
from simplepol_envs.loading import policy_fn

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
ENV_ID = "SimpleHopperDiverse-v0"


class ZeroPolicy:
    """Any object with SB3's ``predict`` will do."""

    def predict(self, obs, deterministic=True):
        return np.zeros(3, dtype=np.float32), None


class ToyPolicy(ActorCriticPolicy):
    """A policy class of a package outside SB3 (this module), as sb3_npg's are."""


class NPG(PPO):
    """An algorithm that rl-zoo does not know, defined beside its policy class, as sb3_npg's NPG is."""

    policy_aliases = {"MlpPolicy": ToyPolicy}


@pytest.fixture(scope="module")
def zoo_run(tmp_path_factory):
    """A tiny PPO model with VecNormalize statistics, laid out as a zoo run folder."""
    folder = tmp_path_factory.mktemp("logs") / "ppo" / f"{ENV_ID}_1"
    (folder / ENV_ID).mkdir(parents=True)
    env = VecNormalize(DummyVecEnv([lambda: gym.make(ENV_ID)]), norm_reward=False)
    model = PPO("MlpPolicy", env, n_steps=128, batch_size=64, n_epochs=1, seed=0, device="cpu")
    model.learn(256)
    model.save(folder / f"{ENV_ID}.zip")
    env.save(str(folder / ENV_ID / "vecnormalize.pkl"))
    return folder


class RisingEnv(gym.Env):
    """A torso that rises 0.1 m per step, rendered as a blank frame."""

    observation_space = gym.spaces.Box(-1.0, 1.0, (1,))
    action_space = gym.spaces.Box(-1.0, 1.0, (1,))
    dt = 0.01

    def reset(self, seed=None, options=None):
        self.t = 0
        return np.zeros(1, np.float32), {}

    def step(self, action):
        self.t += 1
        return np.zeros(1, np.float32), 0.0, False, False, {"z_position": 0.1 * self.t}

    def render(self):
        return np.zeros((4, 4, 3), np.uint8)


def test_the_strip_shows_the_moment_the_torso_first_rises_that_the_command_reports():
    strip = filmstrip.record_episode(RisingEnv(), lambda obs: np.zeros(1), n_frames=3, every=10, up_height=1.25)
    assert strip.steps == [0, 10, 13, 20] and len(strip.frames) == 4
    assert filmstrip.up_time(strip, 1.25) == pytest.approx(strip.times[2])
    # Without a height, the frames are every `every` steps; a rise after the strip's span adds none.
    assert filmstrip.record_episode(RisingEnv(), lambda obs: np.zeros(1), n_frames=3, every=10).steps == [0, 10, 20]
    late = filmstrip.record_episode(RisingEnv(), lambda obs: np.zeros(1), n_frames=3, every=10, up_height=5.0)
    assert late.steps == [0, 10, 20]


@pytest.mark.slow
def test_record_episode_from_a_lying_start(tmp_path):
    env = simplepol_envs.make(ENV_ID, render_mode="rgb_array", width=64, height=48, **filmstrip.STARTS["lying"])
    video = tmp_path / "hopper.mp4"
    act = policy_fn(ZeroPolicy(), None, deterministic=True)
    strip = filmstrip.record_episode(env, act, n_frames=4, every=10, seed=0, video=str(video), video_steps=60)
    assert strip.steps == [0, 10, 20, 30] and strip.times == pytest.approx([0.0, 0.08, 0.16, 0.24])
    assert all(frame.shape == (48, 64, 3) for frame in strip.frames)
    assert len(strip.heights) == 60 and max(strip.heights) < 0.7  # lying, and no torque to get up
    assert filmstrip.up_time(strip, 0.7) is None and filmstrip.up_time(strip, 0.0) == pytest.approx(0.008)
    # 125 fps render -> every 4th step for about 30 fps: steps 0, 4, ..., 60.
    assert strip.video_frames == 16 and iio.imread(video).shape == (16, 48, 64, 3)
    path = tmp_path / "strip.png"
    filmstrip.save_filmstrip(strip, str(path), title="zero torque")
    assert path.read_bytes()[:8] == PNG_SIGNATURE
    image = iio.imread(path)
    assert image.shape[1] == 4 * 64 and image.shape[0] > 48 and image.std() > 0


def test_command_on_a_zoo_run_folder(zoo_run, tmp_path, capsys):
    out = tmp_path / "figures"
    args = ["--model", str(zoo_run), "--env", ENV_ID, "--out", str(out), "--video"]
    filmstrip.main([*args, "--frames", "3", "--every", "8", "--width", "32", "--height", "32"])
    printed = capsys.readouterr()
    assert f"VecNormalize {zoo_run / ENV_ID / 'vecnormalize.pkl'}" in printed.out and "torso above 0.7 m" in printed.out
    assert "deprecated" not in printed.err
    assert iio.imread(out / "filmstrip.png").shape[1] == 3 * 32
    assert iio.imread(out / "filmstrip.mp4").shape[0] == 5  # steps 0, 4, 8, 12, 16


def test_the_old_out_and_video_files_are_still_written_with_deprecation_warnings(zoo_run, tmp_path, capsys):
    out, video = tmp_path / "old" / "getup.png", tmp_path / "old" / "getup.mp4"
    args = ["--model", str(zoo_run), "--env", ENV_ID, "--out", str(out), "--video", str(video)]
    filmstrip.main([*args, "--frames", "2", "--every", "4", "--width", "16", "--height", "16"])
    err = capsys.readouterr().err
    assert f"--out {out} (a file) is deprecated" in err and f"--video {video} (a file) is deprecated" in err
    assert out.read_bytes()[:8] == PNG_SIGNATURE and iio.imread(video).shape[0] == 2  # steps 0 and 4


def test_name_and_env_kwargs_of_the_command(tmp_path):
    args = filmstrip.parse_args(["--model", "m.zip", "--env", ENV_ID, "--out", str(tmp_path), "--name", "hop"])
    assert (args.png, args.mp4) == (str(tmp_path / "hop.png"), None)
    args = filmstrip.parse_args(["--model", "m.zip", "--env", ENV_ID, "--name", "hop", "--video"])
    assert (args.png, args.mp4) == (os.path.join(".", "hop.png"), os.path.join(".", "hop.mp4"))
    args = filmstrip.parse_args(
        ["--model", "m.zip", "--env", ENV_ID, "--start", "any", "--env-kwargs", "prone_fraction:0.5"]
    )
    assert args.env_kwargs == {"prone_fraction": 0.5}


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--frames", "0"], "argument --frames: must be an integer >= 1, got '0'"),
        (["--every", "-2"], "argument --every: must be an integer >= 1, got '-2'"),
        (["--fps", "inf"], "argument --fps: must be a finite number, got 'inf'"),
        (["--width", "wide"], "argument --width: expected an integer, got 'wide'"),
        (["--env-kwargs", "prone_fraction:0.5"], "prone_fraction is set by --start lying (use --start any)"),
    ],
)
def test_bad_values_are_usage_errors(extra, message, capsys):
    with pytest.raises(SystemExit) as stopped:
        filmstrip.parse_args(["--model", "m.zip", "--env", ENV_ID, *extra])
    assert stopped.value.code == 2 and message in capsys.readouterr().err


def test_lying_start_needs_a_planar_task(zoo_run, tmp_path):
    args = ["--model", str(zoo_run / f"{ENV_ID}.zip"), "--env", "SimpleSwimmerDiverse-v0"]
    args += ["--out", str(tmp_path)]
    with pytest.raises(ValueError, match="no lying or standing starts"):
        filmstrip.main(args)


def test_command_infers_the_algorithm_of_a_zoo_run_folder_of_a_name_rl_zoo_does_not_know(tmp_path, capsys):
    run = tmp_path / "logs" / "npg" / f"{ENV_ID}_1"
    (run / ENV_ID).mkdir(parents=True)
    (run / ENV_ID / "config.yml").write_text(
        "!!python/object/apply:collections.OrderedDict\n- - - normalize\n    - false\n"
    )
    NPG("MlpPolicy", ENV_ID, n_steps=64, batch_size=64, seed=0, device="cpu").save(run / f"{ENV_ID}.zip")
    out = tmp_path / "strip.png"
    filmstrip.main(
        [
            "--model",
            str(run),
            "--env",
            ENV_ID,
            "--out",
            str(tmp_path),
            "--name",
            "strip",
            "--frames",
            "2",
            "--every",
            "2",
        ]
    )  # no --algo
    printed = capsys.readouterr()
    assert f"wrote {out} (2 frames" in printed.out and "no VecNormalize" in printed.out
    assert printed.err == ""  # the run says it did not normalize
