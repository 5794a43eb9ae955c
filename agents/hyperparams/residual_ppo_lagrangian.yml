# Residual PPO-Lagrangian on the tuned LQR+ff (agents.learners.residual, issue 12), rl-zoo3
# layout.  The learner's action is a correction r; the env gets clip(u_LQR+ff(obs) + s r).
# PPO keys as agents/hyperparams/ppo.yml (the same budget as plain PPO: 200k steps, 16 envs
# x 256 steps per rollout) except log_std_init = -2 (exploration std 0.14 of the action
# range around the baseline instead of 0.37: the first policy is the baseline, whose risk
# an exploring std of 0.37 would raise).  The constraint (agents.learners.PPOLagrangian):
#
#   budget           d: the largest acceptable P(exceedance in the scored window of an
#                    episode); below the tuned LQR+ff's steady-window P (suite test seeds
#                    with the re-tuned baselines: 0.225 on LimitedTagline; Irregular's 0.040
#                    is below this default: residuals there with d = 0.02 made it worse)
#   cost_start       100 steps = the 50 s start of the suite's headline (steady) window
#   lagrangian_lr    eta of lambda <- max(0, lambda + eta (J_c - d)) per rollout
#   residual_scale   s, the largest correction (normalized action units)
#   residual_base    the base controller: the task's "lqr_ff" (agents/hyperparams/lqr.yml)
#   residual_gains   {R_scale, Qv_scale} of the base (default: the task's tuned gains).
#
# LimitedTagline: the shipped residuals were trained on R x 3, Qv x 0.1 (the first,
#   one-dimensional scan's selection); the 2-D re-tuning of 2026-12-24 selects R x 5,
#   Qv x 0.3.  Retrained on that base (3 seeds, README) they use 4-6 % more thrust than it
#   instead of 17 %, but seed 2's surge exceedance is then worse than the LQR+ff's (0.084
#   against 0.073, paired +0.011 [+0.004, +0.018]); the shipped ones are kept, on their base.
# Mismatch: trained on the nominal plant, where P is ~0, so the tail constraint of
#   ppo_lagrangian_suite.yml (CVaR_0.9 of max|alpha| <= 0.07 rad, eta 10) instead of the
#   exceedance budget; base R x 5, Qv x 0.3, chosen on validation seeds 10000-10255 (256
#   episodes per plant, 3 seeds each) among the tuned LQR+ff (R x 30, Qv x 100; 602-638
#   kN), R x 5 Qv x 0.3 (381-445 kN) and R x 7 Qv x 1 (368-414 kN): worst-plant P 0.016 /
#   0.016 / 0.020-0.023, the tie broken by the lower thrust (README).
#
#   python -m agents.learners residual_ppo_lagrangian OffshoreCraneLimitedTagline-v1 \
#       --seed 0 --out runs/residual_LimitedTagline_s0
OffshoreCraneIrregular-v1: &crane_task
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
  policy_kwargs: "dict(net_arch=dict(pi=[64, 64], vf=[64, 64]), log_std_init=-2.0, ortho_init=True)"
  budget: 0.1
  constraint: episode
  lagrangian_lr: 2.0
  lagrangian_init: 1.0
  cost_window: 32
  cost_start: 100
  residual_scale: 1.0
  residual_base: lqr_ff
OffshoreCraneLimitedTagline-v1:
  <<: *crane_task
  residual_gains: {R_scale: 3.0, Qv_scale: 0.1}
OffshoreCraneMismatch-v1:
  <<: *crane_task
  constraint: cvar
  cvar_level: 0.9
  budget: 0.07
  lagrangian_lr: 10.0
  residual_gains: {R_scale: 5.0, Qv_scale: 0.3}
OffshoreCraneSwell-v1: *crane_task
