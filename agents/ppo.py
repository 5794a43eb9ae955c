"""PPO (stable-baselines3) on the native vector environment: the pieces rl_zoo3 is run with.

:func:`train` trains PPO through rl_zoo3's ExperimentManager
(:func:`agents.training.train_algorithm`, ``algo="ppo"``): the hyperparameters of an
environment id come from ``agents/hyperparams/ppo.yml`` (the rl-baselines3-zoo layout),
overridden by the caller's, and PPO runs on ``gymnasium.make_vec(env_id, num_envs=n_envs)``
seen through :class:`offshore_gym.envs.SB3VecEnvAdapter` (one batched step for all
sub-envs), optionally with risk shaping (:mod:`agents.shaping`).  This module holds what
that run is made of: the hyperparameter checks, the env (:func:`make_env`), the policy's
scaling layer, the learning curve, the progress bar, the checkpoints and their identity.
Everything a rerun needs is written to ``out_dir``:

==========================  ===============================================================
``model.zip``               the final model (``PPO.load``)
``config.yml``              the resolved configuration: hyperparameters, env kwargs, shaping
``seed.txt``                the seed
``command.txt``             the exact command line (``sys.argv``) and the equivalent call
``<env_id>/``               the zoo's record: config.yml, args.yml, command.txt
``learning_curve.csv/png``  per rollout: timesteps, mean training return (unshaped) and
                            length of the episodes finished in it; per evaluation: the mean
                            eval return
``evaluations.npz``         SB3's EvalCallback record (deterministic policy, separate env)
``best_model.zip``          best model on the evaluation env
``checkpoints/``            ``ppo_<steps>_steps.zip`` every ``checkpoint_freq`` steps and at
                            the end, ``identity.json`` (the configuration that wrote them)
==========================  ===============================================================

If ``out_dir/checkpoints`` holds a checkpoint, training resumes from the latest one and
runs to the requested total number of timesteps.

The policy network's input is the observation divided by fixed reference scales of the
environment (``task.reference_scale``: x_crit, alpha_crit and the velocities of those
amplitudes at the natural frequencies; 1 for cos phi, sin phi), a parameter-free first
layer (:class:`ScaledObservation`) stored in the zip, so a saved model needs no separate
normalization statistics.  The YAML names it as the zoo's ``env_wrapper``
(``ScaleObservation``); ``python -m rl_zoo3.train`` applies that wrapper to the env, the
project's experiment realises it as this layer, with the same scales.

Determinism: ``torch.set_num_threads(1)``, ``device="cpu"`` and SB3's ``seed`` (which
seeds torch, NumPy's legacy global generator for SB3 internals, and the env through the
adapter) make two runs with one seed identical.

Command line: ``offshore-gym train --env OffshoreCrane-v0 --timesteps 200000 --seed 0
--out runs/ppo_crane`` (:mod:`agents.training`).
"""

from __future__ import annotations

import csv
import math
import os
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import gymnasium
import numpy as np
import torch
import yaml
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback, EvalCallback
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor

import offshore_gym  # noqa: F401  (registers the environments)
from offshore_gym.validators import check_int

__all__ = [
    "HYPERPARAMS_FILE",
    "ScaledObservation",
    "load_hyperparams",
    "resolve_hyperparams",
    "make_env",
    "train",
]

#: The zoo-style hyperparameter file.
HYPERPARAMS_FILE = Path(__file__).parent / "hyperparams" / "ppo.yml"

# keys of the YAML file that are not PPO() keywords
_META_KEYS = ("n_envs", "n_timesteps", "policy", "policy_kwargs", "env_wrapper")
#: The zoo's name of the observation scaling; the native trainer realises it as the
#: policy's first layer (ScaledObservation) with the same scales.
SCALE_WRAPPER = "offshore_gym.integrations.wrappers.ScaleObservation"
_PPO_KEYS = ("n_steps", "batch_size", "gamma", "gae_lambda", "learning_rate", "ent_coef",
             "clip_range", "n_epochs", "max_grad_norm", "vf_coef", "target_kl",
             "normalize_advantage", "use_sde", "sde_sample_freq")


