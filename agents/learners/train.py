"""Training of the risk-aware learners from zoo-style YAML, and the checked policy files.

``agents/hyperparams/<algo>.yml`` holds, per env id, the PPO keys of ``agents/ppo.yml`` plus
the learner's own (PPO-Lagrangian: ``budget``, ``constraint``, ``lagrangian_lr``,
``lagrangian_init``, ``cost_window``).  :func:`train_learner` builds the env exactly as
:func:`agents.ppo.train` does (native vector env, VecMonitor, the observation scales as the
policy's first layer), trains, and writes ``<out>/model.zip`` and ``<out>/model.json`` (the
resolved configuration, seed, the exact call, the multiplier trace, wall and env seconds)
-- both written to temporary names and renamed at the end, so an interrupted or failed run
leaves no half-written policy.
"""

from __future__ import annotations

import json
import os
import shlex
import sys
import time
from pathlib import Path
from typing import Any

import yaml

from offshore_gym.validators import check_int

__all__ = ["ALGOS", "HYPERPARAMS_DIR", "RESIDUAL_ALGOS", "learner_hyperparams", "load_policy",
           "main", "train_learner"]

HYPERPARAMS_DIR = Path(__file__).resolve().parents[1] / "hyperparams"
#: Learner name -> (dotted class, hyperparameter file, the learner's own keys).
ALGOS: dict[str, tuple[str, str, tuple[str, ...]]] = {
    "ppo_lagrangian": ("agents.learners.lagrangian.PPOLagrangian", "ppo_lagrangian.yml",
                       ("budget", "constraint", "lagrangian_lr", "lagrangian_init",
                        "cost_window", "cost_start", "cvar_level")),
    "residual_ppo_lagrangian": ("agents.learners.lagrangian.PPOLagrangian",
                                "residual_ppo_lagrangian.yml",
                                ("budget", "constraint", "lagrangian_lr", "lagrangian_init",
                                 "cost_window", "cost_start", "cvar_level")),
}
#: Learners acting through :class:`~agents.learners.residual.ResidualVecEnv` on the tuned
#: LQR+ff, and their own keys (``residual_scale``: s of the correction; ``residual_base``:
#: ``"lqr_ff"`` or ``"lqr"``).
RESIDUAL_ALGOS: dict[str, tuple[str, ...]] = {
    "residual_ppo_lagrangian": ("residual_scale", "residual_base"),
}


def learner_hyperparams(algo: str, env_id: str,
                        path: str | os.PathLike | None = None) -> dict[str, Any]:
    """The YAML entry of ``env_id`` for ``algo`` (KeyError-free: ValueError naming both)."""
    if algo not in ALGOS:
        raise ValueError(f"algo must be one of {sorted(ALGOS)}, got {algo!r}")
    file = Path(path) if path is not None else HYPERPARAMS_DIR / ALGOS[algo][1]
    if not file.is_file():
        raise FileNotFoundError(f"hyperparameter file {file} does not exist")
    table = yaml.load(file.read_text(), Loader=yaml.UnsafeLoader)  # zoo's !!float tags
    if env_id not in table:
        raise ValueError(f"{file} has no entry for env id {env_id!r} (it has {sorted(table)})")
    return dict(table[env_id])


def _learner_class(algo: str) -> type:
    import importlib

    module, name = ALGOS[algo][0].rsplit(".", 1)
    return getattr(importlib.import_module(module), name)


