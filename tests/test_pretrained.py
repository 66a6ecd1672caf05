"""
The shipped policies (``sb3_npg/pretrained``): the catalog, one-call loading, the errors, each policy's check, the
turn-back figures and the README's gallery (the commands that add and measure them: test_pretrained_commands.py).
"""

import dataclasses
import hashlib
import json
import re
import subprocess
import sys
import zipfile

import gymnasium as gym
import numpy as np
import pytest
import torch
from runner_helpers import ROOT

import sb3_npg.pretrained as pretrained
import simplepol_envs
from sb3_npg import NPG
from sb3_npg.pretrained import catalog, measure
from sb3_npg.pretrained.__main__ import PACKAGE_FOLDER
from sb3_npg.pretrained.gallery import filmstrip_start
from sb3_npg.pretrained.shipping import SIZE_LIMIT, package_data_size
from simplepol_envs.pretrained import pretrained_kinds
from simplepol_envs.vecnormalize import normalizes_inside

SHIPPED = [(entry.env_id, entry.policy) for entry in pretrained.available()]
# The Diverse Hopper's policies: the zoo's runs of the shipped entries (NPG's defaults), both kinds.
FIRST = [("SimpleHopperDiverse-v0", "linear"), ("SimpleHopperDiverse-v0", "rff")]
STOCK_ENV = "Hopper-v5"  # a stock env whose random episodes end early: cheap to measure
# The most a shipped check may tolerate: a check measures the policy, not the chaos of whole episodes.
MAX_REL_TOL = 0.05


def test_the_diverse_hoppers_are_shipped_with_their_training_and_figures():
    assert set(FIRST) <= set(SHIPPED)
    for entry in pretrained.available("SimpleHopperDiverse-v0"):
        assert (entry.seed, entry.commit, entry.steps) == (4, "355f826", 2_000_000)
        assert entry.command.startswith("python -m sb3_npg.experiments run robustness --seeds 0 1 2 3 4")
        assert f"npg_{entry.policy}.yml's entry: NPG's defaults" in entry.command
        assert entry.num_timesteps >= entry.steps and entry.evaluation.episodes == 20
        assert entry.getup is not None and entry.getup.episodes == 20 and entry.getup.within == 2.0
        check = entry.check
        assert (check.episodes, check.seeds, len(check.returns)) == (3, [0, 1, 2], 3)
        assert len(check.action_energies) == 3 and all(energy > 0 for energy in check.action_energies)
        assert check.steps in measure.check_windows(entry.env_id) and check.rel_tol >= measure.MIN_REL_TOL == 0.01
        assert entry.getup.up_share == 1.0  # the seed shipped gets up from every lying start


@pytest.mark.parametrize(("env_id", "kind"), SHIPPED)
def test_every_shipped_zip_is_the_one_measured_and_acts_on_raw_observations(env_id, kind):
    entry = pretrained.find(env_id, kind)
    path = pretrained.path(env_id, kind)
    assert path.parent.name == catalog.MODELS_FOLDER and path.name == entry.file
    assert hashlib.sha256(path.read_bytes()).hexdigest() == entry.sha256
    assert normalizes_inside(str(path))  # its observation statistics are inside: nothing beside it
    data = json.loads(zipfile.ZipFile(path).read("data"))
    assert data["policy_class"]["__module__"] == "sb3_npg.policies"
    model = pretrained.load(env_id, kind)
    assert isinstance(model, NPG) and type(model.policy).__name__ == entry.policy_class
    assert model.num_timesteps == entry.num_timesteps
    # The Diverse tasks' own figures: the get-up for the Hopper and Walker, the turn-back for the Swimmer and Ant.
    assert (entry.getup is not None) == measure.has_getup(env_id)
    assert (entry.turn is not None) == measure.has_turn(env_id)
    diverse = env_id in simplepol_envs.ENV_IDS and simplepol_envs.split_env_id(env_id)[1] == "Diverse"
    assert diverse == (entry.getup is not None or entry.turn is not None)
    assert (entry.turn is not None) == measure.has_turn(env_id)


