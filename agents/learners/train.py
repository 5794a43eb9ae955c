"""Training of the risk-aware learners from zoo-style YAML, and the checked policy files.

``agents/hyperparams/<algo>.yml`` holds, per env id, the PPO keys of ``agents/ppo.yml`` plus
the learner's own (PPO-Lagrangian: ``budget``, ``constraint``, ``lagrangian_lr``,
``lagrangian_init``, ``cost_window``, ``cost_start``, ``cvar_level``, optionally the extra
rate constraints ``force_budget``/``force_lr``/``force_lambda_init``/``force_measure`` and
``surge_budget``/``surge_lr``/``surge_lambda_init``/``surge_margin``, ``surge_cvar_*``; the
residual:
``residual_scale``, ``residual_base``).  :func:`train_learner` is a thin call into
:func:`agents.training.train_algorithm` -- the same trainer as ``offshore-gym train --algo
<algo>`` (rl_zoo3's experiment manager on the native vector env, the observation scales as
the policy's first layer, evaluation, checkpoints, resume) -- plus ``<out>/model.json`` (the
resolved configuration, seed, the exact call, the multiplier trace, wall and env seconds),
which :func:`load_policy` reads beside the zip.  ``python -m agents.learners`` is its
command line (the same runs as ``offshore-gym train --algo ALGO --env ENV_ID --seed S
--out DIR --hyperparams JSON``).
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
#: PPOLagrangian's own keys (the extra rate constraints ``force_*`` / ``surge_*`` optional).
_LAGRANGIAN_KEYS = ("budget", "constraint", "lagrangian_lr", "lagrangian_init", "cost_window",
                    "cost_start", "cvar_level", "force_budget", "force_lr",
                    "force_lambda_init", "force_measure", "surge_budget", "surge_lr",
                    "surge_lambda_init", "surge_margin", "surge_cvar_budget", "surge_cvar_lr",
                    "surge_cvar_lambda_init")
#: Learner name -> (dotted class, hyperparameter file, the learner's own keys).
ALGOS: dict[str, tuple[str, str, tuple[str, ...]]] = {
    "ppo_lagrangian": ("agents.learners.lagrangian.PPOLagrangian", "ppo_lagrangian.yml",
                       _LAGRANGIAN_KEYS),
    "residual_ppo_lagrangian": ("agents.learners.lagrangian.PPOLagrangian",
                                "residual_ppo_lagrangian.yml",
                                _LAGRANGIAN_KEYS),
}
#: Stable-baselines3 algorithms that ``offshore-gym train --algo`` runs as they are; their
#: ``model.zip`` loads with the class's own ``load`` (:func:`load_policy`).
PLAIN_ALGOS = ("ppo", "sac", "td3")
#: Learners acting through :class:`~agents.learners.residual.ResidualVecEnv` on the tuned
#: LQR+ff, and their own keys (``residual_scale``: s of the correction; ``residual_base``:
#: ``"lqr_ff"`` or ``"lqr"``; ``residual_gains``: ``{R_scale, Qv_scale}`` of the base,
#: default the task's tuned ones).
RESIDUAL_ALGOS: dict[str, tuple[str, ...]] = {
    "residual_ppo_lagrangian": ("residual_scale", "residual_base", "residual_gains"),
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
                  overrides: dict[str, Any] | None = None, progress: bool = True,
                  eval_freq: int = 20_000, n_eval_episodes: int = 8,
                  checkpoint_freq: int = 50_000) -> Any:
    """Train ``algo`` on ``env_id`` through :func:`agents.training.train_algorithm` (rl_zoo3's
    experiment manager, the one trainer of the project) and write ``model.json`` beside
    the run's ``model.zip``.

    Parameters
    ----------
    algo : str
        A key of :data:`ALGOS`.
    env_id : str
        A registered offshore id with an entry in the learner's YAML.
    seed : int
        Seed of the learner, torch and the training envs.
    timesteps : int, optional
        Default the YAML's ``n_timesteps``.  A folder holding checkpoints of the same
        configuration is resumed to this total (the zoo's resume).
    overrides : dict, optional
        Entries replacing the YAML's (same keys).
    eval_freq, n_eval_episodes, checkpoint_freq : int
        As :func:`agents.training.train_algorithm`.

    Returns
    -------
    The trained model.

    Files
    -----
    Those of :func:`~agents.training.train_algorithm` (model, checkpoints, evaluations,
    learning curve, config and command) and ``model.json``: the resolved configuration,
    seed, the exact call, the multiplier trace, wall and env seconds, written to a
    temporary name and renamed only after a completed run.
    """
    from agents.training import train_algorithm

    seed = check_int("seed", seed, 0)
    learner_hyperparams(algo, env_id, hyperparams_file)  # the learner's own errors first
    out = Path(out_dir)
    t0 = time.perf_counter()
    model = train_algorithm(algo, env_id, timesteps, seed, out, hyperparams=overrides,
                            hyperparams_path=hyperparams_file, eval_freq=eval_freq,
                            n_eval_episodes=n_eval_episodes, checkpoint_freq=checkpoint_freq,
                            progress=progress)
    wall = time.perf_counter() - t0
    config = yaml.safe_load((out / "config.yml").read_text())
    env_s = model.cost_env.env_seconds if hasattr(model, "cost_env") else float("nan")
    record = {
        "algo": algo, "class": ALGOS[algo][0], "env_id": env_id, "seed": seed,
        "timesteps": int(model.num_timesteps), "hyperparams": config["hyperparams"],
        "residual": config.get("residual"),
        "engine": config.get("engine"),
        "train_seconds": wall,
        "env_seconds": env_s, "env_share": env_s / wall if wall > 0 else float("nan"),
        "lagrangian_trace": getattr(model, "lagrangian_trace", None),
        "command": shlex.join([sys.executable, *sys.argv]),
        "call": (f"agents.learners.train_learner({algo!r}, {env_id!r}, seed={seed}, "
                 f"timesteps={config['timesteps']}, out_dir={str(out)!r}, "
                 f"overrides={overrides!r})"),
    }
    tmp_json = out / "model.json.tmp"
    tmp_json.write_text(json.dumps(record, indent=1, default=float))
    os.replace(tmp_json, out / "model.json")
    return model


def load_policy(path: str | os.PathLike, env_id: str) -> Any:
    """A learner's ``<name>.zip`` for ``env_id``, checked against its record: the
    ``<name>.json`` beside it (shipped policies, :func:`train_learner` runs), else the run's
    ``config.yml`` beside a ``model.zip`` (an ``offshore-gym train --algo <learner>`` run,
    or a plain ``ppo`` / ``sac`` / ``td3`` one, which comes back as its SB3 class's ``load``).

    A residual learner comes back as :class:`~agents.learners.residual.ResidualPolicy`
    whose network is loaded by :func:`agents.loading.load_policy` (weights only, nothing
    unpickled; the JSON's ``sha256`` checked when it has one); a plain learner as its
    class's ``load`` (the whole model: only for files one made oneself).

    Raises
    ------
    FileNotFoundError
        Naming the missing file.
    ValueError
        If the record names another env id (both ids and the file named).
    """
    zip_path = Path(path)
    if zip_path.suffix != ".zip":
        zip_path = zip_path.with_suffix(".zip")
    meta_path = zip_path.with_suffix(".json")
    run_config = zip_path.with_name("config.yml")
    if not zip_path.is_file():
        raise FileNotFoundError(f"policy file {zip_path} does not exist")
    if meta_path.is_file():
        meta = json.loads(meta_path.read_text())
    elif zip_path.name == "model.zip" and run_config.is_file():
        meta, meta_path = yaml.safe_load(run_config.read_text()), run_config
    else:
        raise FileNotFoundError(f"policy file {meta_path} does not exist")
    if meta.get("env_id") != env_id:
        raise ValueError(f"policy {zip_path} was trained for env id {meta.get('env_id')!r}, "
                         f"not {env_id!r}")
    algo = meta.get("algo")
    if algo in PLAIN_ALGOS and meta_path == run_config:  # a plain `offshore-gym train` run
        import stable_baselines3

        return getattr(stable_baselines3, algo.upper()).load(zip_path, device="cpu")
    if algo not in ALGOS:
        raise ValueError(f"policy {zip_path}: unknown algo {algo!r} in {meta_path} "
                         f"(known: {sorted(ALGOS)}, and {sorted(PLAIN_ALGOS)} from a "
                         "run's config.yml)")
    if algo not in RESIDUAL_ALGOS:
        return _learner_class(algo).load(zip_path, device="cpu")
    from agents.learners.residual import ResidualPolicy, base_controller
    from agents.loading import load_policy as load_weights

    res = meta.get("residual") or {}
    base_info = res.get("base") or {}
    # the base the residual was trained on (its recorded gains), not today's tuned one
    has = [k for k in ("R_scale", "Qv_scale") if k in base_info]
    if len(has) == 1:
        raise ValueError(f"policy {zip_path}: its record {meta_path} gives the base's {has[0]} "
                         "but not both R_scale and Qv_scale")
    gains = {k: base_info[k] for k in ("R_scale", "Qv_scale")} if has else None
    base, _ = base_controller(env_id, base_info.get("kind", "lqr_ff"), gains)
    return ResidualPolicy(base, load_weights(zip_path), float(res.get("scale", 1.0)),
                          name=zip_path.stem)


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