class ScaledObservation(BaseFeaturesExtractor):
    """Features = observation / scale (a fixed, parameter-free first layer).

    Parameters
    ----------
    observation_space : gymnasium.spaces.Box
    scale : sequence of float
        One positive scale per observation component.
    """

    def __init__(self, observation_space: gymnasium.spaces.Box, scale: Sequence[float]) -> None:
        scale = np.asarray(scale, dtype=np.float32)
        if scale.shape != observation_space.shape or not np.all(scale > 0):
            raise ValueError(f"scale must be {observation_space.shape} positive numbers, "
                             f"got {scale.tolist()}")
        super().__init__(observation_space, features_dim=int(scale.size))
        self.register_buffer("inv_scale", torch.as_tensor(1.0 / scale))

    def forward(self, observations: torch.Tensor) -> torch.Tensor:
        return observations * self.inv_scale


def observation_scale(task: Any) -> list[float]:
    """Reference scale of each observation component of an offshore env's ``task`` (the
    scales of :class:`offshore_gym.integrations.wrappers.ScaleObservation`)."""
    from offshore_gym.integrations.wrappers import observation_scale as scale_of

    return [float(v) for v in scale_of(task)]


def _check_env_wrapper(value: Any) -> None:
    """The native vector env takes no single-env wrappers: only the observation scaling
    (realised as the policy's first layer) is accepted.  (rl_zoo3.train's own DummyVecEnv
    of single envs takes any.)"""
    names = [value] if isinstance(value, str) else list(value or [])
    if any(n != SCALE_WRAPPER for n in names):
        raise ValueError(f"env_wrapper: the native vector env of offshore-gym train accepts "
                         f"only {SCALE_WRAPPER!r} (applied as the policy's first layer), got "
                         f"{value!r}; train other wrappers through rl_zoo3.train")


def load_hyperparams(env_id: str, path: str | os.PathLike | None = None) -> dict[str, Any]:
    """The hyperparameters of ``env_id`` from the zoo-style YAML file."""
    path = HYPERPARAMS_FILE if path is None else Path(path)
    with open(path) as fh:
        table = yaml.safe_load(fh)
    if env_id not in table:
        raise ValueError(f"no hyperparameters for env_id {env_id!r} in {path} "
                         f"(has {sorted(table)})")
    return dict(table[env_id])


def _linear_schedule(initial: float) -> Callable[[float], float]:
    def schedule(progress_remaining: float) -> float:
        return progress_remaining * initial

    return schedule


def _schedule(name: str, value: Any) -> float | Callable[[float], float]:
    """A number, or zoo's "lin_<x>" string for a linear decay to zero."""
    if isinstance(value, str):
        if value.startswith("lin_"):
            return _linear_schedule(float(value[4:]))
        raise ValueError(f"{name} must be a number or 'lin_<number>', got {value!r}")
    return float(value)


def _policy_kwargs(text: str | dict | None) -> dict[str, Any]:
    """rl-zoo's policy_kwargs string (or a dict) parsed by the whitelist of
    :func:`agents.loading.parse_policy_kwargs`: nothing is evaluated."""
    from agents.loading import parse_policy_kwargs

    if text is not None and not isinstance(text, (str, dict)):
        raise TypeError(f"policy_kwargs must be a string or a dict, got {text!r}")
    return parse_policy_kwargs(text)


def make_env(env_id: str, n_envs: int, env_kwargs: dict[str, Any] | None = None,
             risk_shaping: dict[str, Any] | None = None, gamma: float = 0.99) -> Any:
    """The native vector env (optionally risk-shaped) as an SB3 VecEnv with episode stats."""
    from offshore_gym.envs import SB3VecEnvAdapter

    venv = gymnasium.make_vec(env_id, num_envs=n_envs, vectorization_mode="vector_entry_point",
                              **(env_kwargs or {}))
    # the adapter records the episodes as VecMonitor would, inside the shaping: the returns
    # of the learning curve and SB3's ep_rew_mean are the task's own, unshaped returns
    env = SB3VecEnvAdapter(venv)
    if risk_shaping:
        from agents.shaping import RiskShapingVecEnv

        opts = dict(risk_shaping)
        opts.setdefault("gamma", gamma)
        env = RiskShapingVecEnv(env, **opts)
    return env


