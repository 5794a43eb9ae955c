# PPO-Lagrangian from scratch (agents.learners.PPOLagrangian, issue 12) on the suite tasks
# where plain PPO wins over the tuned LQR+ff, rl-zoo3 layout.  The PPO keys are those of
# agents/hyperparams/ppo.yml (the same budget as plain PPO: 200k steps, 16 envs x 256 steps
# per rollout, log_std_init -1); the constraint counts from cost_start = 100 steps (the 50 s
# start of the suite's steady headline window; train_learner honours it since the fix of
# issue 12).  Keys: see agents/hyperparams/ppo_lagrangian.yml.
#
# Irregular: CVaR_0.9 of max|alpha| over the steady window <= 0.10 rad (suite CVaR_0.95:
#   best plain PPO seed 0.129, LQR+ff 0.175).  The exceedance-probability constraint
#   (budget 0.05, eta 2) gave P = 0.091 on seed 0 (eta 0.5, lambda_0 = 0: 0.150): while
#   nearly every training episode exceeds (J_c ~ 1 for ~170k steps) the indicator cost
#   carries no gradient, CVaR of max|alpha| decreases with every smaller swing.
#   With this CVaR entry seeds 0/1/2 gave P = 0.038 / 0.544 / 0.155 (1024 episodes; best
#   plain PPO 0.077): not a win over 3 seeds, not shipped.
# Mismatch: trained on the nominal plant, where P is ~0 for every controller (suite:
#   LQR+ff 0.000, PPO 0.008-0.021), so an exceedance budget sees no signal; instead the
#   tail constraint CVaR_0.9 of max|alpha| over the steady window <= 0.07 rad (suite nominal
#   CVaR_0.95: PPO s1 0.082, s0 0.092, s2 0.106 -- the same order as their worst-plant P).
#   lagrangian_lr 10 (J_c - d is in rad): with 50, lambda reached 500-670 and seed 1 did
#   not learn (worst-plant P 0.590, 1024 episodes); with 10 it ends at ~100-110 and all
#   three seeds give worst-plant P 0.019-0.033 (1024 paired episodes; shipped as
#   agents/policies/ppo_lagrangian_Mismatch_s{0,1,2}).
#
#   python -c "from agents.learners.train import train_learner; train_learner(
#       'ppo_lagrangian', 'OffshoreCraneMismatch-v1', seed=0, out_dir='runs/x',
#       hyperparams_file='agents/hyperparams/ppo_lagrangian_suite.yml')"
#   Thrust budget (issue 12, not adopted): the extra keys force_budget: 450 (kN, RMS u_T
#   over the steady window of the stochastic training policy; exploration noise is ~300-340
#   kN of it), force_lr: 1.0 bring the worst-plant RMS thrust to 323 / 327 / 338 kN (seeds
#   0/1/2, 1024 test episodes; PPO s2 326 kN, limit 1.1 x 326 = 358), but seed 1 then loses
#   to PPO s1 (P 0.107 against 0.084) and every seed has surge exceedances (P_x 0.001-0.026)
#   where LQR+ff has none.  Chosen on validation seeds 10000.. (256 episodes, seed 0) from
#   force_budget 330 / 360 / 410 / 440 / 450 / 455 / 470 / 500: worst-plant thrust 206 /
#   235 / 286 / 308 / 322 / 342 / 382 / 386 kN, P 0.375 / 0.168 / 0.031 / 0.023 / 0.023 /
#   0.023 / 0.016 / 0.016.  Surge constraints (surge_budget RMS 1.0 m; surge_margin 2.5 m
#   hinge; surge_cvar_budget 4 m) did not lower the surge tail (or broke learning: P = 1).
OffshoreCraneIrregular-v1:
  n_envs: 16
  n_timesteps: !!float 2e5
  policy: 'MlpPolicy'
  env_wrapper:
    - offshore_gym.integrations.wrappers.ScaleObservation
  n_steps: 256
  batch_size: 256
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: !!float 3e-4
  ent_coef: 0.0
  clip_range: 0.2
  n_epochs: 10
  max_grad_norm: 0.5
  vf_coef: 0.5
  policy_kwargs: "dict(net_arch=dict(pi=[64, 64], vf=[64, 64]), log_std_init=-1.0, ortho_init=True)"
  budget: 0.10
  constraint: cvar
  cvar_level: 0.9
  lagrangian_lr: 50.0
  lagrangian_init: 1.0
  cost_window: 32
  cost_start: 100
OffshoreCraneMismatch-v1:
  n_envs: 16
  n_timesteps: !!float 2e5
  policy: 'MlpPolicy'
  env_wrapper:
    - offshore_gym.integrations.wrappers.ScaleObservation
  n_steps: 256
  batch_size: 256
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: !!float 3e-4
  ent_coef: 0.0
  clip_range: 0.2
  n_epochs: 10
  max_grad_norm: 0.5
  vf_coef: 0.5
  policy_kwargs: "dict(net_arch=dict(pi=[64, 64], vf=[64, 64]), log_std_init=-1.0, ortho_init=True)"
  budget: 0.07
  constraint: cvar
  cvar_level: 0.9
  lagrangian_lr: 10.0
  lagrangian_init: 1.0
  cost_window: 32
  cost_start: 100
