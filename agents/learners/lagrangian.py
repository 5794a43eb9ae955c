"""PPO with a Lagrangian constraint on the exceedance cost (PPO-Lagrangian).

The constrained problem of Ray, Achiam & Amodei 2019 ("Benchmarking Safe Exploration in Deep
Reinforcement Learning", OpenAI; the PPO-Lagrangian baseline of Safety Gym):

.. math::

    \\max_\\pi J_r(\\pi) \\quad \\text{s.t.} \\quad J_c(\\pi) \\le d, \\qquad
    \\min_{\\lambda \\ge 0} \\max_\\pi \\; J_r(\\pi) - \\lambda (J_c(\\pi) - d),

solved by alternating a PPO step on the Lagrangian with dual ascent on the multiplier,
lambda <- max(0, lambda + eta (J_c - d)), once per rollout.  ``info["cost"]`` of the env is
the safety-gymnasium-style per-step cost (1 where |X - X_eq| > x_c or |alpha| > alpha_c).
Two constraints (``constraint``):

* ``"episode"``: J_c = P(an exceedance in the episode), the per-episode exceedance
  probability.  The per-step cost is 1 at the *first* cost step of an episode and 0
  elsewhere, so its episode sum is exactly the indicator 1{any cost}; J_c is measured as
  the share of the last ``window`` finished episodes with a cost.
* ``"rate"``: J_c = the mean per-step cost (the suite's cost rate), measured over the
  rollout.
* ``"cvar"``: J_c = CVaR_beta of Z = max |alpha| over the scored part of an episode (rad;
  beta = ``cvar_level``), the tail-risk constraint of Chow, Ghavamzadeh, Janson & Pavone
  2017 ("Risk-Constrained Reinforcement Learning with Percentile Risk Criteria", JMLR 18)
  in the Rockafellar & Uryasev 2000 form CVaR_beta(Z) = min_nu nu + E[(Z - nu)^+] /
  (1 - beta).  The per-step cost is the increment of (M_t - nu)^+ / (1 - beta), M_t the
  running max of |alpha| (0 before the scored window): it telescopes to exactly (Z -
  nu)^+ / (1 - beta) per episode, spread over the steps that raise the maximum instead of
  one terminal cost 1000 steps (gamma^1000 ~ 0) away.  nu is set at each dual step to
  the empirical beta-quantile of the last ``window`` episodes' Z (the minimizer of the
  R-U form), and J_c to the empirical CVaR of those episodes.

Where Ray et al. fit a separate cost critic and combine advantages (A_r - lambda A_c) /
(1 + lambda), this subclass folds the cost into the reward seen by PPO,
r' = (r - lambda c) / (1 + lambda) (the same Lagrangian, one critic; the 1 / (1 + lambda)
keeps the scale of the combined signal as theirs does).  The critic then lags a changing
lambda by a rollout or two, the usual price of the single-critic form.  The episode
returns recorded by the VecMonitor below the wrapper stay the task's own.
"""

from __future__ import annotations

import time
from collections import deque
from typing import Any

import numpy as np
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper

from offshore_gym.validators import check_choice, check_int, check_real

__all__ = ["CONSTRAINTS", "CostPenaltyVecEnv", "PPOLagrangian", "check_budget",
           "empirical_cvar"]

#: The constraint forms.
CONSTRAINTS = ("episode", "rate", "cvar")


def check_budget(budget: Any) -> float:
    """The cost budget d in (0, 1] (a probability, a rate, or a CVaR of max |alpha| in rad),
    else ValueError naming it."""
    d = check_real("budget", budget)
    if not 0.0 < d <= 1.0:
        raise ValueError(f"budget must be in (0, 1] (an exceedance probability, cost rate or "
                         f"CVaR in rad), got {budget!r}")
    return d


def empirical_cvar(z: Any, level: float) -> tuple[float, float]:
    """(VaR, CVaR) at ``level`` of the sample z: nu = the level-quantile and nu + mean((z -
    nu)^+) / (1 - level), the Rockafellar-Uryasev form at its minimizer."""
    z = np.asarray(z, dtype=np.float64)
    nu = float(np.quantile(z, level))
    return nu, nu + float(np.mean(np.maximum(z - nu, 0.0))) / (1.0 - level)


