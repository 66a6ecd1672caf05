# NPG with a random-Fourier-feature (RBF) policy (Rajeswaran et al. 2017), rl-baselines3-zoo hyperparameters keyed
# by gymnasium v5 ids and by the simplepol_envs tasks.
# Use: sb3-npg-zoo train --algo npg --env SimpleHopperDiverse-v0 -conf zoo_configs/npg_rff.yml -tb runs
#
# Where the values come from:
# - delta 0.05, gae_lambda 0.97, 500 features ("up to 500" in the paper; the bandwidth nu is estimated from the
#   first batch of observations, as the paper's "mean pairwise distance" rule): the paper. gamma 0.995, 10 CG steps,
#   damping 1e-4, log_std_init 0: the authors' public follow-up code (mjrl, github.com/aravindr93/mjrl). Ant-v5
#   uses 1000 features, Humanoid-v5 delta 0.1 and Walker2d-v5 20 value-fit epochs (measured, below).
# - normalize: observations only (VecNormalize norm_obs, no reward normalization), so that one bandwidth fits every
#   observation dimension.
# - n_envs * n_steps = 4096 samples per iteration (measured on Swimmer, HalfCheetah and Walker2d, below), 6144 for
#   Hopper (below), 10k for Ant and 1250 for Humanoid (below), 20k for the Simple Ant tasks (not tuned), 16384 for
#   the Simple Hopper and Walker tasks (below).
# - n_timesteps (except Hopper-v5 and Swimmer-v5: 1M, from our runs below): the paper's Table 2 episodes-to-threshold for the RBF policy times 1000 steps (an upper bound for
#   tasks with termination), rounded up. The Simple*-v0 tasks: the budgets measured below (Hopper 2M, Walker 4M,
#   Ant 4M; Swimmer: its stock counterpart's); the paper gives no numbers there.
#
# Expected return of the stochastic policy at the end of the budget (paper Table 1, Gym-v1, 3 seeds; v5 differs
# slightly): Swimmer 361, Hopper 3590, HalfCheetah 6477, Walker2d 5631, Ant 4297, Humanoid 6237. Simple*-v0: the
# paper reports curves only; no target. Measured with these files: docs/results/README.md.

# Hopper-v5 samples 6144 per iteration (the shared settings below keep 4096 for the entries that inherit them).
# Runner race, mean action every 30k steps, 10 episodes, 600k steps, seeds 0-2: the threshold 3120 after 492k, 369k
# and 399k steps, and no later evaluation under 80% of it (98%, 80%, 97%). With 4096 samples the threshold came
# sooner (a median 250k steps against TRPO's 175k, benchmarks/sample_efficiency.py) but a later evaluation fell to
# 57% of it; TRPO's gamma 0.99 / lambda 0.95, log_std_init -0.5, 2048-sample iterations and a line search did not
# help either way. See docs/results.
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

# Swimmer-v5: gamma 0.9999, as with the linear policy (with 0.995 NPG-linear stalled near 35 after 500k steps, seed
# 0: the swimmer's reward arrives slowly); the race uses npg_linear.yml's entry for this task.
Swimmer-v5: &rff-swimmer
  <<: *rff-defaults
  n_timesteps: !!float 1e6
  gamma: 0.9999

# HalfCheetah-v5 starts with log-std -1 (std 0.37), as the Ant: at log-std 0 the control cost of the exploration
# noise (0.1 |a|^2 over 6 joints, about 0.35 per step) outweighs what a still-random gait earns forward, and the mean
# action stayed near 0 for the first 150k steps. 1M steps, seeds 0-2, mean action every 50k steps (the runner's
# race, 10 episodes): the threshold 3430 after 319k steps on every seed, best 4739 / 4635 / 5267 (log-std 0: 1 of 3
# seeds, best 2264 / 2319 / 3862). See docs/results.
HalfCheetah-v5:
  <<: *rff-defaults
  n_timesteps: !!float 6e6
  policy_kwargs: "dict(n_features=500, log_std_init=-1.0)"