@pytest.fixture(scope="module")
def checks_measured_in_a_fresh_process(tmp_path_factory: pytest.TempPathFactory) -> dict[str, list]:
    """Every shipped policy's check figures, measured by one fresh process outside the checkout (one process for
    all: a process per policy spent most of its time importing torch and MuJoCo)."""
    script = (
        "import json, torch\n"
        "torch.set_num_threads(1)\n"
        "import sb3_npg.pretrained as pretrained\n"
        f"shipped = {SHIPPED!r}\n"
        "print(json.dumps({f'{env_id} {kind}': pretrained.measure_check(env_id, kind) for env_id, kind in shipped}))\n"
    )
    result = subprocess.run(
        [sys.executable, "-c", script],
        cwd=tmp_path_factory.mktemp("fresh"),
        check=True,
        capture_output=True,
        text=True,
        timeout=600,
    )
    return json.loads(result.stdout.splitlines()[-1])


@pytest.mark.slow
@pytest.mark.parametrize(("env_id", "kind"), SHIPPED)
def test_every_shipped_policy_loads_in_a_fresh_process_and_scores_its_check(
    env_id: str, kind: str, checks_measured_in_a_fresh_process: dict[str, list]
) -> None:
    measured = catalog.CheckFigures(*checks_measured_in_a_fresh_process[f"{env_id} {kind}"])
    check = pretrained.find(env_id, kind).check
    assert check.accepts(measured), (measured, check)


@pytest.mark.slow
@pytest.mark.parametrize(("env_id", "kind"), SHIPPED)
def test_every_shipped_check_is_tight_and_fails_a_slightly_changed_policy(env_id, kind):
    check = pretrained.find(env_id, kind).check
    assert measure.MIN_REL_TOL <= check.rel_tol <= MAX_REL_TOL
    model = pretrained.load(env_id, kind)
    assert check.accepts(measure.run_check(model, env_id, check))
    with torch.no_grad():
        model.policy.actor.action_net.weight.mul_(0.9)
    changed = measure.run_check(model, env_id, check)
    assert not check.accepts(changed) and check.deviation(changed) > check.rel_tol, (changed, check)


def test_a_check_compares_each_episodes_figures_relative_to_their_magnitude():
    check = catalog.Check(3, 4, 10, returns=(100.0, -2.0, -201.0), action_energies=(0.5, 0.2, 0.3), rel_tol=0.01)
    assert check.seeds == [4, 5, 6] and check.return_mean == pytest.approx(-103 / 3)
    energies = check.action_energies
    close = catalog.CheckFigures((100.5, -1.0, -200.0), energies)
    assert check.accepts(close) and check.deviation(close) == pytest.approx(1 / 101)  # relative to the mean |return|
    assert not check.accepts(catalog.CheckFigures((100.0, -2.0, -199.0), energies))  # one episode off by 2 fails it
    assert not check.accepts(catalog.CheckFigures((98.0, -2.0, -199.0), energies))  # changes that keep the mean too
    # The same return with other actions fails it: 0.2 -> 0.21 is 1% of the energies' mean (1/3), over the 1%.
    pushes_harder = catalog.CheckFigures(check.returns, (0.5, 0.2 + 0.0034, 0.3))
    assert check.deviation(pushes_harder) == pytest.approx(0.0034 * 3) and not check.accepts(pushes_harder)
    with pytest.raises(ValueError, match="expected 3 returns, one per episode of the check, got 2"):
        check.accepts(catalog.CheckFigures((100.0, -2.0), energies))
    with pytest.raises(ValueError, match="expected 3 action energies, one per episode of the check, got 1"):
        check.accepts(catalog.CheckFigures(check.returns, (0.5,)))


def test_a_checks_noise_is_relative_so_an_observation_at_zero_stays_zero():
    class Recorder:
        def __init__(self):
            self.seen = []

        def predict(self, obs, deterministic=True):
            self.seen.append(np.array(obs, dtype=np.float64))
            return np.zeros(8, dtype=np.float32), None

    clean, noisy = Recorder(), Recorder()
    measure.episode_figures(clean, "Ant-v5", [0], steps=5)
    measure.episode_figures(noisy, "Ant-v5", [0], noise=measure.CHECK_NOISE, steps=5)
    clean_obs, noisy_obs = np.stack(clean.seen), np.stack(noisy.seen)
    zero = clean_obs == 0
    assert zero.sum() > 0 and (~zero).sum() > 0  # Ant-v5's contact forces are 0 while a body touches nothing
    assert np.all(noisy_obs[zero] == 0)  # left as every platform leaves them
    change = np.abs(noisy_obs[~zero] - clean_obs[~zero]) / np.abs(clean_obs[~zero])
    assert 0 < change.max() < 20 * measure.CHECK_NOISE  # the rest moved by about float32's resolution of each