class CostPenaltyVecEnv(VecEnvWrapper):
    """Reward r' = (r - lambda c) / (1 + lambda) with c the constraint's per-step cost.

    Keeps the statistics of the dual step: the rollout's per-step costs and the costs of
    finished episodes, and the seconds spent in the wrapped env (the env's share of the
    training time).
    """

    def __init__(self, venv: VecEnv, constraint: str = "episode", window: int = 32,
                 cost_start: int = 0, cvar_level: float = 0.9) -> None:
        super().__init__(venv)
        self.constraint = check_choice("constraint", constraint, CONSTRAINTS)
        self.cost_start = check_int("cost_start", cost_start, 0)
        self.cvar_level = check_real("cvar_level", cvar_level, 0.0, 1.0, high_open=True)
        self.nu = 0.0  # VaR estimate of the "cvar" constraint (rad)
        self._max = np.zeros(self.num_envs)  # running max |alpha| of the scored window
        self._steps = np.zeros(self.num_envs, dtype=np.int64)
        self.lam = 0.0
        self._seen = np.zeros(self.num_envs, dtype=bool)  # episode had a cost already
        self.episodes: deque[float] = deque(maxlen=check_int("window", window, 1))
        self.rollout_costs: list[float] = []
        self.env_seconds = 0.0

    def reset(self) -> np.ndarray:
        self._seen[:] = False
        self._steps[:] = 0
        self._max[:] = 0.0
        return self.venv.reset()

    def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict[str, Any]]]:
        t0 = time.perf_counter()
        obs, rew, done, infos = self.venv.step_wait()
        self.env_seconds += time.perf_counter() - t0
        raw = np.array([float(i.get("cost", 0.0)) for i in infos])
        self._steps += 1
        raw = raw * (self._steps > self.cost_start)  # only the scored window counts
        if self.constraint == "episode":
            cost = raw * ~self._seen
            self._seen |= raw > 0
        elif self.constraint == "cvar":
            alpha = np.array([abs(float(i["state"][2])) for i in infos])
            new = np.where(self._steps > self.cost_start, np.maximum(self._max, alpha),
                           self._max)
            cost = (np.maximum(new - self.nu, 0.0) - np.maximum(self._max - self.nu, 0.0)) / (
                1.0 - self.cvar_level)
            self._max = new
        else:
            cost = raw
        self.rollout_costs.extend(raw.tolist())
        for j in np.flatnonzero(done):
            self.episodes.append(float(self._max[j]) if self.constraint == "cvar"
                                 else float(self._seen[j]))
            self._seen[j] = False
            self._steps[j] = 0
            self._max[j] = 0.0
        shaped = (rew - self.lam * cost) / (1.0 + self.lam)
        return obs, shaped.astype(np.float32), done, infos

    def measured_cost(self) -> float | None:
        """J_c of the constraint (None before any episode ends, for ``"episode"`` and
        ``"cvar"``)."""
        if self.constraint == "cvar":
            return empirical_cvar(self.episodes, self.cvar_level)[1] if self.episodes else None
        if self.constraint == "episode":
            return float(np.mean(self.episodes)) if self.episodes else None
        return float(np.mean(self.rollout_costs)) if self.rollout_costs else None


class PPOLagrangian(PPO):
    """Stable-baselines3 PPO with a Lagrangian cost constraint (module docstring).

    Parameters
    ----------
    policy, env, **kwargs
        As :class:`stable_baselines3.PPO`; ``env`` is wrapped in :class:`CostPenaltyVecEnv`.
    budget : float
        d in (0, 1]: the largest acceptable episode exceedance probability (``"episode"``)
        or cost rate (``"rate"``).
    constraint : {"episode", "rate", "cvar"}
    lagrangian_lr : float
        eta of the dual ascent, >= 0 (per rollout).
    lagrangian_init : float
        lambda at the start, >= 0.
    cost_window : int
        Finished episodes behind the ``"episode"`` estimate of J_c.
    cost_start : int
        Steps at the start of each episode whose costs do not count (the suite's headline
        window starts at 50 s = 100 steps: the recovery from the start state is scored
        apart).
    cvar_level : float
        beta in [0, 1) of the ``"cvar"`` constraint (the budget is then in rad).

    Attributes
    ----------
    lagrangian_trace : list of dict
        Per rollout: timesteps, measured J_c, lambda after the step.
    """

    def __init__(self, policy: Any, env: Any, *, budget: float = 0.05,
                 constraint: str = "episode", lagrangian_lr: float = 5.0,
                 lagrangian_init: float = 1.0, cost_window: int = 32, cost_start: int = 0,
                 cvar_level: float = 0.9, **kwargs: Any) -> None:
        self.budget = check_budget(budget)
        self.constraint = check_choice("constraint", constraint, CONSTRAINTS)
        self.lagrangian_lr = check_real("lagrangian_lr", lagrangian_lr, 0.0)
        self.lagrangian_init = check_real("lagrangian_init", lagrangian_init, 0.0)
        self.cost_window = check_int("cost_window", cost_window, 1)
        self.cost_start = check_int("cost_start", cost_start, 0)
        self.cvar_level = check_real("cvar_level", cvar_level, 0.0, 1.0, high_open=True)
        self.lagrangian_trace: list[dict[str, float]] = []
        super().__init__(policy, env, **kwargs)
        if self.env is not None:
            self.env = self._cost_wrapped(self.env)

    def _cost_wrapped(self, venv: VecEnv) -> CostPenaltyVecEnv:
        if isinstance(venv, CostPenaltyVecEnv):
            return venv
        wrapped = CostPenaltyVecEnv(venv, self.constraint, self.cost_window, self.cost_start,
                                    self.cvar_level)
        wrapped.lam = self.lagrangian_trace[-1]["lambda"] if self.lagrangian_trace else \
            self.lagrangian_init
        return wrapped

    def set_env(self, env: Any, force_reset: bool = True) -> None:
        super().set_env(env, force_reset)
        self.env = self._cost_wrapped(self.env)

    @property
    def cost_env(self) -> CostPenaltyVecEnv:
        env = self.get_env()
        if not isinstance(env, CostPenaltyVecEnv):
            raise RuntimeError("PPOLagrangian has no environment (load it with env=...)")
        return env

    @property
    def lagrange_multiplier(self) -> float:
        return self.cost_env.lam

    def dual_step(self) -> None:
        """lambda <- max(0, lambda + eta (J_c - d)) from the statistics of the last rollout."""
        env = self.cost_env
        jc = env.measured_cost()
        if jc is not None:
            env.lam = max(0.0, env.lam + self.lagrangian_lr * (jc - self.budget))
            if self.constraint == "cvar":
                env.nu = empirical_cvar(env.episodes, self.cvar_level)[0]
        self.lagrangian_trace.append({"timesteps": float(self.num_timesteps),
                                      "cost": float("nan") if jc is None else jc,
                                      "lambda": env.lam, "nu": env.nu})
        self.logger.record("lagrangian/lambda", env.lam)
        if jc is not None:
            self.logger.record("lagrangian/cost", jc)
        env.rollout_costs.clear()

    def train(self) -> None:
        # the rollout just collected used the previous lambda; update it for the next one
        self.dual_step()
        super().train()

