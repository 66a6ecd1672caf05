"""
The shipped rl-zoo configs: every env has an entry in every file of :data:`FILES` (a task variant may take its
task's), the files of :data:`PEER_FILES` hold the race on the clock's tasks, and every entry builds and trains. The
ids come from :data:`simplepol_envs.TASKS`: a configuration added there needs no edit here.
"""

import argparse
import ast
import contextlib
import inspect
import io
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import pytest
import torch
from sb3_contrib import ARS, TRPO
from stable_baselines3 import PPO, SAC
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.vec_env import VecNormalize

import simplepol_envs
from sb3_npg import NPG, LinearPolicy, RFFPolicy
from sb3_npg.configs import config_file, entry_source, read_config
from sb3_npg.zoo_patches import ExperimentManager

FILES = {"npg_linear.yml": "npg", "npg_rff.yml": "npg", "trpo.yml": "trpo", "ppo.yml": "ppo"}
#: The files of the race on the clock's peers: their entries are those tasks' and no others.
PEER_FILES = {"ars.yml": "ars", "sac.yml": "sac"}
PEER_IDS = ["Hopper-v5", "HalfCheetah-v5", "Walker2d-v5"]
MODEL_CLASSES = {"npg": NPG, "trpo": TRPO, "ppo": PPO, "ars": ARS, "sac": SAC}
STOCK_IDS = ["Swimmer-v5", "Hopper-v5", "HalfCheetah-v5", "Walker2d-v5", "Ant-v5", "Humanoid-v5"]


def simple_ids() -> list[str]:
    """:return: the ids of every configuration of every task in :data:`simplepol_envs.TASKS`, as they are now"""
    return [
        simplepol_envs.env_id(task, configuration)
        for task, (_, configurations) in simplepol_envs.TASKS.items()
        for configuration in configurations
    ]


SIMPLE_IDS = simple_ids()
ENV_IDS = STOCK_IDS + SIMPLE_IDS


def load(name: str) -> dict[str, Any]:
    return read_config(name)


def entry_problems(config: Mapping[str, Any], simple: Iterable[str]) -> list[str]:
    """
    What CONTRIBUTING asks of a config file: no ``default`` entry (a v5 id must never fall back to one), an entry of
    its own for every stock env and every task's first (Diverse) configuration, an entry of its task's for every
    other configuration (:func:`sb3_npg.configs.entry_source`), and no entry for an env that is not trained.

    :param config: the config, env id -> hyperparameters
    :param simple: the :mod:`simplepol_envs` ids
    :return: what is wrong, one line each; empty when nothing is
    """
    simple = list(simple)
    firsts = {
        simplepol_envs.env_id(task, next(iter(configurations)))
        for task, (_, configurations) in simplepol_envs.TASKS.items()
    }
    problems = [f"{env_id} has no entry of its own" for env_id in [*STOCK_IDS, *sorted(firsts)] if env_id not in config]
    problems += [
        f"{env_id} has no entry, nor has its task" for env_id in simple if entry_source(config, env_id) is None
    ]
    problems += [f"{env_id} is not an env to train" for env_id in config if env_id not in {*STOCK_IDS, *simple}]
    return problems


def test_simple_ids_are_the_registered_ones() -> None:
    assert list(simplepol_envs.ENV_IDS) == SIMPLE_IDS
    assert all(env_id in gym.registry for env_id in SIMPLE_IDS)


@pytest.mark.parametrize("name", FILES)
def test_every_env_has_an_entry_its_own_or_its_tasks(name: str) -> None:
    assert entry_problems(load(name), SIMPLE_IDS) == []


def test_a_task_variant_without_entries_takes_its_tasks_in_every_file(monkeypatch: pytest.MonkeyPatch) -> None:
    """CONTRIBUTING's "a task variant": a configuration added to ``TASKS`` alone passes the entry check."""
    entry_point, configurations = simplepol_envs.TASKS["Hopper"]
    monkeypatch.setitem(simplepol_envs.TASKS, "Hopper", (entry_point, {**configurations, "Lying": {}}))
    variant = simplepol_envs.env_id("Hopper", "Lying")
    assert variant in simple_ids()
    for name in FILES:
        assert variant not in load(name)
        assert entry_problems(load(name), simple_ids()) == [], name
    assert entry_problems({}, [variant])  # and the check does fail on a file without entries


