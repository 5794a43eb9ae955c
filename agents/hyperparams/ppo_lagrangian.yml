# PPO-Lagrangian (agents.learners.PPOLagrangian, issue 12) per environment id, rl-zoo3
# layout: the PPO keys are those of agents/hyperparams/ppo.yml for the suite tasks (the same
# budget as plain PPO: 200k steps, 16 envs x 256 steps per rollout), plus the constraint:
#
#   budget           d in (0, 1]: the largest acceptable P(exceedance in an episode)
#   constraint       "episode" (P of any info["cost"] in the episode) or "rate" (cost rate)
#   lagrangian_lr    eta of the dual ascent lambda <- max(0, lambda + eta (J_c - d)), per
#                    rollout; with J_c - d ~ 0.2 the multiplier grows by ~0.4 per rollout
#   lagrangian_init  lambda at the start
#   cost_window      finished episodes behind the estimate of J_c (16 envs x 800-step
#                    episodes: ~5 episodes finish per rollout, so 32 span ~6 rollouts)
#   cost_start       steps per episode whose costs do not count: 100 = the 50 s start of
#                    the suite's headline (steady) window, so J_c is the headline P
#
# budget 0.15: below the tuned LQR+ff's steady-window P = 0.236 (suite measurement with the
# first baselines; the re-tuned LQR+ff of 2026-12-24 scores 0.225).
#
#   offshore-gym / python: agents.learners.train_learner("ppo_lagrangian",
#       "OffshoreCraneLimitedTagline-v1", seed=0, out_dir="runs/ppo_lagrangian_s0")
#   rl-zoo3: python -m rl_zoo3.train --algo ppo_lagrangian --env OffshoreCraneLimitedTagline-v1 \
#       --gym-packages offshore_gym --conf-file agents/hyperparams/ppo_lagrangian.yml
#   (after rl_zoo3.ALGOS["ppo_lagrangian"] = agents.learners.PPOLagrangian)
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
  policy_kwargs: "dict(net_arch=dict(pi=[64, 64], vf=[64, 64]), log_std_init=-1.0, ortho_init=True)"
  budget: 0.15
  constraint: episode
  lagrangian_lr: 2.0
  lagrangian_init: 1.0
  cost_window: 32
  cost_start: 100
OffshoreCraneIrregular-v1: *crane_task
# Mismatch: the nominal plant in the task's sea, as the plain PPOs of the suite (the CVaR
# learner's entry is in ppo_lagrangian_suite.yml)
OffshoreCraneMismatch-v1: *crane_task
OffshoreCrane-v0: *crane_task
