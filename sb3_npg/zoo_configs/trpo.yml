# sb3-contrib TRPO with an MLP policy: the paper's neural-network comparison (Rajeswaran et al. 2017, Table 1
# "TRPO+NN"), rl-baselines3-zoo hyperparameters keyed by gymnasium v5 ids and by the simplepol_envs tasks.
# Use: sb3-npg zoo train --algo trpo --env Hopper-v5 -conf trpo.yml
#
# Where the values come from: rl-baselines3-zoo 2.9.2's own hyperparams/trpo.yml, its tuned MuJoCo v4 entries
# (`&mujoco-defaults`, themselves the tuned pybullet defaults with 1M steps; HalfCheetah target_kl 0.04, Swimmer
# gamma 0.9999, Humanoid 2M steps) rekeyed to v5 ids, because rl-zoo's file has v4 keys only and a v5 id silently
# falls back to its `default` entry. The Simple*-v0 tasks take the entry of their stock counterpart (Swimmer,
# Hopper, Walker2d, Ant), untuned.
#
# Expected return: rl-zoo's benchmark (v3 envs, 1M steps); Humanoid is not benchmarked by rl-zoo.
# Measured on gymnasium v5: the race, docs/results/race.md.

Hopper-v5: &mujoco-defaults
  normalize: true
  n_envs: 2
  n_timesteps: !!float 1e6
  policy: 'MlpPolicy'
  batch_size: 128
  n_steps: 1024
  gamma: 0.99
  gae_lambda: 0.95
  sub_sampling_factor: 1
  cg_max_steps: 25
  cg_damping: 0.1
  n_critic_updates: 20
  learning_rate: !!float 1e-3

# No contact forces in the observation, as rl-zoo's Ant-v4 entry saw it: better on every seed.
# See docs/results/tianshou.md.
Ant-v5:
  <<: *mujoco-defaults
  env_kwargs:
    include_cfrc_ext_in_observation: false

HalfCheetah-v5:
  <<: *mujoco-defaults
  target_kl: 0.04

Walker2d-v5:
  <<: *mujoco-defaults

Humanoid-v5:
  <<: *mujoco-defaults
  n_timesteps: !!float 2e6

Swimmer-v5: &mujoco-swimmer
  <<: *mujoco-defaults
  gamma: 0.9999

# === simplepol_envs (paper Section 4): the entry of the stock counterpart ===
SimpleSwimmerDiverse-v0:
  <<: *mujoco-swimmer
SimpleSwimmerPeaked-v0:
  <<: *mujoco-swimmer

SimpleHopperDiverse-v0:
  <<: *mujoco-defaults
SimpleHopperPeaked-v0:
  <<: *mujoco-defaults
SimpleHopperTerminate-v0:
  <<: *mujoco-defaults

SimpleWalkerDiverse-v0:
  <<: *mujoco-defaults
SimpleWalkerPeaked-v0:
  <<: *mujoco-defaults
SimpleWalkerTerminate-v0:
  <<: *mujoco-defaults

SimpleAntDiverse-v0:
  <<: *mujoco-defaults
SimpleAntPeaked-v0:
  <<: *mujoco-defaults
SimpleAntTerminate-v0:
  <<: *mujoco-defaults