def test_a_check_takes_the_window_whose_tolerance_is_tighter(monkeypatch):
    assert measure.check_windows(STOCK_ENV) == (20, 50, measure.CHECK_STEPS, 1000)  # 20, 50, 200 steps or whole
    assert measure.check_windows("Pendulum-v1") == (20, 50, measure.CHECK_STEPS)  # its episodes are 200 steps

    class Still:
        def predict(self, obs, deterministic=True):
            return np.zeros(3, dtype=np.float32), None

    tolerances = {10: 0.3, 20: 0.05}
    monkeypatch.setattr(measure, "check_tolerance", lambda model, env_id, check: tolerances[check.steps])
    chosen = measure.choose_check(Still(), STOCK_ENV, 2, 0, (20, 10))
    assert (chosen.steps, chosen.rel_tol, len(chosen.returns)) == (20, 0.05, 2)  # the chaotic short one loses
    assert chosen.returns == measure.episode_figures(Still(), STOCK_ENV, [0, 1], steps=20).returns
    tolerances[20] = 0.3
    assert measure.choose_check(Still(), STOCK_ENV, 2, 0, (20, 10)).steps == 20  # equal: the longer one
    with pytest.raises(ValueError, match="check_steps must be an integer >= 1 or None, got 0"):
        measure.measure(Still(), STOCK_ENV, check_steps=0)


def test_a_robust_policys_check_catches_a_change_that_keeps_its_return(tmp_path):
    """A policy whose return a 10% smaller actor keeps still fails its check: it pushes less hard."""

    class Scaled:
        def __init__(self, factor: float) -> None:
            self.factor = factor

        def predict(self, obs, deterministic=True):
            return np.full(3, self.factor * 0.5, dtype=np.float32), None

    base = measure.episode_figures(Scaled(1.0), STOCK_ENV, [0, 1], steps=20)
    scaled = measure.episode_figures(Scaled(0.9), STOCK_ENV, [0, 1], steps=20)
    assert scaled.action_energies == pytest.approx([0.81 * 0.25] * 2) and base.action_energies == pytest.approx(
        [0.25] * 2
    )
    check = catalog.Check(2, 0, 20, base.returns, base.action_energies, rel_tol=0.05)
    assert check.accepts(base) and check.deviation(scaled) == pytest.approx(0.19) and not check.accepts(scaled)


def test_load_defaults_to_the_best_kind_and_predicts_as_the_zip_does():
    env_id = "SimpleHopperDiverse-v0"
    best = max(pretrained.available(env_id), key=lambda entry: entry.evaluation.return_mean)
    assert pretrained.find(env_id) == best and best.policy == "rff"
    assert pretrained.path(env_id) == pretrained.path(env_id, "rff") == pretrained.path(env_id, "RFFPolicy")
    model = pretrained.load(env_id)
    observation, _ = gym.make(env_id).reset(seed=0)
    action, _ = model.predict(observation, deterministic=True)
    expected, _ = NPG.load(pretrained.path(env_id, "rff")).predict(observation, deterministic=True)
    np.testing.assert_array_equal(action, expected)
    assert pretrained.shipped_model(env_id, "linear") == (str(pretrained.path(env_id, "linear")), "sb3_npg:NPG")


def test_unknown_env_ids_and_kinds_are_errors_naming_what_is_shipped(monkeypatch):
    with pytest.raises(ValueError, match=r"ships no policy for 'SimpleAntPeaked-v0'; it ships policies for: .*"):
        pretrained.load("SimpleAntPeaked-v0")
    with pytest.raises(ValueError, match=r"SimpleHopperDiverse-v0 \(linear, rff\)"):
        pretrained.path("Nope-v0", "rff")
    with pytest.raises(ValueError, match=r"Unknown policy kind 'mlp': expected one of 'linear', 'rff'"):
        pretrained.find("SimpleHopperDiverse-v0", "mlp")
    only_linear = tuple(entry for entry in pretrained.available() if entry.policy == "linear")
    monkeypatch.setattr(pretrained, "_catalog", lambda: only_linear)
    with pytest.raises(ValueError, match=r"ships no rff policy for SimpleHopperDiverse-v0, only: linear"):
        pretrained.load("SimpleHopperDiverse-v0", policy="rff")
    assert pretrained.find("SimpleHopperDiverse-v0").policy == "linear"


@pytest.mark.parametrize("env_id", [None, 3])
def test_an_env_id_that_is_not_a_str_is_an_error_naming_env_id(env_id):
    with pytest.raises(ValueError, match=rf"env_id must be an env id \(a str such as .*\), got {env_id}"):
        pretrained.load(env_id)