@pytest.mark.parametrize("name", PEER_FILES)
def test_a_peers_file_holds_the_race_tasks_and_no_default(name: str) -> None:
    assert sorted(load(name)) == sorted(PEER_IDS)


@pytest.mark.parametrize("name", [*FILES, *PEER_FILES])
def test_files_start_with_their_provenance(name: str) -> None:
    text = config_file(name).read_text()
    header = text[: text.index("\n\n")]
    assert all(line.startswith("#") for line in header.splitlines())
    assert "come from" in header
    assert "Expected return" in header


#: The entries that leave the paper's discount and GAE lambda, each for a measured reason its file's comment gives
#: (the Ant's advantages were mostly noise with the paper's; the RFF Humanoid learnt more with the shorter horizon).
MEASURED_HORIZONS = {("npg_rff.yml", "Ant-v5"): (0.99, 0.95), ("npg_rff.yml", "Humanoid-v5"): (0.99, 0.95)}

#: The one entry with fewer than 4000 samples per iteration: the RFF Humanoid's worst seed rose with each halving of
#: its batch (see its comment).
MEASURED_BATCHES = {("npg_rff.yml", "Humanoid-v5"): 1250}

#: The entries with a step larger than the paper's 0.05: the RFF Humanoid's, Ant's and HalfCheetah's worst seeds
#: rose with it (see their comments).
MEASURED_DELTAS = {
    ("npg_rff.yml", "Humanoid-v5"): 0.1,
    ("npg_rff.yml", "Ant-v5"): 0.2,
    ("npg_rff.yml", "HalfCheetah-v5"): 0.2,
}

#: NPG's value-fit epochs per iteration, which an entry without ``n_critic_updates`` trains with.
DEFAULT_CRITIC_EPOCHS = inspect.signature(NPG).parameters["n_critic_updates"].default

#: The one entry that fits its value function longer than NPG's default: the RFF Walker2d's worst seed rose with it
#: (see its comment).
MEASURED_CRITIC_EPOCHS = {("npg_rff.yml", "Walker2d-v5"): 20}


@pytest.mark.parametrize("name", ["npg_linear.yml", "npg_rff.yml"])
def test_npg_entries_use_the_papers_settings(name: str) -> None:
    """The stock tasks: the paper's step and horizons, except where an entry's comment says what was measured."""
    for env_id, entry in load(name).items():
        if env_id in ON_DEFAULTS:
            continue  # NPG's defaults: test_the_hopper_walker_and_ant_entries_are_npgs_defaults
        assert entry["delta"] == MEASURED_DELTAS.get((name, env_id), 0.05), env_id
        # the swimmer's reward arrives slowly: gamma 0.995 stalled, 0.9999 reached the threshold (see the file)
        papers = (0.9999 if "Swimmer" in env_id else 0.995, 0.97)
        assert (entry["gamma"], entry["gae_lambda"]) == MEASURED_HORIZONS.get((name, env_id), papers), env_id
        assert entry["cg_max_steps"] == 10, env_id
        critic_epochs = MEASURED_CRITIC_EPOCHS.get((name, env_id), DEFAULT_CRITIC_EPOCHS)
        assert entry.get("n_critic_updates", DEFAULT_CRITIC_EPOCHS) == critic_epochs, env_id
        assert ast.literal_eval(entry["normalize"]) == {"norm_obs": True, "norm_reward": False}, env_id
        samples = entry["n_envs"] * entry["n_steps"]
        if (name, env_id) in MEASURED_BATCHES:
            assert samples == MEASURED_BATCHES[(name, env_id)], env_id
        else:
            assert 4_000 <= samples <= 20_000, env_id


