"""Risk as reward shaping: Gymnasium wrappers for a single and a native vector environment.

Two modes, with a risk function ``risk(obs) -> probability`` (of an extreme event, or of a
jump to a dangerous attractor, within some horizon from the observed state):

``"potential"`` (default)
    potential-based shaping (A. Y. Ng, D. Harada and S. Russell, "Policy invariance under
    reward transformations: theory and application to reward shaping", ICML 1999):

    .. math::

        r' = r + F, \\qquad F = \\gamma\\,\\Phi(s') - \\Phi(s), \\qquad
        \\Phi(s) = -\\kappa\\,\\mathrm{risk}(s).

    The optimal policy of the shaped MDP is that of the original one (for the discount
    gamma the learner uses): the discounted sum of F along any trajectory telescopes,

    .. math::

        \\sum_{t=0}^{T-1} \\gamma^t F_t = \\gamma^T \\Phi(s_T) - \\Phi(s_0),

    so it shifts every value by -Phi(s_0) and cannot change which action is best.
    Terminal states (``terminated=True``: the failure limits) get Phi(s_T) = 0, the
    standard convention that keeps the telescoping exact with a zero value after the end
    (Ng et al.'s absorbing state).  A time-limit truncation is not a terminal state: there
    Phi(s_T) is the potential of the observed last state, as the learner bootstraps from it.
``"penalty"``
    r' = r - kappa risk(s), s the state the action is taken in.  This does change the
    optimal policy: it trades return for risk explicitly (a Lagrangian-style penalty).

Both the shaped reward (returned) and the unshaped one are in ``info``: ``"reward_unshaped"``,
``"shaping"`` (r' - r), ``"risk"`` (risk of the new observation).

Three wrappers, one per interface:

* :class:`RiskShaping` -- a single ``gymnasium.Env``;
* :class:`RiskShapingVector` -- a native ``gymnasium.vector.VectorEnv`` with NEXT_STEP
  autoreset (the offshore vector envs): the step after an episode ends only returns the
  reset observation, with reward 0; the wrapper adds no shaping on that step and restarts
  the potential from the new observation;
* :class:`RiskShapingVecEnv` -- a stable-baselines3 ``VecEnv`` (same-step autoreset: the
  last observation of a finished episode is ``info["terminal_observation"]``, and
  ``info["TimeLimit.truncated"]`` tells a truncation from a termination).  This is the one
  :func:`agents.ppo.train` uses, on top of :class:`offshore_gym.envs.SB3VecEnvAdapter`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import gymnasium
import numpy as np
from gymnasium.vector import AutoresetMode, VectorWrapper
from gymnasium.vector import VectorEnv as GymVectorEnv
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper

from offshore_gym.spec import spec_of
from offshore_gym.validators import check_choice, check_real

__all__ = ["LSLRisk", "RiskShaping", "RiskShapingVector", "RiskShapingVecEnv", "resolve_risk",
           "MODES"]

#: The shaping modes.
MODES = ("potential", "penalty")

RiskFunction = Callable[[np.ndarray], np.ndarray]


def resolve_risk(risk: RiskFunction | str, env: Any = None) -> RiskFunction:
    """A risk function from a callable or a name.

    ``"lsl"`` is :class:`LSLRisk` of ``env`` (the Gaussian-moment estimator
    ``analysis.lsl.risk.lsl_risk`` with its defaults).  ``"table"`` is the precomputed
    Monte Carlo table :class:`analysis.risk.RiskTable` shipped for the default
    OffshoreCrane-v0
    (``agents/policies/risk_table_crane.npz``: P(|alpha| > alpha_crit or |X - X_eq| >
    x_crit within T_w / 4, uncontrolled), checked against ``env``'s configuration.
    """
    if isinstance(risk, str):
        if risk not in ("lsl", "table"):
            raise ValueError(f"risk must be a callable or 'lsl' (or 'table'), got {risk!r}")
        if env is None:
            raise ValueError(f"risk={risk!r} needs the environment (its params, forcing, limits)")
        if risk == "table":
            from analysis.risk import RiskTable

            return RiskTable.for_env(env)
        return LSLRisk(env)
    if not callable(risk):
        raise TypeError(f"risk must be callable (obs -> probability), got {type(risk).__name__}")
    return risk


class LSLRisk:
    """risk(obs) from the local statistical linearization of ``analysis.lsl.propagate``.

    For each observation the mechanical state z = z_eq + e and the sea time
    t0 = atan2(sin phi, cos phi) / Omega (mod T_w) are reconstructed, and a Gaussian
    starting at z (known state: zero covariance) is propagated over ``horizon`` seconds
    under the env's waves and noise with **no control** (the risk if the controller let go);
    the risk is the largest instantaneous probability mass beyond the thresholds over the
    horizon (:func:`analysis.lsl.risk.lsl_risk` with ``reduce="max"``), maximized over the
    thresholds: by default |alpha| > alpha_crit and |X - X_eq| > x_crit (the env's cost
    limits).

    Parameters
    ----------
    env : offshore env (single, vector or wrapped)
    horizon : float, optional
        Seconds; default two wave periods.
    thresholds : mapping, optional
        As :func:`analysis.lsl.risk.lsl_risk` (coordinates of the state in the internal
        order [X, alpha, X', alpha']).

    Notes
    -----
    The propagation is uncontrolled (``lsl_risk`` takes a constant force only).  At the
    default sea state the uncontrolled load exceeds alpha_crit within two wave periods from
    almost every state (RMS sway ~0.09 rad), so this risk is ~1 everywhere and the
    potential nearly constant; shorter horizons or wider thresholds discriminate better.
    A closed-loop propagation (under the current feedback) would be the natural
    refinement.  Cost: one propagation per observation (milliseconds each).
    """

    def __init__(self, env: Any, horizon: float | None = None,
                 thresholds: dict[int, Any] | None = None) -> None:
        from analysis.lsl import lsl_risk

        base = getattr(env, "unwrapped", env)
        task = base.task
        self._lsl = lsl_risk
        self.params, self.forcing = task.params, task.forcing
        self.z_eq = np.asarray(task.z_eq, dtype=np.float64)
        self.spec = spec_of(task.params)
        self.horizon = 2.0 * self.forcing.wave_period if horizon is None else float(horizon)
        if thresholds is None:
            thresholds = {0: (task.x_crit, task.x_eq)}
            if self.spec.is_crane:
                thresholds[1] = task.alpha_crit
        self.thresholds = dict(thresholds)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        obs = np.atleast_2d(np.asarray(obs, dtype=np.float64))
        n = self.z_eq.size
        out = np.empty(obs.shape[0])
        omega, period = self.forcing.omega, self.forcing.wave_period
        for i, o in enumerate(obs):
            e = self.spec.from_user(o[:n])  # the observation holds e in the user order
            t0 = (math.atan2(o[n + 1], o[n]) / omega) % period
            p = self._lsl(self.params, self.forcing, self.z_eq + e, t0, self.horizon,
                          self.thresholds, reduce="max")
            out[i] = min(1.0, max(0.0, float(np.max(p))))
        return out


def _check_params(mode: str, kappa: float, gamma: float) -> tuple[str, float, float]:
    return (check_choice("mode", mode, MODES), check_real("kappa", kappa, 0.0),
            check_real("gamma", gamma, 0.0, 1.0, low_open=True))


def _evaluate_risk(risk: RiskFunction, obs: np.ndarray) -> np.ndarray:
    """risk of a batch (N, obs_dim) -> (N,) float64, validated to be probabilities."""
    p = np.asarray(risk(obs), dtype=np.float64).reshape(-1)
    if p.shape[0] != obs.shape[0]:
        raise ValueError(f"risk returned {p.shape[0]} values for {obs.shape[0]} observations")
    if not np.all(np.isfinite(p)) or np.any(p < 0.0) or np.any(p > 1.0):
        raise ValueError(f"risk must return probabilities in [0, 1], got {p.tolist()[:8]}")
    return p


class RiskShaping(gymnasium.Wrapper):
    """Risk shaping of a single environment (see the module docstring).

    Parameters
    ----------
    env : gymnasium.Env
    risk : callable, "lsl" or "table"
        risk(obs (N, obs_dim)) -> probabilities (N,); called with a batch of one.  "lsl":
        :class:`LSLRisk` of this env.
    kappa : float
        Weight of the risk, in reward units (kappa >= 0).
    gamma : float
        Discount of the shaping term; use the learner's gamma (0 < gamma <= 1).
    mode : {"potential", "penalty"}
    """

    def __init__(self, env: gymnasium.Env, risk: RiskFunction | str, *, kappa: float = 1.0,
                 gamma: float = 0.99, mode: str = "potential") -> None:
        super().__init__(env)
        self.risk = resolve_risk(risk, env)
        self.mode, self.kappa, self.gamma = _check_params(mode, kappa, gamma)
        self._risk_prev = 0.0

    def _risk(self, obs: np.ndarray) -> float:
        return float(_evaluate_risk(self.risk, np.asarray(obs, dtype=np.float64)[None, :])[0])

    def potential(self, obs: np.ndarray) -> float:
        """Phi(s) = -kappa risk(s)."""
        return -self.kappa * self._risk(obs)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        obs, info = self.env.reset(seed=seed, options=options)
        self._risk_prev = self._risk(obs)
        info = dict(info)
        info["risk"] = self._risk_prev
        return obs, info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        risk_next = self._risk(obs)
        if self.mode == "potential":
            phi_next = 0.0 if terminated else -self.kappa * risk_next
            shaping = self.gamma * phi_next + self.kappa * self._risk_prev
        else:
            shaping = -self.kappa * self._risk_prev
        self._risk_prev = risk_next
        info = dict(info)
        info["reward_unshaped"] = float(reward)
        info["shaping"] = shaping
        info["risk"] = risk_next
        return obs, float(reward) + shaping, terminated, truncated, info


class RiskShapingVector(VectorWrapper):
    """Risk shaping of a native vector environment with NEXT_STEP autoreset.

    Same parameters as :class:`RiskShaping`; the risk function is called once per step on
    the whole (num_envs, obs_dim) batch.  ``info`` gains arrays ``"reward_unshaped"``,
    ``"shaping"`` and ``"risk"`` of shape (num_envs,).
    """

    def __init__(self, env: GymVectorEnv, risk: RiskFunction | str, *, kappa: float = 1.0,
                 gamma: float = 0.99, mode: str = "potential") -> None:
        super().__init__(env)
        autoreset = env.metadata.get("autoreset_mode", AutoresetMode.NEXT_STEP)
        if autoreset not in (AutoresetMode.NEXT_STEP, "NextStep"):
            raise ValueError(f"RiskShapingVector needs NEXT_STEP autoreset, env has {autoreset!r}")
        self.risk = resolve_risk(risk, env)
        self.mode, self.kappa, self.gamma = _check_params(mode, kappa, gamma)
        self._risk_prev = np.zeros(self.num_envs)
        self._reset_next = np.zeros(self.num_envs, dtype=bool)

    def reset(self, *, seed: int | list[int] | None = None,
              options: dict[str, Any] | None = None):
        obs, info = self.env.reset(seed=seed, options=options)
        self._risk_prev = _evaluate_risk(self.risk, np.asarray(obs, dtype=np.float64))
        self._reset_next[:] = False
        info = dict(info)
        info["risk"] = self._risk_prev.copy()
        return obs, info

    def step(self, actions):
        obs, reward, terminated, truncated, info = self.env.step(actions)
        reward = np.asarray(reward, dtype=np.float64)
        terminated = np.asarray(terminated, dtype=bool)
        risk_next = _evaluate_risk(self.risk, np.asarray(obs, dtype=np.float64))
        if self.mode == "potential":
            phi_next = np.where(terminated, 0.0, -self.kappa * risk_next)
            shaping = self.gamma * phi_next + self.kappa * self._risk_prev
        else:
            shaping = -self.kappa * self._risk_prev
        # a reset step (after an episode ended) carries no transition: no shaping
        shaping = np.where(self._reset_next, 0.0, shaping)
        self._risk_prev = risk_next
        self._reset_next = terminated | np.asarray(truncated, dtype=bool)
        info = dict(info)
        info["reward_unshaped"] = reward
        info["shaping"] = shaping
        info["risk"] = risk_next
        return obs, reward + shaping, terminated, truncated, info


class RiskShapingVecEnv(VecEnvWrapper):
    """Risk shaping of a stable-baselines3 ``VecEnv`` (same-step autoreset).

    Same parameters as :class:`RiskShaping`.  For a finished episode, s' is
    ``info["terminal_observation"]``; Phi(s') = 0 unless ``info["TimeLimit.truncated"]``;
    the potential then restarts from the returned (reset) observation.  Every info dict
    gains ``"reward_unshaped"``, ``"shaping"`` and ``"risk"`` (of s').
    """

    def __init__(self, venv: VecEnv, risk: RiskFunction | str, *, kappa: float = 1.0,
                 gamma: float = 0.99, mode: str = "potential") -> None:
        super().__init__(venv)
        self.risk = resolve_risk(risk, _native(venv) if isinstance(risk, str) else None)
        self.mode, self.kappa, self.gamma = _check_params(mode, kappa, gamma)
        self._risk_prev = np.zeros(self.num_envs)

    def reset(self) -> np.ndarray:
        obs = self.venv.reset()
        self._risk_prev = _evaluate_risk(self.risk, np.asarray(obs, dtype=np.float64))
        return obs

    def step_wait(self):
        obs, reward, dones, infos = self.venv.step_wait()
        obs64 = np.asarray(obs, dtype=np.float64)
        nxt = obs64.copy()
        terminal = np.zeros(self.num_envs, dtype=bool)
        for i in np.flatnonzero(dones):
            nxt[i] = infos[i]["terminal_observation"]
            terminal[i] = not infos[i].get("TimeLimit.truncated", False)
        risk_next = _evaluate_risk(self.risk, nxt)
        if self.mode == "potential":
            phi_next = np.where(terminal, 0.0, -self.kappa * risk_next)
            shaping = self.gamma * phi_next + self.kappa * self._risk_prev
        else:
            shaping = -self.kappa * self._risk_prev
        self._risk_prev = risk_next
        if np.any(dones):
            self._risk_prev = self._risk_prev.copy()
            self._risk_prev[dones] = _evaluate_risk(self.risk, obs64[dones])
        reward64 = np.asarray(reward, dtype=np.float64)
        for i, info in enumerate(infos):
            info["reward_unshaped"] = float(reward64[i])
            info["shaping"] = float(shaping[i])
            info["risk"] = float(risk_next[i])
        return obs, (reward64 + shaping).astype(np.float32), dones, infos


def _native(venv: Any) -> Any:
    """The offshore vector env under SB3 wrappers and the adapter (for risk='lsl')."""
    for _ in range(10):
        if hasattr(venv, "task"):
            return venv
        venv = getattr(venv, "venv", None)
        if venv is None:
            break
    raise TypeError("risk='lsl' or 'table' needs an offshore env under the SB3 VecEnv")
