# Stable-Baselines3 PPO with an MLP policy: the second neural-network baseline for the simplepol_envs tasks (the
# paper compares with TRPO only), rl-baselines3-zoo hyperparameters keyed by gymnasium v5 ids and by the
# simplepol_envs tasks.
# Use: sb3-npg zoo train --algo ppo --env SimpleHopperDiverse-v0 -conf ppo.yml
#
# Where the values come from: rl-baselines3-zoo 2.9.2's own hyperparams/ppo.yml, its tuned MuJoCo v4 entries
# (Hopper, HalfCheetah, Walker2d, Humanoid; Swimmer and Ant take its `&mujoco-defaults` with Swimmer's gamma and
# batch changes) rekeyed to v5 ids, because rl-zoo's file has v4 keys only and a v5 id silently falls back to its
# `default` entry (no observation normalization). The Simple*-v0 tasks take the entry of their stock counterpart
# (Swimmer, Hopper, Walker2d, Ant), untuned.
#
# Expected return: rl-zoo's benchmark.md lists its trained PPO agents (v3/v4 envs); the simplepol_envs tasks have
# no published target. Measured here on the Diverse Hopper: docs/results/diverse_hopper.md.

# rl-zoo's `&mujoco-defaults`: SB3's PPO defaults (written out here) with observation and reward normalization.
Ant-v5: &mujoco-defaults
  normalize: true
  n_timesteps: !!float 1e6
  policy: 'MlpPolicy'
  n_envs: 1
  n_steps: 2048
  batch_size: 64
  gamma: 0.99

Swimmer-v5: &mujoco-swimmer
  <<: *mujoco-defaults
  gamma: 0.9999
  n_envs: 4
  n_steps: 1024
  batch_size: 256
  learning_rate: !!float 6e-4
  gae_lambda: 0.98

HalfCheetah-v5:
  normalize: true
  n_envs: 1
  policy: 'MlpPolicy'
  n_timesteps: !!float 1e6
  batch_size: 64
  n_steps: 512
  gamma: 0.98
  learning_rate: 2.0633e-05
  ent_coef: 0.000401762
  clip_range: 0.1
  n_epochs: 20
  gae_lambda: 0.92
  max_grad_norm: 0.8
  vf_coef: 0.58096
  policy_kwargs: "dict(log_std_init=-2, ortho_init=False, activation_fn=nn.ReLU,
                       net_arch=dict(pi=[256, 256], vf=[256, 256]))"

Hopper-v5: &mujoco-hopper
  normalize: true
  n_envs: 1
  policy: 'MlpPolicy'
  n_timesteps: !!float 1e6
  batch_size: 32
  n_steps: 512
  gamma: 0.999
  learning_rate: 9.80828e-05
  ent_coef: 0.00229519
  clip_range: 0.2
  n_epochs: 5
  gae_lambda: 0.99
  max_grad_norm: 0.7
  vf_coef: 0.835671
  policy_kwargs: "dict(log_std_init=-2, ortho_init=False, activation_fn=nn.ReLU,
                       net_arch=dict(pi=[256, 256], vf=[256, 256]))"

Walker2d-v5: &mujoco-walker
  normalize: true
  n_envs: 1
  policy: 'MlpPolicy'
  n_timesteps: !!float 1e6
  batch_size: 32
  n_steps: 512
  gamma: 0.99
  learning_rate: 5.05041e-05
  ent_coef: 0.000585045
  clip_range: 0.1
  n_epochs: 20
  gae_lambda: 0.95
  max_grad_norm: 1
  vf_coef: 0.871923
  policy_kwargs: "dict(log_std_init=-2, ortho_init=False, activation_fn=nn.ReLU,
                       net_arch=dict(pi=[256, 256], vf=[256, 256]))"

Humanoid-v5:
  normalize: true
  n_envs: 1
  policy: 'MlpPolicy'
  n_timesteps: !!float 1e7
  batch_size: 256
  n_steps: 512
  gamma: 0.95
  learning_rate: 3.56987e-05
  ent_coef: 0.00238306
  clip_range: 0.3
  n_epochs: 5
  gae_lambda: 0.9
  max_grad_norm: 2
  vf_coef: 0.431892
  policy_kwargs: "dict(log_std_init=-2, ortho_init=False, activation_fn=nn.ReLU,
                       net_arch=dict(pi=[256, 256], vf=[256, 256]))"

# === simplepol_envs (paper Section 4): the entry of the stock counterpart ===
SimpleSwimmerDiverse-v0:
  <<: *mujoco-swimmer
SimpleSwimmerPeaked-v0:
  <<: *mujoco-swimmer

SimpleHopperDiverse-v0:
  <<: *mujoco-hopper
SimpleHopperPeaked-v0:
  <<: *mujoco-hopper
SimpleHopperTerminate-v0:
  <<: *mujoco-hopper

SimpleWalkerDiverse-v0:
  <<: *mujoco-walker
SimpleWalkerPeaked-v0:
  <<: *mujoco-walker
SimpleWalkerTerminate-v0:
  <<: *mujoco-walker

SimpleAntDiverse-v0:
  <<: *mujoco-defaults
SimpleAntPeaked-v0:
  <<: *mujoco-defaults
SimpleAntTerminate-v0:
  <<: *mujoco-defaults
