# NPG with a linear policy (Rajeswaran et al. 2017), rl-baselines3-zoo hyperparameters keyed by gymnasium v5 ids
# and by the simplepol_envs tasks. Use: sb3-npg zoo train --algo npg --env Hopper-v5 -conf npg_linear.yml
#
# Where the values come from:
# - delta 0.05, gae_lambda 0.97: the paper (same values on every task); gamma 0.995, 10 CG steps, damping 1e-4,
#   log_std_init 0: the authors' public follow-up code (mjrl, github.com/aravindr93/mjrl). The value function is NPG's
#   default MLP, fitted on the previous iteration's data as in the paper.
# - normalize: observations only (VecNormalize norm_obs, no reward normalization), as rl-zoo does for MuJoCo and as
#   ARS found essential for linear policies; the policy then sees standardized observations.
# - n_envs * n_steps: 4096 samples per iteration (measured on Hopper), 20k for Walker2d, Ant and Humanoid (not
#   measured), 16384 for Swimmer-v5 and the Simple*-v0 tasks (measured).
# - n_timesteps: the paper's Table 2 episodes-to-threshold for the linear policy times 1000 steps, rounded up, except
#   Hopper-v5 and Swimmer-v5 (1M, measured) and the Simple*-v0 tasks (measured budgets; the paper gives none).
#
# Expected return of the stochastic policy at the end of the budget: the paper's Table 1 (Gym-v1; v5 differs
# slightly). Simple*-v0: the paper reports curves only. Measured with these files: docs/results/index.md.

# 4096 samples per iteration: enough for the linear policy to reach the paper's Hopper-v5 threshold within 1M steps.
# See docs/results/race.md.
Hopper-v5: &npg-defaults
  n_timesteps: !!float 1e6
  policy: 'LinearPolicy'
  n_envs: 1
  n_steps: 4096
  gamma: 0.995
  gae_lambda: 0.97
  delta: 0.05
  cg_max_steps: 10
  cg_damping: !!float 1e-4
  normalize: "{'norm_obs': True, 'norm_reward': False}"
  policy_kwargs: "dict(log_std_init=0.0)"

# gamma 0.9999: with 0.995 the linear policy stalled (the reward arrives slowly). 16384 samples per iteration: the
# best of three candidates screened on the two worst of ten seeds, then run on ten; with 4096 three seeds of ten
# did not swim. See docs/results/race.md and docs/results/ten_seeds.md.
Swimmer-v5: &npg-swimmer
  <<: *npg-defaults
  n_timesteps: !!float 1e6
  n_steps: 16384
  gamma: 0.9999

HalfCheetah-v5:
  <<: *npg-defaults
  n_timesteps: !!float 1.2e7

Walker2d-v5: &npg-large
  <<: *npg-defaults
  n_timesteps: !!float 3.7e7
  n_steps: 20000

Ant-v5:
  <<: *npg-large
  n_timesteps: !!float 4e7

# The paper's budget, untested here: 750k steps stayed far below the threshold.
# See docs/results/ant_humanoid_first.md.
Humanoid-v5:
  <<: *npg-large
  n_timesteps: !!float 8e7

# === simplepol_envs (paper Section 4): the Hopper, the Walker and the Ant train with NPG's own defaults, so that
# this file and `NPG("LinearPolicy", env_id)` train the same policy (gamma 0.99, lambda 0.95, delta 0.1, 16384
# samples, the policy's own observation normalization); their entries set only the policy and the budget.
SimpleHopperDiverse-v0: &npg-simple-hopper
  policy: 'LinearPolicy'
  n_timesteps: !!float 2e6
SimpleHopperPeaked-v0:
  <<: *npg-simple-hopper
SimpleHopperTerminate-v0:
  <<: *npg-simple-hopper

SimpleWalkerDiverse-v0: &npg-simple-walker
  policy: 'LinearPolicy'
  n_timesteps: !!float 4e6
SimpleWalkerPeaked-v0:
  <<: *npg-simple-walker
SimpleWalkerTerminate-v0:
  <<: *npg-simple-walker

SimpleAntDiverse-v0: &npg-simple-ant
  policy: 'LinearPolicy'
  n_timesteps: !!float 4e6
SimpleAntPeaked-v0:
  <<: *npg-simple-ant
SimpleAntTerminate-v0:
  <<: *npg-simple-ant

# The Swimmer keeps its measured entry: NPG's defaults left the Diverse swimmer flailing (gamma 0.99; see
# docs/results/one_answer.md).
SimpleSwimmerDiverse-v0: &npg-simple-swimmer
  <<: *npg-swimmer
  n_timesteps: !!float 3e6
SimpleSwimmerPeaked-v0:
  <<: *npg-simple-swimmer