class _Progress(BaseCallback):
    """tqdm bar over the timesteps of this run (stable-baselines3's own bar needs rich).

    The bar starts after the first rollout: the first steps pay for loading the compiled
    kernels and torch's first passes, and a bar started before them shows an ETA of hours.
    """

    def __init__(self, total: int, initial: int, desc: str = "PPO") -> None:
        super().__init__()
        self.total, self.initial, self.desc = total, initial, desc
        self.bar: Any = None

    def _on_step(self) -> bool:
        if self.bar is not None:
            self.bar.update(self.training_env.num_envs)
        return True

    def _on_rollout_end(self) -> None:
        if self.bar is None:
            from tqdm.auto import tqdm

            self.bar = tqdm(total=self.total, initial=min(self.num_timesteps, self.total),
                            unit="step", desc=self.desc)

    def _on_training_end(self) -> None:
        if self.bar is not None:
            self.bar.close()


class _Curve(BaseCallback):
    """Learning curve rows: per rollout the training returns, per evaluation the eval return."""

    def __init__(self, rows: list[dict[str, float]], eval_cb: EvalCallback | None) -> None:
        super().__init__()
        self.rows = rows
        self.eval_cb = eval_cb
        self._n_eval = 0
        self._episodes: list[tuple[float, int]] = []

    def _on_step(self) -> bool:
        for info in self.locals.get("infos", []):
            ep = info.get("episode")
            if ep is not None:
                self._episodes.append((float(ep["r"]), int(ep["l"])))
        return True

    def _on_rollout_end(self) -> None:
        row: dict[str, float] = {"timesteps": self.num_timesteps, "kind": "train"}
        if self._episodes:
            r = np.array([e[0] for e in self._episodes])
            row.update(mean_return=float(r.mean()), n_episodes=len(r),
                       mean_length=float(np.mean([e[1] for e in self._episodes])))
        else:
            row.update(mean_return=math.nan, n_episodes=0, mean_length=math.nan)
        self._episodes = []
        self.rows.append(row)
        self._eval_row()

    def _eval_row(self) -> None:
        cb = self.eval_cb
        if cb is not None and len(cb.evaluations_timesteps) > self._n_eval:
            self._n_eval = len(cb.evaluations_timesteps)
            res = np.asarray(cb.evaluations_results[-1], dtype=float)
            lens = np.asarray(cb.evaluations_length[-1], dtype=float)
            self.rows.append({"timesteps": int(cb.evaluations_timesteps[-1]), "kind": "eval",
                              "mean_return": float(res.mean()), "n_episodes": int(res.size),
                              "mean_length": float(lens.mean())})

    def _on_training_end(self) -> None:
        self._eval_row()


_CURVE_FIELDS = ("timesteps", "kind", "mean_return", "n_episodes", "mean_length")


def _read_curve(path: Path) -> list[dict[str, Any]]:
    if not path.exists():
        return []
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def _write_curve(rows: list[dict[str, Any]], out: Path, title: str) -> None:
    from offshore_gym.cli.output import atomic_path

    with atomic_path(out / "learning_curve.csv") as tmp, open(tmp, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=_CURVE_FIELDS)
        w.writeheader()
        for r in rows:
            w.writerow({k: r.get(k, "") for k in _CURVE_FIELDS})
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.5))
    plotted = 0
    for kind, style, label in (("train", "-", "training episodes (unshaped return)"),
                               ("eval", "o-", "evaluation (deterministic)")):
        pts = [(float(r["timesteps"]), float(r["mean_return"])) for r in rows
               if r.get("kind") == kind and r.get("mean_return") not in ("", None)
               and math.isfinite(float(r["mean_return"]))]
        if pts:
            ax.plot(*zip(*pts, strict=True), style, label=label, ms=3)
            plotted += 1
    ax.set_xlim(0, 1.05 * max((float(r["timesteps"]) for r in rows), default=1.0))
    ax.set_xlabel("timesteps")
    ax.set_ylabel("mean episode return")
    if plotted:
        ax.set_title(title)
        ax.legend(fontsize=8)
    else:
        steps = max((float(r["timesteps"]) for r in rows), default=0.0)
        ax.set_title(f"{title}\nno episode finished in {steps:.0f} steps: nothing to plot yet",
                     fontsize=9)
        ax.set_yticks([])
    fig.tight_layout()
    with atomic_path(out / "learning_curve.png") as tmp:
        fig.savefig(tmp, dpi=100)
    plt.close(fig)