# Walker2d-v5 fits its value function 20 epochs per iteration (TRPO's n_critic_updates in rl-zoo; NPG's default 5):
# best 4792, 4214, 4801, 4932, 3902 in 1M steps (seeds 0-4, mean action every 50k steps, the runner's race, one
# machine), against 5078, 3987, 3032, 3564, 3890 with 5 epochs: the worst seed 3032 -> 3902, the median 3890 -> 4792,
# the paper's threshold 4390 on 3 of 5 seeds against 1. With 5 epochs on a CPU with AVX-512 (mujoco 4.2.0) seeds
# 0-2 reached 3689, 4119, 4197. Neither log-std -1, delta 0.1, 2048, 6144 or 8192 samples per iteration, 6144 with
# log-std -0.5 nor 1000 features lifted the slow seeds as far. See docs/results.
Walker2d-v5:
  <<: *rff-defaults
  n_timesteps: !!float 2.6e7
  n_critic_updates: 20

# Humanoid-v5 with TRPO's gamma 0.99 / GAE lambda 0.95 (as the Ant), log-std -1.9 (std 0.15, 0.37 of the +-0.4 action
# half-range), 1250-sample iterations and delta 0.1: best 1903, 5514, 4427, 1915, 5517 in 1M steps (seeds 0-4, mean
# action, the runner's race, a CPU with AVX-512); with delta 0.05 on the same machine 4415, 808, 5544, 952, 1413, and on
# another 992, 1372, 2533 (seeds 0-2; with delta 0.1 there 1879, 4839, 1232). With delta 0.05 and 2500 samples
# 2354, 1006, 804, with 5000 834, 710, 1173, with 10k 855, 596, 764, with 20k 727, 680, 582; 625 samples 856 (seed 1);
# the linear policy 573 (npg_linear.yml, seed 0). Trained on with delta 0.05: the paper's threshold 5280 at 1.5M steps /
# 8,604 episodes (seed 2) and 1.75M / 11,500 (seed 0; the paper's linear policy: 79,800), best 7043 at 6M (seed 2, the
# shipped RFF policy) and 6796 at 4M (seed 0), above the paper's 6440 / 6849. With delta 0.1: 5280 at 2M / 11,009
# episodes and 5637 at 3M (seed 0).
Humanoid-v5:
  <<: *rff-defaults
  n_timesteps: !!float 1e8
  n_steps: 1250
  gamma: 0.99
  gae_lambda: 0.95
  delta: 0.1
  policy_kwargs: "dict(n_features=500, log_std_init=-1.9)"

# Ant-v5 starts with a small std: at log-std 0 the expected control cost of the exploration noise (0.5 E|a|^2, about
# 2.1 per step) exceeds the survival bonus (1 per step), so ending episodes early paid and the mean-action return
# fell to 7 after 1M steps (seed 0); from log-std -1 it reached 1489-1597 after 1M steps. TRPO's gamma 0.99 / GAE
# lambda 0.95 (lower-variance advantages; the gradients of a batch's halves hardly agreed with 0.995 / 0.97): 2029,
# 1955, 2017 after 1M steps with 20k-sample iterations (seeds 0-2, the runner's race: best mean-action evaluation
# every 50k steps); with 10k-sample iterations 2272, 2197, 2180; with 10k and log-std -1.5 (std 0.22) 2526, 2645,
# 2474; log-std -2 2626, 2698, 2997; log-std -2.5 (std 0.08) 2855, 2772, 2794; log-std -2.5 with 1000 features
# 2850, 2830, 2922. The env observes its 27 positions and velocities without the 78 contact-force entries
# (include_cfrc_ext_in_observation=False, as Ant-v4's default; Gym's Ant-v3 under MuJoCo 2, where Tianshou's
# figures come from, observed them as zeros): 3071, 2928, 2912, and on fresh seeds 3, 4 3089, 3100 against 2757,
# 2856 with the forces (this entry; the paper's threshold 3580 not reached, its RBF budget is 30,000 episodes).
# 4096- and 5000-sample iterations, delta 0.1 (2742, 2936, 2786), 2000 features (seed 1: 2792) and 15 or 25 CG
# steps did no better. Commands in docs/results/README.md.
Ant-v5:
  <<: *rff-defaults
  n_timesteps: !!float 3e7
  n_steps: 10000
  gamma: 0.99
  gae_lambda: 0.95
  env_kwargs:
    include_cfrc_ext_in_observation: false
  policy_kwargs: "dict(n_features=1000, log_std_init=-2.5)"

