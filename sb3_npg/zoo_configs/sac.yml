# Stable-Baselines3 SAC with an MLP policy: the sample-efficiency peer of NPG in the race on the clock
# (`python -m sb3_npg.experiments run peers`), rl-baselines3-zoo hyperparameters keyed by gymnasium v5 ids, for the
# three tasks of that race only.
# Use: sb3-npg zoo train --algo sac --env Hopper-v5 -conf sac.yml
#
# Where the values come from: rl-baselines3-zoo 2.9.2's own hyperparams/sac.yml, its MuJoCo v4 entries (Hopper,
# HalfCheetah, Walker2d: its `&mujoco-defaults`, SB3's SAC defaults with 10000 random steps first) rekeyed to v5
# ids, values unchanged, because rl-zoo's file has v4 keys only and a v5 id silently falls back to its `default`
# entry.
#
# Expected return: no target of its own here; the peers race measures each against the paper's thresholds on the
# same training clock as NPG.

HalfCheetah-v5: &mujoco-defaults
  n_timesteps: !!float 1e6
  policy: 'MlpPolicy'
  learning_starts: 10000

Hopper-v5:
  <<: *mujoco-defaults

Walker2d-v5:
  <<: *mujoco-defaults
