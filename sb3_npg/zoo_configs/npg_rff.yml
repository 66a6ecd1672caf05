# NPG with a random-Fourier-feature (RBF) policy (Rajeswaran et al. 2017), rl-baselines3-zoo hyperparameters keyed
# by gymnasium v5 ids and by the simplepol_envs tasks.
# Use: sb3-npg zoo train --algo npg --env SimpleHopperDiverse-v0 -conf npg_rff.yml -tb runs
#
# Where the values come from:
# - delta 0.05, gae_lambda 0.97, 500 features ("up to 500" in the paper; the bandwidth nu is estimated from the
#   first batch of observations, as the paper's "mean pairwise distance" rule): the paper. gamma 0.995, 10 CG steps,
#   damping 1e-4, log_std_init 0: the authors' public follow-up code (mjrl, github.com/aravindr93/mjrl). The
#   entries that leave these say why below.
# - normalize: observations only (VecNormalize norm_obs, no reward normalization), so that one bandwidth fits every
#   observation dimension.
# - n_envs * n_steps: 4096 samples per iteration unless an entry says otherwise (measured).
# - n_timesteps: the paper's Table 2 episodes-to-threshold for the RBF policy times 1000 steps, rounded up, except
#   Hopper-v5 and Swimmer-v5 (1M, measured) and the Simple*-v0 tasks (measured budgets; the paper gives none).
#
# Expected return of the stochastic policy at the end of the budget: the paper's Table 1 (Gym-v1; v5 differs
# slightly). Simple*-v0: the paper reports curves only. Measured with these files: docs/results/index.md.

# 6144 samples per iteration: the threshold within 500k steps on every seed, and held after.
# See docs/results/hopper_6144.md.
Hopper-v5:
  <<: &rff-defaults
    n_timesteps: !!float 1e6
    policy: 'RFFPolicy'
    n_envs: 1
    n_steps: 4096
    gamma: 0.995
    gae_lambda: 0.97
    delta: 0.05
    cg_max_steps: 10
    cg_damping: !!float 1e-4
    normalize: "{'norm_obs': True, 'norm_reward': False}"
    policy_kwargs: "dict(n_features=500, log_std_init=0.0)"
  n_steps: 6144

# gamma 0.9999, as the linear entry: with 0.995 the linear policy stalled (the reward arrives slowly).
# See docs/results/race.md.
Swimmer-v5: &rff-swimmer
  <<: *rff-defaults
  n_timesteps: !!float 1e6
  gamma: 0.9999

# log-std -1: at 0 the exploration noise's control cost outweighed what a random gait earns. delta 0.2: the best of
# three candidates screened on the two worst seeds, then run on ten, all to 1M steps (the full budget is untested
# with it). See docs/results/halfcheetah_1m.md and docs/results/ten_seeds.md.
HalfCheetah-v5:
  <<: *rff-defaults
  n_timesteps: !!float 6e6
  delta: 0.2
  policy_kwargs: "dict(n_features=500, log_std_init=-1.0)"

# 20 value-fit epochs per iteration (TRPO's in rl-zoo): they raised the worst of 5 seeds at 1M steps.
# See docs/results/tianshou.md.
Walker2d-v5:
  <<: *rff-defaults
  n_timesteps: !!float 2.6e7
  n_critic_updates: 20

# gamma 0.99 / lambda 0.95, log-std -1.9, 1250 samples and delta 0.1: each raised the worst seed at 1M steps.
# See docs/results/tianshou.md.
Humanoid-v5:
  <<: *rff-defaults
  n_timesteps: !!float 1e8
  n_steps: 1250
  gamma: 0.99
  gae_lambda: 0.95
  delta: 0.1
  policy_kwargs: "dict(n_features=500, log_std_init=-1.9)"

# gamma 0.99 / lambda 0.95, 10k samples, log-std -2.5, 1000 features, no contact forces observed: each measured.
# delta 0.2: the better of two candidates (0.1, 0.2), each run on ten seeds to 1M steps (the full budget is
# untested with it). See docs/results/tianshou.md and docs/results/ten_seeds.md.
Ant-v5:
  <<: *rff-defaults
  n_timesteps: !!float 3e7
  n_steps: 10000
  gamma: 0.99
  gae_lambda: 0.95
  delta: 0.2
  env_kwargs:
    include_cfrc_ext_in_observation: false
  policy_kwargs: "dict(n_features=1000, log_std_init=-2.5)"

# === simplepol_envs (paper Section 4): the Hopper, the Walker and the Ant train with NPG's own defaults, so that
# this file and `NPG("RFFPolicy", env_id)` train the same policy (gamma 0.99, lambda 0.95, delta 0.1, 16384 samples,
# the policy's own observation normalization); their entries set only the policy and the budget.
SimpleHopperDiverse-v0: &rff-simple-hopper
  policy: 'RFFPolicy'
  n_timesteps: !!float 2e6
SimpleHopperPeaked-v0:
  <<: *rff-simple-hopper
SimpleHopperTerminate-v0:
  <<: *rff-simple-hopper

SimpleWalkerDiverse-v0: &rff-simple-walker
  policy: 'RFFPolicy'
  n_timesteps: !!float 4e6
SimpleWalkerPeaked-v0:
  <<: *rff-simple-walker
SimpleWalkerTerminate-v0:
  <<: *rff-simple-walker

SimpleAntDiverse-v0: &rff-simple-ant
  policy: 'RFFPolicy'
  n_timesteps: !!float 4e6
SimpleAntPeaked-v0:
  <<: *rff-simple-ant
SimpleAntTerminate-v0:
  <<: *rff-simple-ant

# The Swimmer keeps its measured entry: NPG's defaults left the Diverse swimmer flailing (gamma 0.99; see
# docs/results/one_answer.md).
SimpleSwimmerDiverse-v0: &rff-simple-swimmer
  <<: *rff-swimmer
  n_steps: 16384
  n_timesteps: !!float 3e6
SimpleSwimmerPeaked-v0:
  <<: *rff-simple-swimmer
