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
#: The scan grid: every R scale with every velocity-weight scale (the full product; the
#: earlier protocol tried Qv only at the best R and under-tuned the baselines, README).
R_GRID = (0.3, 0.5, 1.0, 2.0, 3.0, 5.0, 7.0, 10.0, 15.0, 20.0, 30.0, 50.0)
QV_GRID = (0.1, 0.3, 1.0, 3.0, 10.0, 30.0, 100.0, 300.0, 1000.0)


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
             finalists: int = 3, checkpoint: str | Path | None = None,
             progress: bool = False) -> dict[str, Any]:
    """Scan R and the velocity weights of Q for a task's LQR / LQR+ff (module docstring).

    Every pair of ``r_grid`` x ``qv_grid`` is scored on training seeds ``TRAIN_SEED ..``
    (``n_train`` episodes per plant) by the headline P on the worst plant (ties: its
    CVaR0.95 of max |alpha|); the ``finalists`` best are scored on validation seeds
    ``VALIDATION_SEED ..`` and the best there is selected.  ``"interior"`` in the result is
    True only when the selection lies strictly inside both grids (False on an edge, or for a
    one-value grid: extend the grid past it).

    With ``checkpoint`` the scan is written there (JSON, atomically) after every
    candidate, and candidates already in the file (same task, kind and episode counts)
    are not scored again: an interrupted scan resumes where it stopped.

    Returns
    -------
    dict
        ``R_scale``, ``Qv_scale`` (the selection), ``interior``, ``finalists`` (the rows
        validated, best first) and ``scan`` (one row per candidate: ``train_P``,
        ``train_cvar``; ``val_P``, ``val_cvar`` where validated -- a scan resumed on a wider
        grid keeps the validation of earlier finalists).
    """
    from offshore_gym.cli.output import atomic_write_text

    task = get_task(task)
    check_choice("kind", kind, ("lqr", "lqr_ff"))
    n_train = check_int("n_train", n_train, 1)
    n_validation = check_int("n_validation", n_validation, 1)
    finalists = check_int("finalists", finalists, 1)
    rs = [check_real("r_grid", r, 0.0, low_open=True) for r in r_grid]
    qvs = [check_real("qv_grid", q, 0.0, low_open=True) for q in qv_grid]
    if not rs or not qvs:
        raise ValueError(f"r_grid={list(r_grid)} and qv_grid={list(qv_grid)} must not be empty")
    head = {"task": task.id, "kind": kind, "n_train": n_train, "n_validation": n_validation}
    rows: dict[tuple[float, float], dict[str, Any]] = {}
    ck = None if checkpoint is None else Path(checkpoint)
    if ck is not None and ck.exists():
        try:
            old = json.loads(ck.read_text())
            same = {k: old.get(k) for k in head}
            old_rows = list(old["scan"])
            rows = {(float(r["R_scale"]), float(r["Qv_scale"])): r for r in old_rows}
        except (ValueError, TypeError, KeyError, AttributeError) as e:
            raise ValueError(f"checkpoint {ck} is not a scan of tune_lqr ({e!r})") from None
        if same != head:
            raise ValueError(f"checkpoint {ck} holds a scan of {same}, not of {head}")
    elif ck is not None and not ck.parent.is_dir():
        raise ValueError(f"checkpoint {ck}: its folder {ck.parent} does not exist")

    def save() -> None:
        if ck is not None:
            atomic_write_text(ck, json.dumps({**head, "scan": list(rows.values())}, indent=1)
                              + "\n")

    pairs = [(float(r), float(q)) for r in rs for q in qvs]
    todo = [pq for pq in pairs if pq not in rows]
    bar = None
    if progress:
        from tqdm.auto import tqdm
        bar = tqdm(total=len(pairs), initial=len(pairs) - len(todo), desc=f"{task.name} {kind}")
    venv = make_vector_env(task.id, 1)
    try:
        for r, qv in todo:
            p, c = _score(task, lqr_controller(venv, kind, r, qv), TRAIN_SEED, n_train)
            rows[(r, qv)] = {"R_scale": r, "Qv_scale": qv, "train_P": p, "train_cvar": c}
            save()
            if bar is not None:
                bar.update()
        ranked = sorted((rows[pq] for pq in pairs),
                        key=lambda row: (row["train_P"], row["train_cvar"]))[:finalists]
        for row in ranked:
            if "val_P" not in row:
                row["val_P"], row["val_cvar"] = _score(
                    task, lqr_controller(venv, kind, row["R_scale"], row["Qv_scale"]),
                    VALIDATION_SEED, n_validation)
                save()
    finally:
        venv.close()
        if bar is not None:
            bar.close()
    sel = min(ranked, key=lambda row: (row["val_P"], row["val_cvar"]))
    interior = (min(rs) < sel["R_scale"] < max(rs)) and (min(qvs) < sel["Qv_scale"] < max(qvs))
    return {"R_scale": sel["R_scale"], "Qv_scale": sel["Qv_scale"], "interior": bool(interior),
            "finalists": sorted(ranked, key=lambda row: (row["val_P"], row["val_cvar"])),
            "scan": [rows[pq] for pq in pairs]}


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m agents.suite_tuning TASK KIND``: :func:`tune_lqr` with a progress bar,
    the selection printed (``--json``: the whole result), the scan kept in ``--out``."""
    import argparse

    ap = argparse.ArgumentParser(prog="python -m agents.suite_tuning",
                                 description="Tune a suite task's LQR / LQR+ff gains "
                                             "(full R x Qv scan; training seeds select, "
                                             "validation seeds choose).")
    ap.add_argument("task", help="task name or env id, e.g. Irregular")
    ap.add_argument("kind", choices=("lqr", "lqr_ff"))
    ap.add_argument("--out", type=Path, default=None,
                    help="checkpoint JSON: written after every candidate, resumed from")
    ap.add_argument("--r-grid", type=float, nargs="+", default=list(R_GRID))
    ap.add_argument("--qv-grid", type=float, nargs="+", default=list(QV_GRID))
    ap.add_argument("--n-train", type=int, default=128)
    ap.add_argument("--n-validation", type=int, default=256)
    ap.add_argument("--json", action="store_true", help="print the whole result as JSON")
    args = ap.parse_args(argv)
    try:
        res = tune_lqr(args.task, args.kind, n_train=args.n_train,
                       n_validation=args.n_validation, r_grid=args.r_grid,
                       qv_grid=args.qv_grid, checkpoint=args.out, progress=not args.json)
    except ValueError as e:
        ap.error(str(e))
    if args.json:
        print(json.dumps(res))
    else:
        for r in res["finalists"]:
            print(f"R x {r['R_scale']:g}  Qv x {r['Qv_scale']:g}: train P {r['train_P']:.4f} "
                  f"CVaR {r['train_cvar']:.4f}; validation P {r['val_P']:.4f} "
                  f"CVaR {r['val_cvar']:.4f}")
        print(f"selected R x {res['R_scale']:g}, Qv x {res['Qv_scale']:g}"
              + ("" if res["interior"] else "  (on the grid's edge: extend it)"))
    return 0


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


if __name__ == "__main__":
    raise SystemExit(main())