def _checkpoints(ckpt_dir: Path, prefix: str = "ppo") -> list[tuple[Path, int]]:
    """``<prefix>_<steps>_steps.zip`` files, newest (most steps) first."""
    import re

    pattern = re.compile(rf"{re.escape(prefix)}_(\d+)_steps")
    found = [(p, int(m.group(1))) for p in ckpt_dir.glob(f"{prefix}_*_steps.zip")
             if (m := pattern.fullmatch(p.stem))]
    return sorted(found, key=lambda c: -c[1])


def _readable_checkpoint(path: Path) -> str | None:
    """None when ``path`` is a whole SB3 zip (zip directory and CRCs intact, the policy
    weights and the JSON data present), else the reason it is not."""
    import zipfile

    try:
        with zipfile.ZipFile(path) as zf:
            bad = zf.testzip()
            names = set(zf.namelist())
    except (OSError, zipfile.BadZipFile) as exc:
        return f"not a readable zip ({exc})"
    if bad is not None:
        return f"member {bad} fails its CRC"
    missing = {"data", "policy.pth"} - names
    return f"missing {sorted(missing)}" if missing else None


def _latest_checkpoint(ckpt_dir: Path, prefix: str = "ppo") -> tuple[Path, int] | None:
    """The newest whole checkpoint of ``prefix`` (the algorithm); a corrupt or
    half-written newer one (a killed run) is skipped with a warning that names it."""
    for path, steps in _checkpoints(ckpt_dir, prefix):
        reason = _readable_checkpoint(path)
        if reason is None:
            return path, steps
        warnings.warn(f"checkpoint {path} is unusable ({reason}); resuming from an older "
                      "one", RuntimeWarning, stacklevel=3)
    return None


#: The file beside the checkpoints that says which configuration wrote them.
IDENTITY_FILE = "identity.json"


def _identity(env_id: str, seed: int, hp: dict[str, Any], env_kwargs: dict[str, Any],
              risk_shaping: dict[str, Any] | None, algo: str = "ppo") -> dict[str, Any]:
    """What a checkpoint must share with the run that resumes it: everything that shapes
    the model except the total number of timesteps (a resumed run may go further)."""
    return {"algo": algo, "env_id": env_id, "seed": int(seed),
            "hyperparams": {k: repr(v) for k, v in sorted(hp.items()) if k != "n_timesteps"},
            "env_kwargs": {k: repr(v) for k, v in sorted(env_kwargs.items())},
            "risk_shaping": None if not risk_shaping else {
                k: (getattr(v, "__qualname__", repr(v)) if callable(v) else repr(v))
                for k, v in sorted(risk_shaping.items())}}


