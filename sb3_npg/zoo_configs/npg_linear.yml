# NPG with a linear policy (Rajeswaran et al. 2017), rl-baselines3-zoo hyperparameters keyed by gymnasium v5 ids
# and by the simplepol_envs tasks. Use: sb3-npg-zoo train --algo npg --env Hopper-v5 -conf zoo_configs/npg_linear.yml
#
# Where the values come from:
# - delta 0.05, gae_lambda 0.97: the paper (same values on every task); gamma 0.995, 10 CG steps, damping 1e-4,
#   log_std_init 0: the authors' public follow-up code (mjrl, github.com/aravindr93/mjrl). The value function is NPG's
#   default MLP, fitted on the previous iteration's data as in the paper.
# - normalize: observations only (VecNormalize norm_obs, no reward normalization), as rl-zoo does for MuJoCo and as
#   ARS found essential for linear policies; the policy then sees standardized observations.
# - n_envs * n_steps = 4096 samples per iteration (measured on Hopper and Swimmer, below), 20k for Walker2d, Ant
#   and Humanoid (not measured).
# - n_timesteps (except Hopper-v5 and Swimmer-v5: 1M, from our runs below): the paper's Table 2 episodes-to-threshold for the linear policy times 1000 steps (an upper bound:
#   Hopper, Walker2d, Ant and Humanoid episodes end early when the robot falls), rounded up. The Simple*-v0 tasks
#   (no termination, paper Section 4): the budgets measured below (Swimmer 3M, Hopper 2M, Walker 4M, Ant 4M); the
#   paper gives no numbers there.
#
# Expected return of the stochastic policy at the end of the budget (paper Table 1, Gym-v1, 3 seeds; v5 differs
# slightly): Swimmer 362, Hopper 3466, HalfCheetah 3810, Walker2d 4881, Ant 3980, Humanoid 5873. Simple*-v0: the
# paper reports curves only; no target. Measured with these files: docs/results/README.md.

# Measured (benchmarks/sample_efficiency.py, seed 0, mean-action evaluation every 25k steps): NPG-linear
# reached Hopper-v5's threshold 3120 after 225k steps (1692 episodes) with n_steps 4096, and Swimmer-v5's
# threshold 325 after 325k steps (325 episodes) with n_steps 4096 and gamma 0.9999 (gamma 0.995 stalled
# near 35 after 500k steps: the swimmer's reward arrives slowly).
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

Swimmer-v5: &npg-swimmer
  <<: *npg-defaults
  n_timesteps: !!float 1e6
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

# Humanoid-v5 measured for 750k steps only (seed 0, mean-action evaluation every 50k steps): the return stayed at
# 300-410 (falls after 60-85 steps) against the threshold 5280; the budget below (the paper's) is untested here.
# Ant-v5: not measured with the linear policy; the RFF policy needed log_std_init -1 there (see npg_rff.yml).
Humanoid-v5:
  <<: *npg-large
  n_timesteps: !!float 8e7

# === simplepol_envs (paper Section 4): Diverse = wide starting states, Peaked = stock ones, no termination;
# Terminate = stock starting states, healthy termination and the stock survival bonus ===
# The Simple Swimmers start with a random heading (Diverse), so a 4096-sample iteration (4 episodes) averages over
# too few headings: with it the Diverse swimmer had not learned after 1M steps (training return -106, seeds 0-2).
# With 16384 samples and 3M steps (seeds 0-2) it reached a training return of 257 +- 15 and turned back after
# every heading change up to +-pi/2 (at least 85% of its unturned distance, every seed). See docs/results/README.md.
SimpleSwimmerDiverse-v0: &npg-simple-swimmer
  <<: *npg-swimmer
  n_steps: 16384
  n_timesteps: !!float 3e6
SimpleSwimmerPeaked-v0:
  <<: *npg-simple-swimmer

# The Simple Hopper tasks with the RFF entry's batch and budget (16384-sample iterations, 2M steps; see npg_rff.yml),
# so that Figure 5's linear and RBF policies are compared at the same samples (before: 4096 samples and 14M steps,
# never run). At 2M steps, seeds 0, 1, 2 (mean actions, 20 lying and 20 standing starts): the Diverse hopper got up
# within 2 s in 95%, 90%, 100% of the lying starts and moved at 1.15, 1.14, 0.87 m/s from standing (RFF: 1.68, 0.91,
# 1.00). See docs/results/README.md.
SimpleHopperDiverse-v0: &npg-simple-hopper
  <<: *npg-defaults
  n_steps: 16384
  n_timesteps: !!float 2e6
SimpleHopperPeaked-v0:
  <<: *npg-simple-hopper
SimpleHopperTerminate-v0:
  <<: *npg-simple-hopper

# The Simple Walker tasks with the RFF entry's batch and budget (16384-sample iterations, 4M steps; see
# npg_rff.yml), so that the policies of Figure 4a (linear, RFF, MLP) are compared at the same samples. Before: the
# stock Walker2d's 20000 samples and 37M steps, never run. Measured (3 seeds, mean actions): the Diverse walkers get
# up within 2 s from 100%, 85%, 100% of lying starts and then walk at 1.82, 0.33, 2.13 m/s from standing (seed 1
# fails: training return -1084). See docs/results/README.md.
SimpleWalkerDiverse-v0: &npg-simple-walker
  <<: *npg-defaults
  n_steps: 16384
  n_timesteps: !!float 4e6
SimpleWalkerPeaked-v0:
  <<: *npg-simple-walker
SimpleWalkerTerminate-v0:
  <<: *npg-simple-walker

# The Simple Ant tasks: 4M steps (before: 40M, the stock Ant's, never run). At 4M steps (seed 0, mean actions) the
# Diverse ant walks 139 m along +x in 50 s from the nominal heading, 9 of 10 random start headings as far, and after
# a +-pi/2 turn at 2 s it turns back (123-141 m, 10 of 10 episodes). See docs/results/README.md.
SimpleAntDiverse-v0: &npg-simple-ant
  <<: *npg-large
  n_timesteps: !!float 4e6
SimpleAntPeaked-v0:
  <<: *npg-simple-ant
SimpleAntTerminate-v0:
  <<: *npg-simple-ant