#: The paper's tasks whose entries are NPG's defaults. The Swimmer's keep the paper's settings and the stock Swimmer's
#: discount: with the defaults the Diverse swimmer did not swim (the files' comments say so).
ON_DEFAULTS = [env_id for env_id in SIMPLE_IDS if "Swimmer" not in env_id]


@pytest.mark.parametrize("name", ["npg_linear.yml", "npg_rff.yml"])
def test_the_hopper_walker_and_ant_entries_are_npgs_defaults(name: str, tmp_path: Path) -> None:
    """
    The Diverse, Peaked and Terminate Hopper, Walker and Ant train with NPG's own defaults: the zoo's entry and
    ``NPG(policy, env_id)`` build the same algorithm (every hyperparameter, the policy's keyword arguments, the
    observation normalization) and differ only in the budget, which ``learn`` takes.
    """
    policy = {"npg_linear.yml": "LinearPolicy", "npg_rff.yml": "RFFPolicy"}[name]
    how_it_runs = {"policy", "env", "tensorboard_log", "verbose", "seed", "device", "_init_setup_model"}
    names = [parameter for parameter in inspect.signature(NPG).parameters if parameter not in how_it_runs]
    assert len(ON_DEFAULTS) == 9
    for env_id in ON_DEFAULTS:
        entry = load(name)[env_id]
        assert set(entry) == {"policy", "n_timesteps"}, env_id  # no normalize: the policy normalizes its own
        built = build_and_train(FILES[name], env_id, name, tmp_path / env_id, tiny=None)
        assert built.error is None, (env_id, built.error)
        literal = NPG(policy, env_id)
        assert type(built.model.policy) is type(literal.policy), env_id
        assert built.model.policy.normalize_observations and literal.policy.normalize_observations, env_id
        assert not isinstance(built.model.env, VecNormalize), env_id
        for parameter in names:
            zoo, own = getattr(built.model, parameter, None), getattr(literal, parameter, None)
            assert zoo == own, (env_id, parameter, zoo, own)
        literal.env.close()


@pytest.mark.slow
def test_the_zoo_and_the_literal_call_train_the_same_policy(tmp_path: Path) -> None:
    """A seed's first iteration on the Diverse Hopper: the zoo's run of the shipped entry and ``NPG(...).learn``."""
    manager = ExperimentManager(
        argparse.Namespace(),
        "npg",
        "SimpleHopperDiverse-v0",
        str(tmp_path),
        n_timesteps=16384,
        eval_freq=-1,
        verbose=0,
        config=str(config_file("npg_linear.yml")),
        seed=3,
        log_interval=-1,
    )
    with contextlib.redirect_stdout(io.StringIO()):
        zoo, _ = manager.setup_experiment()
        manager.learn(zoo)
    literal = NPG("LinearPolicy", "SimpleHopperDiverse-v0", seed=3).learn(16384)
    assert zoo.num_timesteps == literal.num_timesteps == 16384
    zoo_parameters, literal_parameters = zoo.policy.state_dict(), literal.policy.state_dict()
    assert list(zoo_parameters) == list(literal_parameters)
    for name, value in zoo_parameters.items():
        assert torch.equal(value, literal_parameters[name]), name


#: What each entry trains with here: its own hyperparameters with a tiny batch, two iterations of 16 steps.
TINY = {"n_envs": 1, "n_steps": 16, "batch_size": 16}
#: The same for the peers' algorithms, which have no n_steps: SAC learns after 16 random steps, ARS perturbs twice.
PEER_TINY = {"sac": {"batch_size": 16, "learning_starts": 16}, "ars": {"n_delta": 2, "n_top": 1}}


@dataclass
class Built:
    """One entry's experiment, built as ``train`` builds it and trained, or the error that stopped it."""

    model: BaseAlgorithm | None = None
    saved: dict[str, Any] = field(default_factory=dict)
    error: BaseException | None = None