def _check_identity(ckpt_dir: Path, identity: dict[str, Any]) -> None:
    """Refuse checkpoints written by another configuration (the differences named)."""
    import json

    from offshore_gym.cli.output import config_hash

    file = ckpt_dir / IDENTITY_FILE
    if not file.exists():
        raise ValueError(f"out_dir: {ckpt_dir} holds checkpoints without {IDENTITY_FILE}; "
                         "their configuration is unknown, so they are not resumed (use "
                         "another out_dir or remove them)")
    old = json.loads(file.read_text())
    if old.get("config_hash") == config_hash(identity):
        return
    diffs = []
    for key in sorted(set(old.get("identity", {})) | set(identity)):
        a, b = old.get("identity", {}).get(key), identity.get(key)
        if isinstance(a, dict) and isinstance(b, dict):
            diffs += [f"{key}.{k}: {a.get(k, '(absent)')} -> {b.get(k, '(absent)')}"
                      for k in sorted(set(a) | set(b)) if a.get(k) != b.get(k)]
        elif a != b:
            diffs.append(f"{key}: {a!r} -> {b!r}")
    raise ValueError(f"out_dir: the checkpoints in {ckpt_dir} belong to another configuration "
                     f"({'; '.join(diffs) or 'config hash differs'}); use another out_dir")


def _write_identity(ckpt_dir: Path, identity: dict[str, Any]) -> None:
    import json

    from offshore_gym.cli.output import atomic_write_text, config_hash

    ckpt_dir.mkdir(parents=True, exist_ok=True)
    atomic_write_text(ckpt_dir / IDENTITY_FILE, json.dumps(
        {"config_hash": config_hash(identity), "identity": identity}, indent=1) + "\n")


def _check_hyperparams(hp: dict[str, Any]) -> None:
    """Ranges of the numeric hyperparameters (a ValueError naming the key, before PPO's
    own assertions)."""
    from offshore_gym.validators import check_real

    for key in ("n_envs", "n_steps", "batch_size", "n_epochs"):
        if key in hp:
            hp[key] = check_int(key, hp[key], 1)
    if "n_timesteps" in hp:
        hp["n_timesteps"] = check_int("n_timesteps", hp["n_timesteps"], 1)
    if "n_steps" in hp and "n_envs" in hp and hp["n_steps"] * hp["n_envs"] < 2:
        raise ValueError(f"n_steps * n_envs must be > 1 (advantage normalisation), got "
                         f"n_steps={hp['n_steps']}, n_envs={hp['n_envs']}")
    for key, low, high in (("gamma", 0.0, 1.0), ("gae_lambda", 0.0, 1.0),
                           ("vf_coef", 0.0, None), ("ent_coef", 0.0, None),
                           ("max_grad_norm", 0.0, None)):
        if key in hp and not isinstance(hp[key], str):
            hp[key] = check_real(key, hp[key], low, high)


def resolve_hyperparams(env_id: str, overrides: dict[str, Any] | None = None,
                        path: str | os.PathLike | None = None, *,
                        ignore: tuple[str, ...] = ()) -> dict[str, Any]:
    """The hyperparameters of ``env_id`` from the file, updated by ``overrides``.

    ``ignore`` names keys of the file's entry that are not PPO keywords (e.g.
    ``risk_shaping``, which the caller reads itself): they are dropped before the checks.

    Raises
    ------
    TypeError
        For an override that is not a hyperparameter.
    ValueError
        For an unknown key in the file.
    """
    hp = load_hyperparams(env_id, path)
    for k in ignore:
        hp.pop(k, None)
    if overrides:
        unknown = set(overrides) - set(_META_KEYS) - set(_PPO_KEYS)
        if unknown:
            raise TypeError(f"unknown hyperparameters {sorted(unknown)}")
        hp.update(overrides)
    unknown = set(hp) - set(_META_KEYS) - set(_PPO_KEYS)
    if unknown:
        raise ValueError(f"unknown keys {sorted(unknown)} for {env_id!r} in the hyperparameter "
                         "file")
    _check_env_wrapper(hp.get("env_wrapper"))
    _check_hyperparams(hp)
    return hp


def _ppo_kwargs(hp: dict[str, Any]) -> dict[str, Any]:
    """The PPO() keywords of the hyperparameters (zoo's "lin_<x>" as linear schedules)."""
    ppo_kwargs = {k: hp[k] for k in _PPO_KEYS if k in hp}
    for k in ("learning_rate", "clip_range"):
        if k in ppo_kwargs:
            ppo_kwargs[k] = _schedule(k, ppo_kwargs[k])
    return ppo_kwargs


