"""A residual policy on top of a task's tuned LQR+ff: a = clip(u_base(obs) + s pi(obs), -1, 1).

Residual policy learning (Silver, Allen, Tenenbaum & Kaelbling 2018, "Residual Policy
Learning", arXiv:1812.06298; Johannink et al. 2019, "Residual Reinforcement Learning for
Robot Control", ICRA) learns a correction pi to a fixed controller rather than the whole
policy.  Here the base is the task's tuned LQR+ff (:func:`agents.suite.task_controllers`,
``agents/hyperparams/lqr.yml``) and the learner is :class:`~agents.learners.PPOLagrangian`
with a budget on the per-episode exceedance probability.  SB3's orthogonal initialisation
gives the action head a gain of 0.01, so pi starts near zero and the first policy is the
baseline itself: the constraint starts near the baseline's risk, where it is (nearly)
feasible, instead of at plain PPO's initial risk of ~1 (the multiplier then grows to ~84,
issue 12's first PPO-Lagrangian).

* :class:`ResidualVecEnv` -- the env seen by the learner: its action is the residual;
* :class:`ResidualPolicy` -- the batched controller obs -> action of a trained residual
  (what the suite evaluates);
* :func:`base_controller` -- the tuned LQR+ff of the task of an env id (or the one of given
  gains, ``residual_gains`` in the YAML), with its record.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper

from offshore_gym.validators import check_real

__all__ = ["ResidualPolicy", "ResidualVecEnv", "base_controller", "check_gains",
           "residual_wrapper"]


def base_controller(env_id: str, kind: str = "lqr_ff",
                    gains: dict[str, float] | None = None) -> tuple[Any, dict[str, Any]]:
    """The ``kind`` controller of the suite task with Gymnasium id ``env_id`` (a task name
    works too) and its description ``{"kind", "R_scale", "Qv_scale", "task"}``: the task's
    tuned one (``agents/hyperparams/lqr.yml``), or with ``gains`` (``{"R_scale",
    "Qv_scale"}``, e.g. those recorded beside a trained residual) the one designed with
    those.

    Raises
    ------
    ValueError
        If ``env_id`` is not a suite task (the message lists them), ``kind`` is unknown or
        ``gains`` lacks a key.
    """
    from agents.suite import get_task, task_controllers
    from agents.suite_episodes import make_vector_env
    from agents.suite_tuning import lqr_controller

    if kind not in ("lqr", "lqr_ff"):
        raise ValueError(f"base kind must be 'lqr' or 'lqr_ff', got {kind!r}")
    task = get_task(env_id)
    if gains is None:
        ctrls, info = task_controllers(task, ppo=False)
        return ctrls[kind], {**info[kind], "task": task.name}
    gains = check_gains("gains", gains)
    venv = make_vector_env(task.id, 1)
    try:
        ctrl = lqr_controller(venv, kind, gains["R_scale"], gains["Qv_scale"])
    finally:
        venv.close()
    return ctrl, {"kind": kind, **gains, "task": task.name}


def check_gains(name: str, gains: object) -> dict[str, float]:
    """``{"R_scale": r, "Qv_scale": q}`` with r, q > 0 (exactly those keys), as floats; a
    ValueError / TypeError naming ``name`` otherwise."""
    if not isinstance(gains, dict) or set(gains) != {"R_scale", "Qv_scale"}:
        raise ValueError(f"{name} must be a mapping with exactly the keys R_scale and "
                         f"Qv_scale, got {gains!r}")
    return {k: check_real(f"{name}.{k}", gains[k], 0.0, low_open=True)
            for k in ("R_scale", "Qv_scale")}


def _combine(base: np.ndarray, residual: np.ndarray, scale: float) -> np.ndarray:
    """clip(base + scale clip(residual, -1, 1), -1, 1) as float32; ValueError on NaN."""
    res = np.asarray(residual, dtype=np.float64)
    if not np.all(np.isfinite(res)):
        raise ValueError(f"the residual policy returned non-finite actions "
                         f"({int(np.sum(~np.isfinite(res)))} of {res.size} entries)")
    a = np.asarray(base, dtype=np.float64) + scale * np.clip(res, -1.0, 1.0)
    return np.clip(a, -1.0, 1.0).astype(np.float32)


class ResidualVecEnv(VecEnvWrapper):
    """The learner's action is the residual r; the wrapped env gets clip(u_base(obs) + s r).

    Parameters
    ----------
    venv : VecEnv
        Observations in the env's own units (the layout the base controller reads).
    base : callable
        Batched obs (N, obs_dim) -> actions (N, n_act) in [-1, 1].
    scale : float
        s > 0: the largest correction, in units of the normalized action.
    """

    def __init__(self, venv: VecEnv, base: Any, scale: float = 1.0) -> None:
        super().__init__(venv)
        if not callable(base):
            raise TypeError(f"base must be a batched callable, got {type(base).__name__}")
        self.base = base
        self.scale = check_real("scale", scale, 0.0, low_open=True)
        self._obs: np.ndarray | None = None

    def reset(self) -> np.ndarray:
        self._obs = self.venv.reset()
        return self._obs

    def step_async(self, actions: np.ndarray) -> None:
        if self._obs is None:
            raise RuntimeError("ResidualVecEnv.step_async before reset")
        self.venv.step_async(_combine(self.base(self._obs), actions, self.scale))

    def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict[str, Any]]]:
        obs, rew, done, infos = self.venv.step_wait()
        self._obs = obs  # after a done: the reset observation of the next episode (SB3)
        return obs, rew, done, infos


class ResidualPolicy:
    """obs (N, obs_dim) or (obs_dim,) -> clip(u_base(obs) + s mean_pi(obs), -1, 1).

    Parameters
    ----------
    base : callable
        The base controller (batched).
    model : SB3 model
        The trained residual (deterministic action = the clipped mean).
    scale : float
        s of training (:class:`ResidualVecEnv`).
    name : str
        Shown by ``repr`` (the suite's controller description).
    """

    def __init__(self, base: Any, model: Any, scale: float, name: str = "residual") -> None:
        self.base, self.model = base, model
        self.scale = check_real("scale", scale, 0.0, low_open=True)
        self.name = name

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs)
        res = self.model.predict(obs.astype(np.float32), deterministic=True)[0]
        return _combine(self.base(obs), res, self.scale)

    def __repr__(self) -> str:
        return f"ResidualPolicy({self.name}, scale={self.scale:g}, base={self.base!r})"


def residual_wrapper(venv: VecEnv, task: str, scale: float = 1.0, base: str = "lqr_ff",
                     gains: dict[str, float] | None = None) -> ResidualVecEnv:
    """:class:`ResidualVecEnv` on the ``base`` of ``task`` (a suite task name or id; its
    tuned gains, or ``gains``, :func:`base_controller`): the form rl-zoo3's
    ``vec_env_wrapper`` hyperparameter calls, ``wrapper(venv, **kwargs)``
    (``vec_env_wrapper: [{agents.learners.residual.residual_wrapper: {task: ...}}]``)."""
    ctrl, _ = base_controller(task, base, gains)
    return ResidualVecEnv(venv, ctrl, scale)