def test_a_swapped_catalog_zip_is_refused_as_another_envs(monkeypatch):
    swimmer = pretrained.find("SimpleSwimmerDiverse-v0", "linear")
    hopper = dataclasses.replace(pretrained.find("SimpleHopperDiverse-v0", "linear"), file=swimmer.file)
    monkeypatch.setattr(pretrained, "_catalog", lambda: (hopper,))
    message = rf"{re.escape(swimmer.file)} is for another env: it takes observations of shape \(\d+,\) .*SimpleHopper"
    with pytest.raises(ValueError, match=message):
        pretrained.load("SimpleHopperDiverse-v0")
    with pytest.raises(ValueError, match=message):
        pretrained.shipped_model("SimpleHopperDiverse-v0", "linear")


def test_a_shipped_zip_missing_from_the_install_is_an_error_naming_it(monkeypatch):
    entry = dataclasses.replace(pretrained.find("SimpleHopperDiverse-v0", "rff"), file="gone.zip")
    monkeypatch.setattr(pretrained, "_catalog", lambda: (entry,))
    with pytest.raises(ValueError, match=r"names models/gone.zip .* no such file"):
        pretrained.path("SimpleHopperDiverse-v0")


def test_the_package_data_stays_small_and_holds_only_cataloged_zips():
    assert package_data_size(PACKAGE_FOLDER) < SIZE_LIMIT == 5_000_000
    zips = {path.name for path in (PACKAGE_FOLDER / catalog.MODELS_FOLDER).glob("*")}
    assert zips == {entry.file for entry in pretrained.available()}


@pytest.mark.parametrize("env_id", [*simplepol_envs.ENV_IDS, STOCK_ENV, "Swimmer-v5"])
def test_the_turn_back_is_measured_on_the_diverse_tasks_whose_body_can_turn(env_id):
    assert measure.has_turn(env_id) == (env_id in ("SimpleSwimmerDiverse-v0", "SimpleAntDiverse-v0"))
    assert measure.has_getup(env_id) == (env_id in ("SimpleHopperDiverse-v0", "SimpleWalkerDiverse-v0"))


def test_the_turn_back_is_the_one_of_the_ant_results():
    """5 episodes per angle from seed 10000, +-pi/2 at 2 s: the Diverse Ant's results measured it so."""
    turn = (measure.TURN_EPISODES, measure.TURN_SEED, measure.TURN_ANGLE, measure.TURN_TIME)
    assert turn == (5, 10000, np.pi / 2, 2.0)
    with pytest.raises(ValueError, match="turn_episodes must be an integer >= 1, got 0"):
        measure.measure(None, "SimpleSwimmerDiverse-v0", turn_episodes=0)


def test_the_gallery_and_the_table_show_the_turn_back_only_once_a_policy_has_one(monkeypatch):
    from sb3_npg.pretrained.commands import describe
    from sb3_npg.pretrained.gallery import markdown

    hopper = pretrained.find("SimpleHopperDiverse-v0", "rff")
    assert "after a " not in markdown([hopper], {})  # so that the README's table stays as it is until one is shipped
    swimmer = dataclasses.replace(
        hopper, env_id="SimpleSwimmerDiverse-v0", file="SimpleSwimmerDiverse-v0_rff.zip", getup=None, turn=a_turn_back()
    )
    lines = markdown([hopper, swimmer], {}).split("\n")
    assert lines[0].endswith("| speed from standing | after a +-pi/2 turn |") and lines[1].count("---") == 9
    assert lines[2].endswith(" m/s |  |") and lines[3].endswith("|  |  |  |  | 92% of unturned (143 m) |")
    assert "5 episodes per angle (reset seeds from 10000)" in lines[5]
    nowhere = dataclasses.replace(swimmer, turn=a_turn_back(distance_unturned=0.0, ratio=np.nan))
    assert markdown([nowhere], {}).split("\n")[2].endswith("| n/a (unturned: 0 m) |")
    assert "; after a +-pi/2 turn 92% of unturned (143 m); check returns [" in describe(swimmer)
    assert "after a " not in describe(hopper)
    monkeypatch.setattr(pretrained, "_catalog", lambda: (hopper, swimmer))
    rows = pretrained.table().set_index("env_id")
    turn = ["turn_angle", "turn_distance_unturned", "turn_distance_turned", "turn_ratio"]
    assert rows.loc["SimpleSwimmerDiverse-v0", turn].tolist() == [np.pi / 2, 143.0, 131.56, 0.92]
    assert rows.loc["SimpleHopperDiverse-v0", turn].isna().all()