def train(
    env_id: str = "OffshoreCrane-v0",
    timesteps: int | None = None,
    seed: int = 0,
    out_dir: str | os.PathLike = "runs/ppo",
    risk_shaping: dict[str, Any] | None = None,
    *,
    hyperparams: dict[str, Any] | None = None,
    hyperparams_file: str | os.PathLike | None = None,
    env_kwargs: dict[str, Any] | None = None,
    eval_freq: int = 20_000,
    n_eval_episodes: int = 8,
    checkpoint_freq: int = 50_000,
    progress: bool = True,
    verbose: int = 0,
) -> PPO:
    """Train PPO through rl_zoo3's experiment manager (:func:`agents.training.train_algorithm`
    with ``algo="ppo"``) and write the run's artefacts to ``out_dir`` (module docstring).

    Parameters
    ----------
    env_id : str
        A registered offshore environment id with an entry in the hyperparameter file.
    timesteps : int, optional
        Total environment steps (default: the file's ``n_timesteps``).
    seed : int
        Seed of PPO, torch and the training env (the eval env uses ``seed + 1_000_000``).
    out_dir : path
        Output folder (created; resumed from if it holds checkpoints).
    risk_shaping : dict, optional
        Keyword arguments of :class:`agents.shaping.RiskShapingVecEnv` (``risk``,
        ``kappa``, ``mode``, ``gamma`` defaulting to PPO's gamma); the evaluation env is
        not shaped (it reports the task's own return).  A callable risk is recorded in
        config.yml by its qualified name.
    hyperparams : dict, optional
        Overrides of the file's entries (same keys, e.g. ``{"n_envs": 4,
        "policy_kwargs": "dict(net_arch=[8])"}``).
    hyperparams_file : path, optional
        Another zoo-style YAML file.
    env_kwargs : dict, optional
        Constructor arguments of the environment (sigma, params, forcing, ...).
    eval_freq, checkpoint_freq : int
        Periods in total timesteps of the evaluation and of the checkpoints.
    n_eval_episodes : int
        Episodes per evaluation.
    progress : bool
        Show a tqdm bar.
    verbose : int
        SB3 verbosity.

    Returns
    -------
    PPO
        The trained model.
    """
    from agents.training import train_algorithm

    return train_algorithm("ppo", env_id, timesteps, seed, out_dir, risk_shaping,
                           hyperparams=hyperparams, hyperparams_path=hyperparams_file,
                           env_kwargs=env_kwargs, eval_freq=eval_freq,
                           n_eval_episodes=n_eval_episodes, checkpoint_freq=checkpoint_freq,
                           progress=progress, verbose=verbose)


def _final_evaluation(model: PPO, eval_env: Any, rows: list[dict[str, Any]],
                      n_eval_episodes: int) -> None:
    """An evaluation row at the last timestep when the periodic evaluation did not make
    one there (a short run then still has a point on its curve)."""
    from stable_baselines3.common.evaluation import evaluate_policy

    if any(r.get("kind") == "eval" and float(r["timesteps"]) >= model.num_timesteps
           for r in rows):
        return
    returns, lengths = evaluate_policy(model, eval_env, n_eval_episodes=n_eval_episodes,
                                       deterministic=True, return_episode_rewards=True)
    rows.append({"timesteps": int(model.num_timesteps), "kind": "eval",
                 "mean_return": float(np.mean(returns)), "n_episodes": len(returns),
                 "mean_length": float(np.mean(lengths))})


def _task_of(env: Any) -> Any:
    """The offshore Task under VecMonitor -> SB3VecEnvAdapter -> (shaping) -> vector env."""
    venv, seen = env, 0
    while not hasattr(venv, "task") and seen < 10:
        nxt = None
        for attr in ("venv", "env", "vector_env"):
            if hasattr(venv, attr):
                nxt = getattr(venv, attr)
                break
        if nxt is None:
            break
        venv, seen = nxt, seen + 1
    if not hasattr(venv, "task"):
        raise TypeError(f"cannot find the offshore task under {type(env).__name__}")
    return venv.task