def train_learner(algo: str, env_id: str, *, seed: int = 0, timesteps: int | None = None,
                  out_dir: str | os.PathLike = "runs/learner",
                  hyperparams_file: str | os.PathLike | None = None,
                  overrides: dict[str, Any] | None = None, progress: bool = True) -> Any:
    """Train ``algo`` on ``env_id`` and write ``model.zip`` + ``model.json`` to ``out_dir``.

    Parameters
    ----------
    algo : str
        A key of :data:`ALGOS`.
    env_id : str
        A registered offshore id with an entry in the learner's YAML.
    seed : int
        Seed of the learner, torch and the training envs (as :func:`agents.ppo.train`).
    timesteps : int, optional
        Default the YAML's ``n_timesteps``.
    overrides : dict, optional
        Entries replacing the YAML's (same keys).

    Returns
    -------
    The trained model.
    """
    from agents.ppo import (
        _META_KEYS,
        _PPO_KEYS,
        ScaledObservation,
        _policy_kwargs,
        _ppo_kwargs,
        _task_of,
        make_env,
        observation_scale,
    )
    from offshore_gym.parallel import set_torch_threads

    seed = check_int("seed", seed, 0)
    hp = learner_hyperparams(algo, env_id, hyperparams_file)
    hp.update(overrides or {})
    own = {k: hp.pop(k) for k in ALGOS[algo][2] if k in hp}
    res_opts = {k: hp.pop(k) for k in RESIDUAL_ALGOS.get(algo, ()) if k in hp}
    unknown = set(hp) - set(_META_KEYS) - set(_PPO_KEYS)
    if unknown:  # a key nobody reads would be silently ignored (cost_start was, once)
        raise TypeError(f"unknown hyperparameters {sorted(unknown)} for {algo!r} on {env_id!r}")
    total = check_int("timesteps", hp["n_timesteps"] if timesteps is None else timesteps, 1)
    n_envs = int(hp["n_envs"])
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    set_torch_threads(1)
    env = make_env(env_id, n_envs, {}, None, float(hp.get("gamma", 0.99)))
    env.seed(seed)
    residual = None
    if algo in RESIDUAL_ALGOS:
        from agents.learners.residual import ResidualVecEnv, base_controller

        base, base_info = base_controller(env_id, res_opts.get("residual_base", "lqr_ff"))
        env = ResidualVecEnv(env, base, float(res_opts.get("residual_scale", 1.0)))
        residual = {"scale": env.scale, "base": base_info}
    policy_kwargs = _policy_kwargs(hp.get("policy_kwargs"))
    policy_kwargs.setdefault("features_extractor_class", ScaledObservation)
    policy_kwargs.setdefault("features_extractor_kwargs",
                             {"scale": observation_scale(_task_of(env))})
    cls = _learner_class(algo)
    model = cls(hp.get("policy", "MlpPolicy"), env, seed=seed, device="cpu",
                policy_kwargs=policy_kwargs, **own, **_ppo_kwargs(hp))
    t0 = time.perf_counter()
    bar_cb = None
    if progress:
        from agents.ppo import _Progress

        bar_cb = _Progress(total, 0)
    try:
        model.learn(total_timesteps=total, callback=bar_cb)
    finally:
        env.close()
    wall = time.perf_counter() - t0
    env_s = model.cost_env.env_seconds if hasattr(model, "cost_env") else float("nan")
    record = {
        "algo": algo, "class": ALGOS[algo][0], "env_id": env_id, "seed": seed,
        "timesteps": total, "hyperparams": {**hp, **own, **res_opts}, "residual": residual,
        "train_seconds": wall,
        "env_seconds": env_s, "env_share": env_s / wall if wall > 0 else float("nan"),
        "lagrangian_trace": getattr(model, "lagrangian_trace", None),
        "command": shlex.join([sys.executable, *sys.argv]),
        "call": (f"agents.learners.train_learner({algo!r}, {env_id!r}, seed={seed}, "
                 f"timesteps={total}, out_dir={str(out)!r}, overrides={overrides!r})"),
    }
    tmp_zip, tmp_json = out / "model.tmp.zip", out / "model.json.tmp"
    model.save(tmp_zip)
    tmp_json.write_text(json.dumps(record, indent=1, default=float))
    os.replace(tmp_zip, out / "model.zip")
    os.replace(tmp_json, out / "model.json")
    return model


def load_policy(path: str | os.PathLike, env_id: str) -> Any:
    """A shipped learner (``<name>.zip`` with ``<name>.json`` beside it) for ``env_id``.

    Raises
    ------
    FileNotFoundError
        Naming the missing file.
    ValueError
        If the JSON names another env id (both ids and the file named).
    """
    zip_path = Path(path)
    if zip_path.suffix != ".zip":
        zip_path = zip_path.with_suffix(".zip")
    meta_path = zip_path.with_suffix(".json")
    for f in (zip_path, meta_path):
        if not f.is_file():
            raise FileNotFoundError(f"policy file {f} does not exist")
    meta = json.loads(meta_path.read_text())
    if meta.get("env_id") != env_id:
        raise ValueError(f"policy {zip_path} was trained for env id {meta.get('env_id')!r}, "
                         f"not {env_id!r}")
    algo = meta.get("algo")
    if algo not in ALGOS:
        raise ValueError(f"policy {zip_path}: unknown algo {algo!r} in {meta_path} "
                         f"(known: {sorted(ALGOS)})")
    model = _learner_class(algo).load(zip_path, device="cpu")
    if algo not in RESIDUAL_ALGOS:
        return model
    from agents.learners.residual import ResidualPolicy, base_controller

    res = meta.get("residual") or {}
    base_info = res.get("base") or {}
    base, now = base_controller(env_id, base_info.get("kind", "lqr_ff"))
    for key in ("R_scale", "Qv_scale"):
        if key in base_info and base_info[key] != now.get(key):
            raise ValueError(f"policy {zip_path} was trained on a base with {key}="
                             f"{base_info[key]!r}, the tuned one is now {now.get(key)!r}")
    return ResidualPolicy(base, model, float(res.get("scale", 1.0)), name=zip_path.stem)


def main(argv: list[str] | None = None) -> int:
    """``python -m agents.learners ALGO ENV_ID [--seed S] [--timesteps N] [--out DIR]
    [--set KEY=YAML ...]``: :func:`train_learner` from the command line."""
    import argparse

    ap = argparse.ArgumentParser(prog="python -m agents.learners",
                                 description=main.__doc__)
    ap.add_argument("algo", choices=sorted(ALGOS))
    ap.add_argument("env_id")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--timesteps", type=int, default=None)
    ap.add_argument("--out", default=None, help="default runs/<algo>_<env_id>_s<seed>")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="override a YAML entry (value parsed as YAML)")
    ap.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    args = ap.parse_args(argv)
    overrides = {}
    for item in args.set:
        key, sep, value = item.partition("=")
        if not sep:
            ap.error(f"--set expects KEY=VALUE, got {item!r}")
        overrides[key] = yaml.safe_load(value)
    out = args.out or f"runs/{args.algo}_{args.env_id}_s{args.seed}"
    train_learner(args.algo, args.env_id, seed=args.seed, timesteps=args.timesteps,
                  out_dir=out, overrides=overrides or None, progress=not args.quiet)
    print(f"wrote {out}/model.zip and {out}/model.json")
    return 0


if __name__ == "__main__":
    sys.exit(main())