def test_the_kinds_are_the_ones_the_simplepol_commands_offer():
    assert tuple(catalog.KINDS) == pretrained_kinds()


# -- the catalog file ----------------------------------------------------------------------------------------------


def test_the_catalog_round_trips_and_writes_nan_as_null(tmp_path):
    entry = pretrained.find("SimpleHopperDiverse-v0", "rff")
    never = dataclasses.replace(entry, getup=dataclasses.replace(entry.getup, time_to_up=float("nan")))
    catalog.write_catalog(tmp_path, [never, pretrained.find("SimpleHopperDiverse-v0", "linear")])
    content = json.loads((tmp_path / catalog.CATALOG_FILE).read_text())
    assert [item["policy"] for item in content["policies"]] == ["linear", "rff"]
    assert content["policies"][1]["getup"]["time_to_up"] is None
    back = catalog.read_catalog(tmp_path)
    assert back[0] == pretrained.find("SimpleHopperDiverse-v0", "linear") and np.isnan(back[1].getup.time_to_up)
    assert catalog.read_catalog(tmp_path / "empty") == []


def a_turn_back(**changes: float) -> catalog.TurnBack:
    """:return: the turn-back of a policy that goes 92% as far after a turn as unturned"""
    figures = {"distance_unturned": 143.0, "distance_turned": 131.56, "ratio": 0.92}
    return catalog.TurnBack(episodes=5, seed=10000, angle=np.pi / 2, **{**figures, **changes})


def test_an_entry_without_a_turn_back_reads_as_none_and_one_with_it_round_trips(tmp_path):
    rff = pretrained.find("SimpleHopperDiverse-v0", "rff")
    assert rff.turn is None  # the package's format-3 entries have no "turn" key
    catalog.write_catalog(tmp_path, [rff])
    content = json.loads((tmp_path / catalog.CATALOG_FILE).read_text())
    assert content["policies"][0].pop("turn") is None
    (tmp_path / catalog.CATALOG_FILE).write_text(json.dumps(content))
    assert catalog.read_catalog(tmp_path) == [rff]
    turning = dataclasses.replace(rff, env_id="SimpleSwimmerDiverse-v0", getup=None, turn=a_turn_back(ratio=np.nan))
    catalog.write_catalog(tmp_path, [turning])
    content = json.loads((tmp_path / catalog.CATALOG_FILE).read_text())
    assert content["format"] == 3 and content["policies"][0]["turn"]["ratio"] is None
    (back,) = catalog.read_catalog(tmp_path)
    assert dataclasses.replace(back, turn=None) == dataclasses.replace(turning, turn=None)
    assert back.turn.distance_unturned == 143.0 and back.turn.angle == np.pi / 2 and np.isnan(back.turn.ratio)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda item: item.update(turn=5), r"policies\[0\]\.turn must be a JSON object, got 5"),
        (lambda item: item.update(turn={"episodes": 5}), r"policies\[0\]\.turn: missing \['angle', 'distance_turned'"),
        (
            lambda item: item.update(turn={**dataclasses.asdict(a_turn_back()), "seed": "a"}),
            r"policies\[0\]\.turn: seed must be int, got 'a'",
        ),
        (
            lambda item: item.update(turn={**dataclasses.asdict(a_turn_back()), "episodes": 0}),
            r"policies\[0\]\.turn: needs at least 1 episode per angle, got 0",
        ),
        (lambda item: item.pop("seed"), r"policies\[0\]: missing \['seed'\]"),
        (lambda item: item.update(colour="red"), r"policies\[0\]: unknown field\(s\) \['colour'\]"),
        (lambda item: item.update(steps="many"), r"policies\[0\]: steps must be int, got 'many'"),
        (lambda item: item.update(seed=True), r"policies\[0\]: seed must be int, got True"),
        (lambda item: item["check"].pop("rel_tol"), r"policies\[0\]\.check: missing \['rel_tol'\]"),
        (lambda item: item["check"].pop("steps"), r"policies\[0\]\.check: missing \['steps'\]"),
        (lambda item: item["check"].update(returns=[1.0]), r"check: needs .* got 3 episode\(s\), \d+ .* 1 return"),
        (lambda item: item["check"].update(action_energies=[]), r"check: needs .* one action energy .* 0 action"),
        (lambda item: item["check"].pop("action_energies"), r"policies\[0\]\.check: missing \['action_energies'\]"),
        (lambda item: item["check"].update(steps=0), r"policies\[0\]\.check: needs at least 1 episode and 1 step"),
        (lambda item: item["check"].update(returns=1.0), r"check: returns must be a list of numbers, got 1\.0"),
        (lambda item: item["check"].update(returns=[1, "a", 2]), r"returns must be a list of numbers"),
        (lambda item: item.update(policy="mlp"), r"policy 'mlp' is not a kind of policy"),
        (lambda item: item.update(file="../model.zip"), r"file '\.\./model\.zip' must be the name of a \.zip"),
    ],
)
def test_a_bad_catalog_entry_is_an_error_naming_it(tmp_path, change, message):
    catalog.write_catalog(tmp_path, [pretrained.find("SimpleHopperDiverse-v0", "rff")])
    content = json.loads((tmp_path / catalog.CATALOG_FILE).read_text())
    change(content["policies"][0])
    (tmp_path / catalog.CATALOG_FILE).write_text(json.dumps(content))
    with pytest.raises(ValueError, match=message):
        catalog.read_catalog(tmp_path)


