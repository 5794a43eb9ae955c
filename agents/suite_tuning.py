"""Honest baselines of the suite: LQR gains tuned per task, and the PPOs shipped per task.

:func:`tune_lqr` is the scan protocol (training seeds select candidates, validation seeds
choose among them, test seeds are never touched); its result for each task is recorded in
``agents/hyperparams/lqr.yml``, which :func:`tuned_lqr` reads.  :func:`lqr_controller`
designs the controller of a selection on a task's nominal plant.
:func:`shipped_task_policies` finds ``agents/policies/ppo_<task>_s<seed>.zip`` (each with
its JSON record of command, seed and config, :func:`agents.training.ship`).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from agents.lqr import LQRController, linearize
from agents.suite_episodes import make_vector_env, run_episodes
from offshore_gym.envs.tasks import Task, get_task
from offshore_gym.validators import check_choice, check_int, check_real

__all__ = ["LQR_FILE", "TRAIN_SEED", "VALIDATION_SEED", "lqr_controller", "regression_settings",
           "ship_task_policy", "shipped_task_learners", "shipped_task_policies", "tune_lqr",
           "tuned_lqr"]

LQR_FILE = Path(__file__).parent / "hyperparams" / "lqr.yml"
POLICY_DIR = Path(__file__).parent / "policies"
#: First seeds of the tuning's training and validation episodes.
TRAIN_SEED, VALIDATION_SEED = 0, 10_000
#: R scales of the scan and the velocity-weight scales tried at the best one.
R_GRID = (0.3, 1.0, 3.0, 10.0, 30.0)
QV_GRID = (0.1, 10.0)


def lqr_controller(env: Any, kind: str, r_scale: float = 1.0, qv_scale: float = 1.0,
                   ) -> LQRController:
    """LQR (``kind="lqr"``) or LQR+ff (``"lqr_ff"``) designed on ``env``'s plant and sea,
    with R = r_scale env.R and the velocity weights of env.Q times ``qv_scale``."""
    check_choice("kind", kind, ("lqr", "lqr_ff"))
    r_scale = check_real("r_scale", r_scale, 0.0, low_open=True)
    qv_scale = check_real("qv_scale", qv_scale, 0.0, low_open=True)
    base = getattr(env, "unwrapped", env)
    q = np.array(base.Q, dtype=np.float64)
    n = q.shape[0] // 2  # kernel order (X, alpha, X', alpha'): velocities in the second half
    q[n:, n:] *= qv_scale
    model = linearize(base.params, base.forcing, base.B_force)
    return LQRController(model, q, np.array(base.R, dtype=np.float64) * r_scale,
                         feedforward=kind == "lqr_ff")


def tuned_lqr(task: Task | str, kind: str, path: str | Path | None = None) -> dict[str, Any]:
    """The recorded selection ``{"R_scale", "Qv_scale"}`` of a task's LQR / LQR+ff.

    Raises
    ------
    ValueError
        If the file holds no entry for the task (run :func:`tune_lqr` and record it).
    """
    task = get_task(task)
    check_choice("kind", kind, ("lqr", "lqr_ff"))
    path = LQR_FILE if path is None else Path(path)
    table = yaml.safe_load(path.read_text())
    if task.id not in table or kind not in table[task.id]:
        raise ValueError(f"no tuned {kind} for {task.id!r} in {path}: run "
                         "agents.suite_tuning.tune_lqr and record its selection there")
    e = table[task.id][kind]
    return {"R_scale": float(e["R_scale"]), "Qv_scale": float(e["Qv_scale"])}


def _score(task: Task, ctrl: LQRController, seed: int, n: int) -> tuple[float, float]:
    """(headline P, CVaR0.95 of max |alpha|) on the worst plant, episodes seed..seed+n-1."""
    from agents.suite import cvar

    head = task.window(task.headline)
    plants = {"nominal": {}} if task.plants is None else {k: {"params": p}
                                                          for k, p in task.plants.items()}
    scores = []
    for kw in plants.values():
        mx = run_episodes(task.id, ctrl, seed=seed, n=n, env_kwargs=kw).window_max("alpha", head)
        scores.append((float(np.mean(mx > task.alpha_crit)), cvar(mx)))
    return max(scores)


def tune_lqr(task: Task | str, kind: str, *, n_train: int = 128, n_validation: int = 256,
             r_grid: Sequence[float] = R_GRID, qv_grid: Sequence[float] = QV_GRID,
             finalists: int = 2) -> dict[str, Any]:
    """Scan R (and, for LQR+ff, the velocity weights of Q) for a task (module docstring).

    Each candidate is scored on training seeds ``TRAIN_SEED ..`` by the headline P (ties:
    the CVaR0.95 of max |alpha|); the ``finalists`` best are scored on validation seeds
    ``VALIDATION_SEED ..`` and the best there is selected.  Returns the selection and the
    whole scan.
    """
    task = get_task(task)
    check_choice("kind", kind, ("lqr", "lqr_ff"))
    n_train = check_int("n_train", n_train, 1)
    n_validation = check_int("n_validation", n_validation, 1)
    finalists = check_int("finalists", finalists, 1)
    venv = make_vector_env(task.id, 1)
    scan: list[dict[str, Any]] = []

    def candidate(r: float, qv: float) -> None:
        p, c = _score(task, lqr_controller(venv, kind, r, qv), TRAIN_SEED, n_train)
        scan.append({"R_scale": float(r), "Qv_scale": float(qv), "train_P": p, "train_cvar": c})

    try:
        for r in r_grid:
            candidate(r, 1.0)
        if kind == "lqr_ff":
            best = min(scan, key=lambda row: (row["train_P"], row["train_cvar"]))
            for qv in qv_grid:
                candidate(best["R_scale"], qv)
        ranked = sorted(scan, key=lambda row: (row["train_P"], row["train_cvar"]))[:finalists]
        for row in ranked:
            row["val_P"], row["val_cvar"] = _score(
                task, lqr_controller(venv, kind, row["R_scale"], row["Qv_scale"]),
                VALIDATION_SEED, n_validation)
    finally:
        venv.close()
    sel = min(ranked, key=lambda row: (row["val_P"], row["val_cvar"]))
    return {"R_scale": sel["R_scale"], "Qv_scale": sel["Qv_scale"], "scan": scan}


def shipped_task_policies(task: Task | str, directory: str | Path | None = None,
                          ) -> dict[str, tuple[Path, dict[str, Any]]]:
    """``{"ppo_s<seed>": (zip path, JSON record)}`` of the PPOs shipped for the task
    (``ppo_<task name>_s<seed>.zip`` with its ``.json`` beside it)."""
    task = get_task(task)
    d = POLICY_DIR if directory is None else Path(directory)
    out: dict[str, tuple[Path, dict[str, Any]]] = {}
    for z in sorted(d.glob(f"ppo_{task.name}_s*.zip")):
        meta_path = z.with_suffix(".json")
        meta = json.loads(meta_path.read_text()) if meta_path.exists() else {}
        out[f"ppo_s{z.stem.rsplit('_s', 1)[1]}"] = (z, meta)
    return out


#: File-name prefixes of the risk-aware learners shipped per task (issue 12), each
#: ``<prefix>_<task name>_s<seed>.zip`` with its JSON record; loaded by
#: :func:`agents.learners.load_policy` (weights only, checked against the record).
LEARNER_PREFIXES = ("residual", "ppo_lagrangian")


def shipped_task_learners(task: Task | str, directory: str | Path | None = None,
                          ) -> dict[str, tuple[Path, dict[str, Any]]]:
    """``{"<prefix>_s<seed>": (zip path, JSON record)}`` of the risk-aware learners shipped
    for the task (:data:`LEARNER_PREFIXES`)."""
    task = get_task(task)
    d = POLICY_DIR if directory is None else Path(directory)
    out: dict[str, tuple[Path, dict[str, Any]]] = {}
    for prefix in LEARNER_PREFIXES:
        for z in sorted(d.glob(f"{prefix}_{task.name}_s*.zip")):
            meta_path = z.with_suffix(".json")
            meta = json.loads(meta_path.read_text()) if meta_path.exists() else {}
            out[f"{prefix}_s{z.stem.rsplit('_s', 1)[1]}"] = (z, meta)
    return out


def regression_settings(task: Task | str) -> dict[str, Any]:
    """The fixed evaluation recorded beside a task's shipped PPO (the settings of
    :data:`agents.training.REGRESSION_SETTINGS` on the task's env, its own sea)."""
    from agents.training import REGRESSION_SETTINGS

    return {**REGRESSION_SETTINGS, "env_id": get_task(task).id, "sigma": None}


def ship_task_policy(run_dir: str | Path, task: Task | str, seed: int,
                     directory: str | Path | None = None) -> dict[str, Any]:
    """Ship a PPO trained on a task as ``ppo_<task>_s<seed>.zip`` with its JSON record
    (:func:`agents.training.ship`: command, seed, config, timing), whose ``evaluation`` is
    that of :func:`regression_settings` (the task's env, not ``OffshoreCrane-v0``)."""
    from agents.training import regression_figures, ship
    from offshore_gym.cli.app import to_json

    task = get_task(task)
    d = POLICY_DIR if directory is None else Path(directory)
    dest = d / f"ppo_{task.name}_s{check_int('seed', seed, 0)}.zip"
    meta = ship(run_dir, dest, f"PPO (stable-baselines3), MLP pi/vf [64, 64], no risk shaping; "
                               f"trained on {task.id}, seed {seed} (benchmark suite v1)")
    if meta["config"]["env_id"] != task.id:
        raise ValueError(f"run_dir {run_dir} trained on {meta['config']['env_id']!r}, not "
                         f"{task.id!r}")
    meta["evaluation"] = regression_figures(dest, regression_settings(task))
    dest.with_suffix(".json").write_text(to_json(meta) + "\n")
    return meta
