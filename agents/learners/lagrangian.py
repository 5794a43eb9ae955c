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

Extra rate constraints, each with its own multiplier and dual ascent (Safety Gym's
PPO-Lagrangian keeps one multiplier per cost), may be added to any of those (the
``extra`` mapping of :class:`CostPenaltyVecEnv`; ``force_budget`` / ``surge_budget`` of
:class:`PPOLagrangian`):

* ``"force"``: mean over the scored steps of (u_T / F_b)^2 <= 1, u_T the applied thruster
  force (``info["forces"][0]``) and F_b = ``force_budget`` in kN: the RMS thruster force
  over the scored window at most F_b (a rate constraint on the mean squared force,
  written in units of the budget so that J - 1 is dimensionless).  With ``force_measure=
  "mean"`` the dual step measures J on the policy's *deterministic* action instead: the
  mean over the rollout's scored steps of ((B clip(mu(o_t)))_T / F_b)^2, mu the policy's
  mean action at the observation the step acted on and B the env's ``B_force`` (action ->
  forces, N).
  That is the thrust the suite scores (it evaluates the deterministic policy), whereas
  the sampled one adds the exploration noise in quadrature: with the default log std -1
  the noise alone is ~350 kN RMS on the crane (measured: plain PPO on Irregular, 166 kN
  deterministic against 384 kN sampled over the steady window, 4 validation episodes), so
  a budget on the sampled force barely sees the mean's. The per-step cost in the reward
  stays the sampled (u_T / F_b)^2, whose gradient through the policy's log-probability
  moves the mean (the noise's share is a constant offset at a given std).
* ``"surge"``: mean over the scored steps of ((|X - X_eq| - m)^+ / X_b)^2 <= 1, X from
  ``info["state"][0]``, X_eq the env's ``x_eq``, X_b = ``surge_budget`` in m and m =
  ``surge_margin`` >= 0 in m: with m = 0 the RMS surge offset at most X_b; with m > 0 only
  the excursions beyond m count (a hinge on the tail, where the 5 m exceedances are).
* ``"surge_cvar"``: CVaR_beta of Z_x = max |X - X_eq| over the scored window <= X_c =
  ``surge_cvar_budget`` in m (beta = ``cvar_level``): the tail form of the ``"cvar"``
  constraint applied to surge, its per-step cost the increment of (M_t - nu_x)^+ / ((1 -
  beta) X_c) (telescoping to the episode's (Z_x - nu_x)^+ / ((1 - beta) X_c)), J its
  empirical CVaR over the last ``window`` episodes divided by X_c, nu_x their beta-quantile
  set at each dual step.  A sparse cost of the same scale as the alpha one, where the rate
  forms above are dense.

With multipliers lambda_i the reward seen by PPO is r' = (r - sum_i lambda_i c_i) / (1 +
sum_i lambda_i); each lambda_i <- max(0, lambda_i + eta_i (J_i - 1)) once per rollout,
J_i measured over that rollout's scored steps.  Without extra constraints the arithmetic
is the single-constraint one, bit for bit.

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

__all__ = ["CONSTRAINTS", "EXTRA_CONSTRAINTS", "FORCE_MEASURES", "CostPenaltyVecEnv",
           "PPOLagrangian",
           "check_budget", "check_extra", "empirical_cvar"]

#: The constraint forms.
CONSTRAINTS = ("episode", "rate", "cvar")
#: The extra rate constraints (module docstring) and the unit of their budget.
EXTRA_CONSTRAINTS = {"force": "kN", "surge": "m", "surge_cvar": "m"}
#: How the dual step measures the force constraint's J (module docstring).
FORCE_MEASURES = ("sampled", "mean")


def check_budget(budget: Any) -> float:
    """The cost budget d in (0, 1] (a probability, a rate, or a CVaR of max |alpha| in rad),
    else ValueError naming it."""
    d = check_real("budget", budget)
    if not 0.0 < d <= 1.0:
        raise ValueError(f"budget must be in (0, 1] (an exceedance probability, cost rate or "
                         f"CVaR in rad), got {budget!r}")
    return d


def check_extra(extra: Any) -> dict[str, float]:
    """The extra constraints ``{name: budget}`` (names of :data:`EXTRA_CONSTRAINTS`,
    budgets > 0 in their unit) as a new dict, else TypeError / ValueError naming them."""
    if extra is None:
        return {}
    if not isinstance(extra, dict):
        raise TypeError(f"extra must be a dict {{name: budget}}, got {extra!r}")
    out = {}
    for name, budget in extra.items():
        check_choice("extra constraint", name, tuple(EXTRA_CONSTRAINTS))
        out[name] = check_real(f"{name}_budget ({EXTRA_CONSTRAINTS[name]})", budget, 0.0,
                               low_open=True)
    return out


def empirical_cvar(z: Any, level: float) -> tuple[float, float]:
    """(VaR, CVaR) at ``level`` of the sample z: nu = the level-quantile and nu + mean((z -
    nu)^+) / (1 - level), the Rockafellar-Uryasev form at its minimizer."""
    z = np.asarray(z, dtype=np.float64)
    nu = float(np.quantile(z, level))
    return nu, nu + float(np.mean(np.maximum(z - nu, 0.0))) / (1.0 - level)


def _excess_rise(old: np.ndarray, new: np.ndarray, nu: float) -> np.ndarray:
    """(new - nu)^+ - (old - nu)^+: the step's rise of the Rockafellar-Uryasev excess of a
    running maximum, which telescopes to the episode's (Z - nu)^+."""
    return np.maximum(new - nu, 0.0) - np.maximum(old - nu, 0.0)


class CostPenaltyVecEnv(VecEnvWrapper):
    """Reward r' = (r - lambda c) / (1 + lambda) with c the constraint's per-step cost.

    Keeps the statistics of the dual step: the rollout's per-step costs and the costs of
    finished episodes, and the seconds spent in the wrapped env (the env's share of the
    training time).  ``extra`` ({name: budget}, :data:`EXTRA_CONSTRAINTS`) adds rate
    constraints with multipliers ``extra_lam[name]``; the rollout's sums of their costs
    and counts of scored steps are ``extra_sum`` / ``extra_n``.
    """

    def __init__(self, venv: VecEnv, constraint: str = "episode", window: int = 32,
                 cost_start: int = 0, cvar_level: float = 0.9,
                 extra: dict[str, float] | None = None, surge_margin: float = 0.0) -> None:
        super().__init__(venv)
        self.extra = check_extra(extra)
        self.surge_margin = check_real("surge_margin", surge_margin, 0.0)
        self.extra_lam = dict.fromkeys(self.extra, 0.0)
        self.extra_sum = dict.fromkeys(self.extra, 0.0)
        self.extra_n = dict.fromkeys(self.extra, 0)
        self._x_eq = None
        self.x_nu = 0.0  # VaR of max |X - X_eq| of the "surge_cvar" constraint (m)
        self._xmax = np.zeros(self.num_envs)
        self.x_episodes: deque[float] = deque(maxlen=check_int("window", window, 1))
        if "surge" in self.extra or "surge_cvar" in self.extra:
            x_eq = venv.get_attr("x_eq")[0]
            if x_eq is None:
                raise ValueError("the surge constraint needs the env's x_eq (get_attr('x_eq') "
                                 "gave None)")
            self._x_eq = float(x_eq)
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
        #: Per step since the last dual step, which envs were in the scored window (aligned
        #: with the rollout buffer's observations: step t's flag is that of the action
        #: taken at the observation stored for t).
        self.scored_log: list[np.ndarray] = []
        self.env_seconds = 0.0

    def reset(self) -> np.ndarray:
        self._seen[:] = False
        self._steps[:] = 0
        self._max[:] = 0.0
        self._xmax[:] = 0.0
        return self.venv.reset()

    def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict[str, Any]]]:
        t0 = time.perf_counter()
        obs, rew, done, infos = self.venv.step_wait()
        self.env_seconds += time.perf_counter() - t0
        raw = np.array([float(i.get("cost", 0.0)) for i in infos])
        self._steps += 1
        scored = self._steps > self.cost_start
        self.scored_log.append(scored.copy())
        raw = raw * scored  # only the scored window counts
        if self.constraint == "episode":
            cost = raw * ~self._seen
            self._seen |= raw > 0
        elif self.constraint == "cvar":
            alpha = np.array([abs(float(i["state"][2])) for i in infos])
            new = np.where(self._steps > self.cost_start, np.maximum(self._max, alpha),
                           self._max)
            cost = _excess_rise(self._max, new, self.nu) / (1.0 - self.cvar_level)
            self._max = new
        else:
            cost = raw
        self.rollout_costs.extend(raw.tolist())
        extra = self._extra_costs(infos, scored) if self.extra else None
        for j in np.flatnonzero(done):
            if "surge_cvar" in self.extra:
                self.x_episodes.append(float(self._xmax[j]))
                self._xmax[j] = 0.0
            self.episodes.append(float(self._max[j]) if self.constraint == "cvar"
                                 else float(self._seen[j]))
            self._seen[j] = False
            self._steps[j] = 0
            self._max[j] = 0.0
        if extra is None:
            shaped = (rew - self.lam * cost) / (1.0 + self.lam)
        else:
            penalty, weight = self.lam * cost, 1.0 + self.lam
            for name, c in extra.items():
                penalty = penalty + self.extra_lam[name] * c
                weight += self.extra_lam[name]
            shaped = (rew - penalty) / weight
        return obs, shaped.astype(np.float32), done, infos

    def _extra_costs(self, infos: list[dict[str, Any]], scored: np.ndarray
                     ) -> dict[str, np.ndarray]:
        """Per-step costs of the extra constraints (0 outside the scored window), added to
        the rollout's sums."""
        out = {}
        n = int(scored.sum())
        for name, budget in self.extra.items():
            if name == "force":
                q = np.array([float(i["forces"][0]) for i in infos]) / (1e3 * budget)
            elif name == "surge_cvar":
                x = np.abs(np.array([float(i["state"][0]) for i in infos]) - self._x_eq)
                new = np.where(scored, np.maximum(self._xmax, x), self._xmax)
                out[name] = _excess_rise(self._xmax, new, self.x_nu) / (
                    (1.0 - self.cvar_level) * budget)
                self._xmax = new
                continue
            else:
                x = np.abs(np.array([float(i["state"][0]) for i in infos]) - self._x_eq)
                q = np.maximum(x - self.surge_margin, 0.0) / budget
            c = q * q * scored
            self.extra_sum[name] += float(c.sum())
            self.extra_n[name] += n
            out[name] = c
        return out

    def measured_extra(self) -> dict[str, float | None]:
        """J_i of each extra constraint over the rollout's scored steps (None without any)."""
        out = {k: self.extra_sum[k] / self.extra_n[k] if self.extra_n[k] else None
               for k in self.extra}
        if "surge_cvar" in self.extra:
            out["surge_cvar"] = (empirical_cvar(self.x_episodes, self.cvar_level)[1]
                                 / self.extra["surge_cvar"] if self.x_episodes else None)
        return out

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
    force_budget : float, optional
        F_b > 0, kN: adds the ``"force"`` rate constraint RMS(u_T) over the scored window
        <= F_b (module docstring).  Default none.
    force_lr, force_lambda_init : float
        eta >= 0 of its dual ascent (per rollout, on J - 1, dimensionless) and its lambda
        at the start, >= 0.
    force_measure : {"sampled", "mean"}
        J of the force constraint from the applied (sampled) thrust, or from the policy's
        deterministic action on the rollout's observations (module docstring; not for a
        residual learner, whose applied force is not its own action).
    surge_budget : float, optional
        X_b > 0, m: adds the ``"surge"`` rate constraint RMS(X - X_eq) over the scored
        window <= X_b.  Default none.
    surge_lr, surge_lambda_init : float
        As ``force_lr``, ``force_lambda_init``.
    surge_margin : float
        m >= 0, m: the surge cost counts only |X - X_eq| beyond m (module docstring).
    surge_cvar_budget : float, optional
        X_c > 0, m: adds the ``"surge_cvar"`` constraint CVaR_beta(max |X - X_eq| over the
        scored window) <= X_c.  Default none.
    surge_cvar_lr, surge_cvar_lambda_init : float
        As ``force_lr``, ``force_lambda_init`` (the dual step is on J / X_c - 1).

    Attributes
    ----------
    lagrangian_trace : list of dict
        Per rollout: timesteps, measured J_c, lambda after the step (and, per extra
        constraint ``k``, ``cost_k`` and ``lambda_k``).
    """

    def __init__(self, policy: Any, env: Any, *, budget: float = 0.05,
                 constraint: str = "episode", lagrangian_lr: float = 5.0,
                 lagrangian_init: float = 1.0, cost_window: int = 32, cost_start: int = 0,
                 cvar_level: float = 0.9, force_budget: float | None = None,
                 force_lr: float = 1.0, force_lambda_init: float = 0.0,
                 force_measure: str = "sampled", surge_budget: float | None = None,
                 surge_lr: float = 1.0,
                 surge_lambda_init: float = 0.0, surge_margin: float = 0.0,
                 surge_cvar_budget: float | None = None, surge_cvar_lr: float = 1.0,
                 surge_cvar_lambda_init: float = 0.0, **kwargs: Any) -> None:
        self.budget = check_budget(budget)
        self.constraint = check_choice("constraint", constraint, CONSTRAINTS)
        self.lagrangian_lr = check_real("lagrangian_lr", lagrangian_lr, 0.0)
        self.lagrangian_init = check_real("lagrangian_init", lagrangian_init, 0.0)
        self.cost_window = check_int("cost_window", cost_window, 1)
        self.cost_start = check_int("cost_start", cost_start, 0)
        self.cvar_level = check_real("cvar_level", cvar_level, 0.0, 1.0, high_open=True)
        self.extra_budgets = check_extra({k: b for k, b in (
            ("force", force_budget), ("surge", surge_budget),
            ("surge_cvar", surge_cvar_budget)) if b is not None})
        self.extra_lr = {"force": check_real("force_lr", force_lr, 0.0),
                         "surge": check_real("surge_lr", surge_lr, 0.0),
                         "surge_cvar": check_real("surge_cvar_lr", surge_cvar_lr, 0.0)}
        self.extra_init = {
            "force": check_real("force_lambda_init", force_lambda_init, 0.0),
            "surge": check_real("surge_lambda_init", surge_lambda_init, 0.0),
            "surge_cvar": check_real("surge_cvar_lambda_init", surge_cvar_lambda_init, 0.0)}
        self.surge_margin = check_real("surge_margin", surge_margin, 0.0)
        self.force_measure = check_choice("force_measure", force_measure, FORCE_MEASURES)
        self.lagrangian_trace: list[dict[str, float]] = []
        super().__init__(policy, env, **kwargs)
        if self.env is not None:
            self.env = self._cost_wrapped(self.env)
        if self.force_measure == "mean" and self.env is not None:
            self._check_mean_force(self.env)

    @staticmethod
    def _check_mean_force(venv: VecEnv) -> None:
        """``force_measure="mean"`` maps the policy's own action to the thrust: refuse an
        env whose applied force is something else (the residual learner's base + correction)."""
        from agents.learners.residual import ResidualVecEnv

        inner: Any = venv
        while inner is not None:
            if isinstance(inner, ResidualVecEnv):
                raise ValueError("force_measure='mean' needs the policy's action to be the "
                                 "applied force; the env is wrapped in ResidualVecEnv (use "
                                 "force_measure='sampled')")
            inner = getattr(inner, "venv", None)

    def _cost_wrapped(self, venv: VecEnv) -> CostPenaltyVecEnv:
        if isinstance(venv, CostPenaltyVecEnv):
            return venv
        extras = getattr(self, "extra_budgets", {})  # absent in models saved before them
        wrapped = CostPenaltyVecEnv(venv, self.constraint, self.cost_window, self.cost_start,
                                    self.cvar_level, extras or None,
                                    getattr(self, "surge_margin", 0.0))
        self._apply_trace(wrapped)
        return wrapped

    def _apply_trace(self, env: CostPenaltyVecEnv) -> None:
        """The multipliers and VaR levels of the last dual step in ``lagrangian_trace`` on
        ``env`` (the initial multipliers without one): a model wrapped again, loaded or
        resumed goes on from where it was."""
        last = self.lagrangian_trace[-1] if self.lagrangian_trace else None
        env.lam = float(last["lambda"]) if last else self.lagrangian_init
        if last:
            env.nu = float(last.get("nu", 0.0))
            env.x_nu = float(last.get("nu_surge_cvar", 0.0))
        for k in env.extra:
            env.extra_lam[k] = (float(last.get(f"lambda_{k}", self.extra_init[k])) if last
                                else self.extra_init[k])

    def restore_trace(self, trace: list[dict[str, float]]) -> None:
        """Go on from a saved ``lagrangian_trace`` (a checkpoint's, on ``--resume``): every
        multiplier (lambda and each extra constraint's lambda_i) and VaR level of its last
        row on the cost env."""
        self.lagrangian_trace = [dict(r) for r in trace]
        self._apply_trace(self.cost_env)

    def set_env(self, env: Any, force_reset: bool = True) -> None:
        super().set_env(env, force_reset)
        self.env = self._cost_wrapped(self.env)
        if getattr(self, "force_measure", "sampled") == "mean":
            self._check_mean_force(self.env)

    @classmethod
    def load(cls, path: Any, env: Any = None, **kwargs: Any) -> Any:  # type: ignore[override]
        """SB3's ``load``, then the env wrapped again with the loaded settings: SB3 builds the
        model with the constructor's defaults (its env wrapped with cost_start 0, no extra
        constraints, ...) and only then restores the saved attributes."""
        model = super().load(path, env=env, **kwargs)
        if (env is not None and not isinstance(env, CostPenaltyVecEnv)
                and isinstance(model.env, CostPenaltyVecEnv)):
            model.env = model._cost_wrapped(model.env.venv)
            if getattr(model, "force_measure", "sampled") == "mean":
                model._check_mean_force(model.env)
        return model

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
        """lambda <- max(0, lambda + eta (J_c - d)) from the statistics of the last rollout,
        and lambda_i <- max(0, lambda_i + eta_i (J_i - 1)) for each extra constraint."""
        env = self.cost_env
        jc = env.measured_cost()
        if jc is not None:
            env.lam = max(0.0, env.lam + self.lagrangian_lr * (jc - self.budget))
            if self.constraint == "cvar":
                env.nu = empirical_cvar(env.episodes, self.cvar_level)[0]
        row = {"timesteps": float(self.num_timesteps),
               "cost": float("nan") if jc is None else jc, "lambda": env.lam, "nu": env.nu}
        measured = env.measured_extra()
        if "force" in measured and getattr(self, "force_measure", "sampled") == "mean":
            measured["force"] = self._mean_force_cost(env)
        for k, j in measured.items():
            if j is not None:
                env.extra_lam[k] = max(0.0, env.extra_lam[k] + self.extra_lr[k] * (j - 1.0))
                self.logger.record(f"lagrangian/cost_{k}", j)
            row[f"cost_{k}"] = float("nan") if j is None else j
            row[f"lambda_{k}"] = env.extra_lam[k]
            self.logger.record(f"lagrangian/lambda_{k}", env.extra_lam[k])
            env.extra_sum[k], env.extra_n[k] = 0.0, 0
        if "surge_cvar" in env.extra:
            if env.x_episodes:
                env.x_nu = empirical_cvar(env.x_episodes, self.cvar_level)[0]
            row["nu_surge_cvar"] = env.x_nu
        self.lagrangian_trace.append(row)
        self.logger.record("lagrangian/lambda", env.lam)
        if jc is not None:
            self.logger.record("lagrangian/cost", jc)
        env.rollout_costs.clear()
        env.scored_log.clear()

    def _mean_force_cost(self, env: CostPenaltyVecEnv) -> float | None:
        """J of the force constraint at the deterministic action: the mean over the last
        rollout's scored steps of ((B clip(mu(o)))_T / F_b)^2 (None without any)."""
        n_steps = self.rollout_buffer.buffer_size
        if len(env.scored_log) < n_steps:
            return None
        mask = np.stack(env.scored_log[-n_steps:])  # (n_steps, n_envs)
        if not mask.any():
            return None
        obs = np.asarray(self.rollout_buffer.observations)[mask]
        action, _ = self.policy.predict(obs, deterministic=True)  # clipped to the space
        b_force = np.asarray(env.get_attr("B_force")[0], dtype=np.float64)  # action -> N
        thrust = np.asarray(action, dtype=np.float64).reshape(obs.shape[0], -1) @ b_force[0]
        q = thrust / (1e3 * env.extra["force"])
        return float(np.mean(q * q))

    def train(self) -> None:
        # the rollout just collected used the previous lambda; update it for the next one
        self.dual_step()
        super().train()