def test_a_catalog_of_another_format_or_with_two_entries_for_one_kind_is_refused(tmp_path):
    entry = pretrained.find("SimpleHopperDiverse-v0", "rff").to_dict()
    assert catalog.FORMAT == 3
    (tmp_path / catalog.CATALOG_FILE).write_text(json.dumps({"format": 3, "policies": [entry, entry]}))
    with pytest.raises(ValueError, match="two entries for the rff policy of SimpleHopperDiverse-v0"):
        catalog.read_catalog(tmp_path)
    (tmp_path / catalog.CATALOG_FILE).write_text(json.dumps({"format": 4, "policies": []}))
    with pytest.raises(ValueError, match="must be a JSON object with format 3"):
        catalog.read_catalog(tmp_path)
    # The first format's checks were whole episodes' mean return: refused, saying so and how to measure them again.
    old = {**entry, "check": {"episodes": 3, "seed": 0, "return_mean": 1181.9, "rel_tol": 0.01}}
    (tmp_path / catalog.CATALOG_FILE).write_text(json.dumps({"format": 1, "policies": [old]}))
    with pytest.raises(ValueError, match=r"has format 1, an older sb3-npg's \(its checks are the mean return of whole"):
        catalog.read_catalog(tmp_path)
    with pytest.raises(ValueError, match=r"reads format 3: measure its policies again .*sb3_npg\.pretrained add"):
        catalog.read_catalog(tmp_path)
    # The second format's checks compared returns only.
    returns_only = {**entry, "check": {key: value for key, value in entry["check"].items() if key != "action_energies"}}
    (tmp_path / catalog.CATALOG_FILE).write_text(json.dumps({"format": 2, "policies": [returns_only]}))
    with pytest.raises(ValueError, match=r"has format 2, an older sb3-npg's \(its checks compare returns only"):
        catalog.read_catalog(tmp_path)
    (tmp_path / catalog.CATALOG_FILE).write_text("{")
    with pytest.raises(ValueError, match="is not JSON"):
        catalog.read_catalog(tmp_path)


# -- the README -------------------------------------------------------------------------------------------------------


def test_the_readme_gallery_is_the_catalogs_and_its_filmstrips_exist():
    from sb3_npg.pretrained.gallery import image_name, markdown, replace_between_markers

    readme = (ROOT / "README.md").read_text()
    entries = pretrained.available()
    images = {
        (entry.env_id, entry.policy): f"docs/pretrained/{image_name(entry)}"
        for entry in entries
        if filmstrip_start(entry) is not None
    }
    assert all((ROOT / image).is_file() for image in images.values())
    assert replace_between_markers(readme, markdown(entries, images)) == readme  # what `gallery` writes, as written


def test_the_readme_load_example_runs_as_written(capsys):
    text = (ROOT / "README.md").read_text()
    block = re.compile(r"```python\n(.*?)```", re.DOTALL).search(text, text.index("\n## Pretrained policies\n"))
    exec(compile(block.group(1), "README.md", "exec"), {})
    printed = capsys.readouterr().out
    assert "SimpleHopperDiverse-v0 rff " in printed and str(pretrained.path("SimpleHopperDiverse-v0")) in printed