def build_and_train(algo: str, env_id: str, config: str, log_folder: Path, tiny: dict[str, Any] | None = TINY) -> Built:
    """
    The zoo's experiment for one entry of a shipped config, with the :data:`TINY` batch, trained for two iterations;
    or, with ``tiny=None``, built with the entry's own values and not trained.

    :param algo: the zoo's algorithm
    :param env_id: the env to train
    :param config: the shipped config's file name
    :param log_folder: where the zoo writes the run
    :param tiny: the overrides that make it small (``None``: the entry's own values, built and not trained)
    :return: the trained model and the hyperparameters the zoo saved, or the error
    """
    manager = ExperimentManager(
        argparse.Namespace(),
        algo,
        env_id,
        str(log_folder),
        n_timesteps=32,
        eval_freq=-1,
        hyperparams=None if tiny is None else dict(tiny),
        verbose=0,
        device="cpu",
        config=str(config_file(config)),
        seed=0,
        log_interval=-1,
    )
    try:
        with contextlib.redirect_stdout(io.StringIO()):  # the zoo prints every entry's hyperparameters
            model, saved = manager.setup_experiment()
            if tiny is not None:
                manager.learn(model)
    except Exception as error:
        return Built(error=error)
    model.env.close()
    return Built(model=model, saved=dict(saved))


@pytest.fixture(scope="module", params=FILES)
def built(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> tuple[str, dict[str, Built]]:
    """A config file's entries, each built and trained once: ``(file name, env id -> Built)``."""
    name = request.param
    logs = tmp_path_factory.mktemp(name.removesuffix(".yml"))
    return name, {env_id: build_and_train(FILES[name], env_id, name, logs / env_id) for env_id in ENV_IDS}


@pytest.mark.slow
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_every_entry_builds_and_trains(built: tuple[str, dict[str, Built]], env_id: str) -> None:
    """The entry as the zoo reads it (preprocessing, ``policy_kwargs``, ``env_kwargs``), in the model it trains."""
    name, experiments = built
    if experiments[env_id].error is not None:
        raise experiments[env_id].error
    model, saved = experiments[env_id].model, experiments[env_id].saved
    config = load(name)
    entry = config[entry_source(config, env_id)]
    algo = FILES[name]
    assert saved == {**entry, **TINY}
    assert isinstance(model, MODEL_CLASSES[algo])
    # What the entry leaves out, the algorithm's own default gives (the Hopper's and the Walker's NPG entries).
    defaults = {key: value.default for key, value in inspect.signature(MODEL_CLASSES[algo]).parameters.items()}
    entry = {**defaults, **entry}
    assert (model.n_steps, model.env.num_envs, model.gamma) == (TINY["n_steps"], TINY["n_envs"], entry["gamma"])
    # An entry's env_kwargs (Ant-v5's observation without contact forces) make the env it trains on.
    made = simplepol_envs.make(env_id, **entry.get("env_kwargs", {}))
    assert model.observation_space == made.observation_space
    made.close()
    if algo == "npg":
        assert isinstance(model.policy, RFFPolicy if entry["policy"] == "RFFPolicy" else LinearPolicy)
        assert model.delta == entry["delta"]
        assert model.n_critic_updates == entry["n_critic_updates"]
    assert model.num_timesteps == 32


@pytest.mark.slow
@pytest.mark.parametrize(("name", "env_id"), [(name, env_id) for name in PEER_FILES for env_id in PEER_IDS])
def test_every_peers_entry_builds_and_trains(name: str, env_id: str, tmp_path: Path) -> None:
    """As the race's runs train it: ``sb3-npg zoo train --algo ars -conf ars.yml``, rl-zoo's preprocessing."""
    algo = PEER_FILES[name]
    built = build_and_train(algo, env_id, name, tmp_path, PEER_TINY[algo])
    if built.error is not None:
        raise built.error
    assert built.saved == {**load(name)[env_id], **PEER_TINY[algo]}
    assert isinstance(built.model, MODEL_CLASSES[algo])
    assert built.model.num_timesteps >= 32
