"""Risk-aware learners on stable-baselines3 (issue 12).

* :class:`PPOLagrangian` -- PPO with a Lagrangian constraint on the episode exceedance
  probability or the cost rate (Ray, Achiam & Amodei 2019);
* :func:`train_learner` -- zoo-style YAML training with a JSON record beside the model;
* :func:`load_policy` -- a shipped policy checked against the env id it was trained for.
"""

from agents.learners.lagrangian import CONSTRAINTS, CostPenaltyVecEnv, PPOLagrangian, check_budget
from agents.learners.residual import ResidualPolicy, ResidualVecEnv, base_controller
from agents.learners.train import ALGOS, RESIDUAL_ALGOS, load_policy, train_learner

__all__ = ["ALGOS", "CONSTRAINTS", "CostPenaltyVecEnv", "PPOLagrangian", "RESIDUAL_ALGOS",
           "ResidualPolicy", "ResidualVecEnv", "base_controller", "check_budget",
           "load_policy", "train_learner"]
