"""The shipped rl-zoo configs: every task has an entry in every file, and every entry builds and trains."""

import argparse
import ast
import inspect
from pathlib import Path
from typing import Any

import pytest
from rl_zoo3.exp_manager import ExperimentManager
from sb3_contrib import TRPO
from stable_baselines3 import PPO

import simplepol_envs
from sb3_npg import NPG, LinearPolicy, RFFPolicy
from sb3_npg import zoo as _zoo  # noqa: F401  (registers npg in rl_zoo3.ALGOS)
from sb3_npg.configs import config_file, read_config

FILES = {"npg_linear.yml": "npg", "npg_rff.yml": "npg", "trpo.yml": "trpo", "ppo.yml": "ppo"}
MODEL_CLASSES = {"npg": NPG, "trpo": TRPO, "ppo": PPO}
STOCK_IDS = ["Swimmer-v5", "Hopper-v5", "HalfCheetah-v5", "Walker2d-v5", "Ant-v5", "Humanoid-v5"]
SIMPLE_IDS = [
    simplepol_envs.env_id(task, configuration)
    for task, (_, configurations) in simplepol_envs.TASKS.items()
    for configuration in configurations
]
ENV_IDS = STOCK_IDS + SIMPLE_IDS


def load(name: str) -> dict[str, Any]:
    return read_config(name)


def test_simple_ids_are_the_registered_ones() -> None:
    assert len(SIMPLE_IDS) == 11
    assert "SimpleSwimmerTerminate-v0" not in SIMPLE_IDS


@pytest.mark.parametrize("name", FILES)
def test_every_env_has_its_own_entry(name: str) -> None:
    """A v5 id must never fall back to a ``default`` entry: every task is listed, and there is no default."""
    config = load(name)
    assert "default" not in config
    assert sorted(config) == sorted(ENV_IDS)


@pytest.mark.parametrize("name", FILES)
def test_files_start_with_their_provenance(name: str) -> None:
    text = config_file(name).read_text()
    header = text[: text.index("\n\n")]
    assert all(line.startswith("#") for line in header.splitlines())
    assert "come from" in header
    assert "Expected return" in header


#: The entries that leave the paper's discount and GAE lambda, each for a measured reason its file's comment gives:
#: the Ant's advantages were mostly noise with 0.995 / 0.97 (1M steps, seeds 0-2, 1955-2029 against 1489-1597); the
#: RFF Humanoid with 0.99 / 0.95 and log-std -1.9 reached 992-2533 (seeds 0-2, 1250 samples) against the linear
#: policy's 573.
MEASURED_HORIZONS = {("npg_rff.yml", "Ant-v5"): (0.99, 0.95), ("npg_rff.yml", "Humanoid-v5"): (0.99, 0.95)}

#: The one entry with fewer than 4000 samples per iteration: the RFF Humanoid's worst seed rose with each halving of
#: its batch (1M steps, seeds 0-2: 20k 582, 10k 596, 5000 710, 2500 804, 1250 992; see its comment).
MEASURED_BATCHES = {("npg_rff.yml", "Humanoid-v5"): 1250}

#: The one entry with a step larger than the paper's 0.05: the RFF Humanoid's worst seed at 1M steps rose from 808 to
#: 1903 with delta 0.1 (seeds 0-4, the same machine; see its comment).
MEASURED_DELTAS = {("npg_rff.yml", "Humanoid-v5"): 0.1}

#: NPG's value-fit epochs per iteration, which an entry without ``n_critic_updates`` trains with.
DEFAULT_CRITIC_EPOCHS = inspect.signature(NPG).parameters["n_critic_updates"].default

#: The one entry that fits its value function longer than NPG's default (5 epochs per iteration): the RFF Walker2d's
#: worst seed at 1M steps rose from 3032 to 3902 with 20 (seeds 0-4, the same machine; see its comment).
MEASURED_CRITIC_EPOCHS = {("npg_rff.yml", "Walker2d-v5"): 20}


@pytest.mark.parametrize("name", ["npg_linear.yml", "npg_rff.yml"])
def test_npg_entries_use_the_papers_settings(name: str) -> None:
    for env_id, entry in load(name).items():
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


def make_manager(algo: str, env_id: str, config: str, log_folder: Path, **custom: Any) -> ExperimentManager:
    """The zoo's experiment manager, as ``train`` builds it, with a tiny budget."""
    return ExperimentManager(
        argparse.Namespace(),
        algo,
        env_id,
        str(log_folder),
        n_timesteps=32,
        eval_freq=-1,
        hyperparams=custom or None,
        verbose=0,
        device="cpu",
        config=str(config_file(config)),
        seed=0,
        log_interval=-1,
    )


@pytest.mark.slow
@pytest.mark.parametrize("env_id", ENV_IDS)
@pytest.mark.parametrize("name", FILES)
def test_every_entry_builds_and_trains(name: str, env_id: str, tmp_path: Path) -> None:
    algo = FILES[name]
    entry = load(name)[env_id]
    # The entry as shipped: zoo preprocessing (normalization, policy_kwargs, ...) and the model's constructor.
    model, _ = make_manager(algo, env_id, name, tmp_path).setup_experiment()
    assert isinstance(model, MODEL_CLASSES[algo])
    assert model.n_steps == entry["n_steps"]
    assert model.env.num_envs == entry["n_envs"]
    assert model.gamma == entry["gamma"]
    # An entry's env_kwargs (Ant-v5's observation without contact forces) make the env it trains on.
    made = simplepol_envs.make(env_id, **entry.get("env_kwargs", {}))
    assert model.observation_space == made.observation_space
    made.close()
    if algo == "npg":
        assert isinstance(model.policy, RFFPolicy if entry["policy"] == "RFFPolicy" else LinearPolicy)
        assert model.delta == entry["delta"]
        assert model.n_critic_updates == entry.get("n_critic_updates", DEFAULT_CRITIC_EPOCHS)
    model.env.close()
    # The same entry with a tiny batch, trained for two iterations.
    manager = make_manager(algo, env_id, name, tmp_path, n_envs=1, n_steps=16, batch_size=16)
    model, _ = manager.setup_experiment()
    manager.learn(model)
    assert model.num_timesteps == 32
