"""A learned safety critic: P(an exceedance within the next h seconds | observation, policy).

Following the safety critic of Srinivasan et al. 2020 ("Learning to be Safe: Deep RL with a
Safety Critic", arXiv:2010.14603) and the risk critic Q_risk of Thananjeyan et al. 2021
("Recovery RL", IEEE RA-L 6(3)), a small network estimates the probability of a future
constraint violation under the policy that generated the data.  Where those papers fit a
discounted Bellman target, the horizon here is finite and fixed (the closed-loop event of
:mod:`analysis.risk.closed_loop`), so the target is the Monte Carlo label itself:

    y_t = 1  if info["cost"] = 1 at one of the steps t + 1 .. t + n_h of the same episode
             (a termination counts: the fail limits lie beyond the cost limits),
    y_t = 0  if n_h steps follow without a cost,

and windows cut by a truncation are dropped (censored).  A binary cross-entropy fit of an
MLP on (obs scaled by the env's reference scales) -> logit estimates E[y | obs], the
closed-loop risk.  Calibration: Platt scaling (Platt 1999) -- a logistic map a z + b of the
logit z fitted on a held-out fifth of the episodes (Guo et al. 2017 show that deep
classifiers need it).  Cost: one small MLP forward pass per batch.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from offshore_gym.validators import check_int, check_real

__all__ = ["SafetyCritic", "future_exceedance_labels", "rollout_dataset"]


def future_exceedance_labels(cost: np.ndarray, terminated: np.ndarray, truncated: np.ndarray,
                             n_h: int) -> np.ndarray:
    """Labels (T, N) in {0, 1} or -1 (censored) of every step of N parallel episodes.

    ``cost``, ``terminated``, ``truncated`` are (T, N): row t holds the outcome of the step
    taken from observation t (its cost, whether it ended the episode).  Observation t gets
    1 if a cost occurs in rows t .. t + n_h - 1 before the episode ends (a termination
    counts as a cost), 0 if n_h rows follow without one inside the episode, -1 otherwise.
    """
    cost = np.asarray(cost, dtype=bool) | np.asarray(terminated, dtype=bool)
    end = np.asarray(terminated, dtype=bool) | np.asarray(truncated, dtype=bool)
    n_h = check_int("n_h", n_h, 1)
    t_len, n = cost.shape
    out = np.full((t_len, n), -1, dtype=np.int8)
    for j in range(n):
        # scanning backwards: steps to the next cost and to the episode end (in-episode)
        next_cost, next_end = np.inf, np.inf
        for t in range(t_len - 1, -1, -1):
            if end[t, j]:
                next_end = t
                next_cost = np.inf
            if cost[t, j]:
                next_cost = t
            if next_cost - t < n_h:
                out[t, j] = 1
            elif (next_end < np.inf and next_end - t >= n_h - 1) or (
                    next_end == np.inf and t + n_h <= t_len):
                out[t, j] = 0
    return out


def rollout_dataset(env_id: str, policy: Callable[[np.ndarray], Any], horizon: float, *,
                    n_envs: int = 32, n_steps: int = 800, seed: int = 0,
                    **env_kwargs: Any) -> dict[str, np.ndarray]:
    """Observations and future-exceedance labels of rollouts of ``policy``.

    ``n_envs`` episodes of the native vector env (seeded from ``seed``), ``n_steps`` steps
    each; returns ``obs`` (M, obs_dim), ``label`` (M,) and ``episode`` (M,) (the episode's
    index, for splits by episode), censored windows and the autoreset steps dropped.
    """
    import gymnasium

    n_envs = check_int("n_envs", n_envs, 1)
    n_steps = check_int("n_steps", n_steps, 1)
    horizon = check_real("horizon", horizon, 0.0, low_open=True)  # before the env exists
    venv = gymnasium.make_vec(env_id, num_envs=n_envs, vectorization_mode="vector_entry_point",
                              **env_kwargs)
    task = venv.unwrapped.task
    n_h = max(1, int(np.ceil(horizon / task.control_interval - 1e-9)))
    obs, _ = venv.reset(seed=seed)
    rows_obs, rows_cost, rows_term, rows_trunc, rows_valid, rows_ep = [], [], [], [], [], []
    episode = np.arange(n_envs)
    next_ep = n_envs
    valid = np.ones(n_envs, dtype=bool)
    for _ in range(n_steps):
        act = np.asarray(policy(obs), dtype=np.float32)
        if not np.all(np.isfinite(act)):
            raise FloatingPointError("policy returned a non-finite action")
        nxt, _, term, trunc, info = venv.step(act)
        rows_obs.append(np.asarray(obs, dtype=np.float64))
        rows_cost.append(np.asarray(info["cost"]) > 0)
        rows_term.append(term & valid)
        rows_trunc.append((trunc | ~valid) & ~(term & valid))
        rows_valid.append(valid.copy())
        rows_ep.append(episode.copy())
        done = term | trunc
        # NEXT_STEP autoreset: the step after a done is a reset step (not a transition)
        valid = ~(done & valid)
        fresh = ~valid
        episode = np.where(fresh & done, np.arange(next_ep, next_ep + n_envs), episode)
        next_ep += n_envs
        obs = nxt
    venv.close()
    labels = future_exceedance_labels(np.array(rows_cost), np.array(rows_term),
                                      np.array(rows_trunc), n_h)
    keep = np.array(rows_valid) & (labels >= 0)
    return {"obs": np.array(rows_obs)[keep], "label": labels[keep].astype(np.float64),
            "episode": np.array(rows_ep)[keep], "n_h": np.array(n_h)}


class SafetyCritic:
    """An MLP classifier obs -> P(exceedance within the horizon), Platt-calibrated.

    Parameters
    ----------
    scale : sequence of float
        Divisors of the observation entries (``agents.ppo.observation_scale(task)``).
    hidden : sequence of int
        Hidden layer widths (tanh).
    seed : int
        Initialisation and minibatch order (torch Generator).
    """

    def __init__(self, scale: Sequence[float], hidden: Sequence[int] = (64, 64),
                 seed: int = 0) -> None:
        import torch

        self.scale = np.asarray(scale, dtype=np.float64)
        if self.scale.ndim != 1 or not np.all(self.scale > 0):
            raise ValueError(f"scale must be a vector of positive numbers, got {scale!r}")
        self.hidden = tuple(check_int("hidden", h, 1) for h in hidden)
        self.seed = check_int("seed", seed, 0)
        gen = torch.Generator().manual_seed(self.seed)
        layers: list[Any] = []
        width = self.scale.size
        for h in self.hidden:
            lin = torch.nn.Linear(width, h)
            with torch.no_grad():
                lin.weight.copy_(torch.randn(lin.weight.shape, generator=gen)
                                 / np.sqrt(width))
                lin.bias.zero_()
            layers += [lin, torch.nn.Tanh()]
            width = h
        layers.append(torch.nn.Linear(width, 1))
        self.net = torch.nn.Sequential(*layers).double()
        self.platt = (1.0, 0.0)
        self._torch = torch

    def _logit(self, obs: np.ndarray) -> np.ndarray:
        torch = self._torch
        x = torch.as_tensor(np.atleast_2d(obs) / self.scale, dtype=torch.float64)
        with torch.no_grad():
            return self.net(x)[:, 0].numpy()

    def __call__(self, obs: Any) -> np.ndarray:
        """Calibrated probabilities (N,) of observations (N, obs_dim)."""
        a, b = self.platt
        return 1.0 / (1.0 + np.exp(-(a * self._logit(np.asarray(obs, dtype=np.float64)) + b)))

    def fit(self, obs: np.ndarray, label: np.ndarray, episode: np.ndarray | None = None, *,
            epochs: int = 30, batch_size: int = 512, lr: float = 3e-3,
            calibration_fraction: float = 0.2) -> dict[str, float]:
        """Binary cross-entropy fit (Adam), then Platt scaling on held-out episodes.

        Returns the training and calibration log-losses.
        """
        torch = self._torch
        obs = np.asarray(obs, dtype=np.float64)
        y = np.asarray(label, dtype=np.float64)
        if obs.ndim != 2 or obs.shape[1] != self.scale.size or y.shape != (obs.shape[0],):
            raise ValueError(f"obs must be (M, {self.scale.size}) and label (M,), got "
                             f"{obs.shape} and {y.shape}")
        epochs = check_int("epochs", epochs, 1)
        frac = check_real("calibration_fraction", calibration_fraction, 0.0, 1.0,
                          low_open=True, high_open=True)
        ep = np.arange(obs.shape[0]) if episode is None else np.asarray(episode)
        rng = np.random.default_rng(self.seed)
        eps = np.unique(ep)
        cal_eps = rng.choice(eps, max(1, int(round(frac * eps.size))), replace=False)
        cal = np.isin(ep, cal_eps)
        x = torch.as_tensor(obs[~cal] / self.scale)
        t = torch.as_tensor(y[~cal])
        opt = torch.optim.Adam(self.net.parameters(), lr=lr)
        gen = torch.Generator().manual_seed(self.seed)
        loss_fn = torch.nn.BCEWithLogitsLoss()
        for _ in range(epochs):
            perm = torch.randperm(x.shape[0], generator=gen)
            for i in range(0, x.shape[0], batch_size):
                idx = perm[i:i + batch_size]
                opt.zero_grad()
                loss = loss_fn(self.net(x[idx])[:, 0], t[idx])
                loss.backward()
                opt.step()
        with torch.no_grad():
            train_loss = float(loss_fn(self.net(x)[:, 0], t))
        z = torch.as_tensor(self._logit(obs[cal]))
        yc = torch.as_tensor(y[cal])
        ab = torch.tensor([1.0, 0.0], dtype=torch.float64, requires_grad=True)
        lbfgs = torch.optim.LBFGS([ab], max_iter=100)

        def closure() -> Any:
            lbfgs.zero_grad()
            val = loss_fn(ab[0] * z + ab[1], yc)
            val.backward()
            return val

        lbfgs.step(closure)
        self.platt = (float(ab[0].detach()), float(ab[1].detach()))
        with torch.no_grad():
            cal_loss = float(loss_fn(ab[0] * z + ab[1], yc))
        return {"train_logloss": train_loss, "calibration_logloss": cal_loss,
                "n_train": int((~cal).sum()), "n_calibration": int(cal.sum())}

    def save(self, path: str | os.PathLike) -> None:
        """Weights (``.pt``) and a JSON of the configuration beside them."""
        torch = self._torch
        p = Path(path)
        torch.save(self.net.state_dict(), p.with_suffix(".pt"))
        p.with_suffix(".json").write_text(json.dumps({
            "scale": self.scale.tolist(), "hidden": list(self.hidden), "seed": self.seed,
            "platt": list(self.platt)}, indent=2))

    @classmethod
    def load(cls, path: str | os.PathLike) -> SafetyCritic:
        import torch

        p = Path(path)
        for f in (p.with_suffix(".json"), p.with_suffix(".pt")):
            if not f.is_file():
                raise FileNotFoundError(f"safety critic file {f} does not exist")
        cfg = json.loads(p.with_suffix(".json").read_text())
        critic = cls(cfg["scale"], cfg["hidden"], cfg["seed"])
        critic.net.load_state_dict(torch.load(p.with_suffix(".pt"), weights_only=True))
        critic.platt = tuple(cfg["platt"])
        return critic

    def __repr__(self) -> str:
        return f"SafetyCritic(hidden={self.hidden}, platt={self.platt})"
