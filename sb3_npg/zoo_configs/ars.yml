# sb3-contrib ARS (Augmented Random Search, Mania et al. 2018) with a linear policy: a peer of NPG in the race on
# the clock (`python -m sb3_npg.experiments run peers`), rl-baselines3-zoo hyperparameters keyed by gymnasium v5 ids,
# for the three tasks of that race only.
# Use: sb3-npg zoo train --algo ars --env Hopper-v5 -conf ars.yml
#
# Where the values come from: rl-baselines3-zoo 2.9.2's own hyperparams/ars.yml, its tuned MuJoCo v4 entries
# (Hopper, HalfCheetah, Walker2d) rekeyed to v5 ids, values unchanged, because rl-zoo's file has v4 keys only and a
# v5 id silently falls back to its `default` entry.
#
# Expected return: no target of its own here; the peers race measures each against the paper's thresholds on the
# same training clock as NPG.

Hopper-v5:
  n_envs: 1
  policy: 'LinearPolicy'
  n_timesteps: !!float 7e6
  learning_rate: !!float 0.01
  delta_std: !!float 0.025
  n_delta: 8
  n_top: 4
  alive_bonus_offset: -1
  normalize: "dict(norm_obs=True, norm_reward=False)"

HalfCheetah-v5:
  n_envs: 1
  policy: 'LinearPolicy'
  n_timesteps: !!float 1.25e7
  learning_rate: !!float 0.02
  delta_std: !!float 0.03
  n_delta: 32
  n_top: 4
  alive_bonus_offset: 0
  normalize: "dict(norm_obs=True, norm_reward=False)"

Walker2d-v5:
  n_envs: 1
  policy: 'LinearPolicy'
  n_timesteps: !!float 7.5e7
  learning_rate: !!float 0.03
  delta_std: !!float 0.025
  n_delta: 40
  n_top: 30
  alive_bonus_offset: -1
  normalize: "dict(norm_obs=True, norm_reward=False)"
