"""``offshore-gym train``: train a policy on an offshore environment through rl-zoo3.

Parses the options into an ``agents.training.TrainingConfig``, calls
``agents.training.run_training`` (named by the dotted string :data:`LIBRARY`: the core never
imports ``agents``) and formats its result.  The training itself is rl_zoo3's
ExperimentManager on the native batched vector env (``agents.training.train_algorithm``).
Shipping a trained model into ``agents/policies`` is ``agents.training.ship``.

Register in :data:`offshore_gym.cli.app.SUBCOMMANDS` as ``"offshore_gym.cli.train"``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from offshore_gym.cli.app import (
    UsageError,
    add_common_options,
    add_subparser,
    call,
    load,
    positive_int,
    resolve_args,
    resolve_seed,
)

__all__ = ["LIBRARY", "add_parser", "env_of", "env_physics", "format_text", "run"]

#: The library function behind the command (resolved at run time).
LIBRARY = "agents.training:run_training"
CONFIG = "agents.training:TrainingConfig"
HYPERPARAMS = "agents.training:algo_hyperparams"


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """The ``train`` parser."""
    p = add_subparser(
        subparsers, "train", help="train a policy (rl-zoo3 / stable-baselines3)",
        description=(
            "Train --algo (default PPO) with rl_zoo3's ExperimentManager and the\n"
            "hyperparameters of agents/hyperparams/<algo>.yml (rl-baselines3-zoo layout) on\n"
            "the native batched vector env, optionally with risk shaping. Writes model.zip,\n"
            "config.yml, seed.txt, command.txt, the zoo's record (<env>/config.yml, args.yml,\n"
            "command.txt), the learning curve (CSV, PNG), evaluations, checkpoints and\n"
            "timing.json (wall time and the share spent in the env's step_wait) to --out;\n"
            "--resume continues from the latest checkpoint there to --timesteps in total\n"
            "(which may be larger than before: more steps extend the run; --out is\n"
            "required; the checkpoints must come from the same configuration, a corrupt\n"
            "newest one is skipped with a warning). --set/--sigma/\n"
            "--noise change the physics of the training and evaluation envs (default: the\n"
            "env's own). Ctrl-C or SIGTERM saves the model, the curve, timing.json and a\n"
            "checkpoint to resume from (exit 130/143).\n"
            "Security: a model zip holds pickled Python; offshore-gym loads policies with\n"
            "agents.loading (weights only, no unpickling) unless --trust-pickle is given,\n"
            "and reads only the files you name. rl_zoo3.enjoy and PPO.load unpickle:\n"
            "use them only on files you made."),
    )
    p.add_argument("--algo", default="ppo",
                   help="an algorithm of rl_zoo3 with a file agents/hyperparams/<algo>.yml "
                        "(ppo, sac, td3) or a project learner (ppo_lagrangian; "
                        "residual_ppo_lagrangian: a correction to the task's tuned LQR+ff); "
                        "default ppo")
    p.add_argument("--env", default=None,
                   help="environment id (default OffshoreCrane-v0, or the id of --task)")
    p.add_argument("--task", default=None, metavar="NAME",
                   help="a benchmark-suite task (LimitedTagline, Irregular, ...): trains on "
                        "its env id (instead of --env)")
    p.add_argument("--timesteps", type=positive_int, default=None,
                   help="total environment steps (default: n_timesteps of the file); with "
                        "--resume the total to reach, so a larger value extends the run")
    p.add_argument("--hyperparams", default=None, metavar="JSON",
                   help='overrides of the file, e.g. \'{"n_envs": 8, "n_steps": 128}\'')
    p.add_argument("--risk", choices=["lsl", "table", "closed_loop"], default=None,
                   help="risk shaping: lsl = the uncontrolled Gaussian (LSL) exceedance "
                        "estimate, table = the Monte Carlo risk table of analysis.risk "
                        "(--risk-table), closed_loop = P(exceedance within --risk-horizon) "
                        "with --risk-policy in the loop (closed-loop LSL); also from a "
                        "'risk_shaping:' mapping of the hyperparameter entry")
    p.add_argument("--risk-table", type=Path, default=None, metavar="NPZ",
                   help="risk table file for --risk table (default: the shipped "
                        "agents/policies/risk_table_crane.npz, checked against the env)")
    p.add_argument("--kappa", type=float, default=1.0, help="weight of the risk (reward units)")
    p.add_argument("--risk-mode", choices=["potential", "penalty"], default="potential",
                   help="potential: r + gamma Phi(s') - Phi(s), Phi = -kappa risk "
                        "(policy-invariant, Ng et al. 1999); penalty: r - kappa risk(s)")
    p.add_argument("--risk-policy", default=None, metavar="{lqr_ff,lqr,self}",
                   help="for --risk closed_loop: the policy in the loop -- the task's tuned "
                        "LQR+ff or LQR (a fixed potential: exactly policy-invariant; needs a "
                        "suite task) or self (the learner's current weights); default lqr_ff")
    p.add_argument("--risk-horizon", type=float, default=None, metavar="SECONDS",
                   help="for --risk closed_loop: horizon of the risk, s > 0 (default 30: "
                        "~2.7 pendulum periods, the calibrated horizon)")
    p.add_argument("--eval-freq", type=positive_int, default=20_000, help="timesteps")
    p.add_argument("--checkpoint-freq", type=positive_int, default=50_000, help="timesteps")
    p.add_argument("--numba-threads", type=positive_int, default=1, metavar="N",
                   help="threads of the env's numba kernels during training (default 1: with "
                        "16 sub-envs the parallel kernel's thread wake-ups cost more than they "
                        "gain, 3-4 ms against 0.4 ms per step on a loaded 2-core machine; "
                        "results do not depend on it)")
    add_common_options(p, model=False)
    return p


def env_of(args: argparse.Namespace) -> str:
    """The env id of ``--env`` or ``--task`` (not both; default ``OffshoreCrane-v0``)."""
    if args.task is None:
        return args.env or "OffshoreCrane-v0"
    if args.env is not None:
        raise UsageError(f"give --env or --task, not both (--env {args.env!r}, "
                         f"--task {args.task!r})")
    from offshore_gym.envs.tasks import get_task

    try:
        return get_task(args.task).id
    except ValueError as exc:
        raise UsageError(f"--task: {exc}") from None


def env_physics(args: argparse.Namespace) -> dict[str, Any]:
    """Env constructor arguments of ``--set``/``--sigma``/``--noise`` for the model of
    ``--env`` (``{}`` when none is given: the env's own physics; ``{"sigma": S}`` for
    ``--sigma`` alone).  Also used by ``offshore-gym benchmark``."""
    if not args.set and args.noise is None:
        return {} if args.sigma is None else {"sigma": args.sigma}
    import gymnasium as gym

    from offshore_gym.spec import spec_of

    try:
        env = gym.make(args.env)
    except gym.error.Error:
        raise UsageError(f"--env: {args.env!r} is not a registered environment") from None
    model = spec_of(env.unwrapped.params).name
    env.close()
    params, forcing = resolve_args(argparse.Namespace(**{**vars(args), "model": model}))
    return {"params": params, "forcing": forcing}


def run(args: argparse.Namespace) -> dict:
    """Parse the options, train, return where everything went."""
    if args.out is None:
        raise UsageError("--out DIR is required (the run's folder)")
    args.env = env_of(args)
    try:
        hp = json.loads(args.hyperparams) if args.hyperparams else None
    except json.JSONDecodeError as exc:
        raise UsageError(f"--hyperparams is not JSON: {exc}") from None
    if hp is not None and not isinstance(hp, dict):
        raise UsageError(f"--hyperparams must be a JSON object, got {args.hyperparams!r}")
    try:  # checked before anything is built (ranges named by key)
        load(HYPERPARAMS)(args.algo, args.env, hp)
    except (TypeError, ValueError) as exc:
        text = str(exc)
        name = ("--algo" if text.startswith("algo") else
                "--env" if text.startswith("no hyperparameters for env_id") else "--hyperparams")
        raise UsageError(f"{name}: {exc}") from None
    if args.risk != "closed_loop":
        given = [f"{flag} {v!r}" for flag, v in (("--risk-policy", args.risk_policy),
                                                 ("--risk-horizon", args.risk_horizon))
                 if v is not None]
        if given:
            raise UsageError(f"{', '.join(given)}: only with --risk closed_loop (got --risk "
                             f"{args.risk!r})")
    seed, _ = resolve_seed(args)
    closed_loop = {} if args.risk != "closed_loop" else {
        k: v for k, v in (("risk_policy", args.risk_policy),
                          ("risk_horizon", args.risk_horizon)) if v is not None}
    config = load(CONFIG)(
        algo=args.algo, env_id=args.env, out=Path(args.out), timesteps=args.timesteps, seed=seed,
        hyperparams=hp, risk=args.risk, risk_table=args.risk_table, kappa=args.kappa,
        risk_mode=args.risk_mode, **closed_loop, eval_freq=args.eval_freq,
        checkpoint_freq=args.checkpoint_freq, numba_threads=args.numba_threads,
        progress=not args.quiet and not args.json, **env_physics(args))
    return call(LIBRARY, config).to_dict()


def format_text(result: dict) -> str:
    """Steps, timing and the files written."""
    status = "" if result["completed"] else " [INTERRUPTED: model and curve saved]"
    t = result["timing"]
    return (f"{result['algo'].upper()} on {result['env_id']} (seed {result['seed']}): "
            f"{result['timesteps']} steps"
            f"{status}\nwall {t['wall_seconds']:.0f} s, env step share {t['env_share']:.1%} "
            "(training and evaluation envs)\n"
            f"wrote to {result['out']}: " + ", ".join(result["files"]))