# === simplepol_envs (paper Section 4) ===
# The Simple Swimmers with the linear entry's batch and budget (16384-sample iterations, 3M steps; see
# npg_linear.yml: with 4096 samples the Diverse swimmer had not learned after 1M steps). Before: the stock
# Swimmer's 4096 samples and 1M steps, never run with this policy. Measured at 3M steps, seeds 0-2: the Diverse
# swimmer (training return 262 +- 11) turns back after every heading change up to +-pi/2 and travels farther than
# the Peaked one after every turn (by 0.8-6.8 m). See docs/results/README.md.
SimpleSwimmerDiverse-v0: &rff-simple-swimmer
  <<: *rff-swimmer
  n_steps: 16384
  n_timesteps: !!float 3e6
SimpleSwimmerPeaked-v0:
  <<: *rff-simple-swimmer

# The Simple Hopper tasks have no termination (except Terminate), so an iteration of 4096 samples is 4 episodes: the
# Diverse hopper then learned to get up but to stand still (0.07 m/s from standing, 1M steps, seed 0). With 16384
# samples per iteration it got up from 100% of lying starts and moved at 1.05 m/s (same budget and seed). At 2M
# steps, seeds 0, 1, 2 (mean actions, 20 lying and 20 standing starts): up within 2 s in 100%, 100%, 85%; speed from
# standing 1.68, 0.91, 1.00 m/s. See docs/results/README.md.
SimpleHopperDiverse-v0: &rff-simple-hopper
  <<: *rff-defaults
  n_timesteps: !!float 2e6
  n_steps: 16384
SimpleHopperPeaked-v0:
  <<: *rff-simple-hopper
SimpleHopperTerminate-v0:
  <<: *rff-simple-hopper

# The Simple Walker tasks with 16384-sample iterations, as the Simple Hopper. At 4M steps, seeds 0, 1, 2 (mean
# actions, 20 lying and 20 standing starts): the Diverse walker got up within 2 s in 90%, 95%, 95% of the lying
# starts and then walked at 1.28, 1.60, 1.17 m/s (1.42, 1.73, 1.20 m/s from standing); at 1.5M steps (seed 0) it got
# up but stood still. The Terminate walker (seed 0) runs at about 4.6 m/s with the same budget. See
# docs/results/README.md.
SimpleWalkerDiverse-v0: &rff-simple-walker
  <<: *rff-defaults
  n_timesteps: !!float 4e6
  n_steps: 16384
SimpleWalkerPeaked-v0:
  <<: *rff-simple-walker
SimpleWalkerTerminate-v0:
  <<: *rff-simple-walker

# The Simple Ant tasks: 20k-sample iterations and 4M steps (before: 30M, the stock Ant's, never run). At 4M steps,
# seeds 0, 1, 2 (mean actions): from random start headings the Diverse ant walks 143, 162, 153 m along +x in 50 s,
# and after its body is turned by +-pi/2 at 2 s it turns back and goes on (28 of 30 episodes as far as unturned).
# Log-std 0 is kept: the Diverse and Peaked tasks have no survival bonus for the exploration noise's control cost to
# outweigh (Ant-v5, above). See docs/results/README.md.
SimpleAntDiverse-v0: &rff-simple-ant
  <<: *rff-defaults
  n_steps: 20000
  n_timesteps: !!float 4e6
SimpleAntPeaked-v0:
  <<: *rff-simple-ant
SimpleAntTerminate-v0:
  <<: *rff-simple-ant
