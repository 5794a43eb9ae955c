# Residual PPO-Lagrangian on the tuned LQR+ff (agents.learners.residual, issue 12), rl-zoo3
# layout.  The learner's action is a correction r; the env gets clip(u_LQR+ff(obs) + s r).
# PPO keys as agents/hyperparams/ppo.yml (the same budget as plain PPO: 200k steps, 16 envs
# x 256 steps per rollout) except log_std_init = -2 (exploration std 0.14 of the action
# range around the baseline instead of 0.37: the first policy is the baseline, whose risk
# an exploring std of 0.37 would raise).  The constraint (agents.learners.PPOLagrangian):
#
#   budget           d: the largest acceptable P(exceedance in the scored window of an
#                    episode); below the tuned LQR+ff's steady-window P (suite: 0.236 on
#                    LimitedTagline, 0.195 on Irregular, 0.385 on Mismatch's worst plant)
#   cost_start       100 steps = the 50 s start of the suite's headline (steady) window
#   lagrangian_lr    eta of lambda <- max(0, lambda + eta (J_c - d)) per rollout
#   residual_scale   s, the largest correction (normalized action units)
#   residual_base    the base controller: the task's tuned "lqr_ff" (agents/hyperparams/lqr.yml)
#
#   python -m agents.learners residual_ppo_lagrangian OffshoreCraneLimitedTagline-v1 \
#       --seed 0 --out runs/residual_LimitedTagline_s0
OffshoreCraneLimitedTagline-v1: &crane_task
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
OffshoreCraneIrregular-v1: *crane_task
OffshoreCraneMismatch-v1: *crane_task
OffshoreCraneSwell-v1: *crane_task
