"""``offshore-gym train``: train PPO on an offshore environment (agents.ppo.train).

Register in :data:`offshore_gym.cli.SUBCOMMANDS` as ``"agents.cli_train"``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import gymnasium as gym

from offshore_gym.cli import UsageError, add_subparser, nonnegative_int, positive_int
from offshore_gym.overrides import parse_sigma

__all__ = ["add_parser", "run", "format_text"]


def _sigma(text: str) -> float:
    try:
        return parse_sigma(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """The ``train`` parser."""
    p = add_subparser(
        subparsers, "train", help="train a PPO policy (stable-baselines3)",
        description=(
            "Train PPO on the native vector env with the hyperparameters of\n"
            "agents/hyperparams/ppo.yml (rl-baselines3-zoo layout), optionally with risk\n"
            "shaping. Writes model.zip, config.yml, seed.txt, command.txt, the learning curve\n"
            "(CSV, PNG), evaluations and checkpoints to --out; resumes from the latest\n"
            "checkpoint there. Ctrl-C saves the model and the curve reached so far."),
    )
    p.add_argument("--env", default="OffshoreCrane-v0", help="environment id")
    p.add_argument("--timesteps", type=positive_int, default=None,
                   help="total environment steps (default: n_timesteps of the file)")
    p.add_argument("--seed", type=nonnegative_int, default=0)
    p.add_argument("--out", type=Path, required=True, metavar="DIR", help="output folder")
    p.add_argument("--sigma", type=_sigma, default=None, metavar="S",
                   help="noise level or preset (small, large); default: the env's (small)")
    p.add_argument("--hyperparams", default=None, metavar="JSON",
                   help='overrides of the file, e.g. \'{"n_envs": 8, "n_steps": 128}\'')
    p.add_argument("--risk", choices=["lsl"], default=None,
                   help="risk shaping with the Gaussian (LSL) exceedance estimate")
    p.add_argument("--kappa", type=float, default=1.0, help="weight of the risk (reward units)")
    p.add_argument("--risk-mode", choices=["potential", "penalty"], default="potential")
    p.add_argument("--eval-freq", type=positive_int, default=20_000, help="timesteps")
    p.add_argument("--checkpoint-freq", type=positive_int, default=50_000, help="timesteps")
    p.add_argument("--json", action="store_true", help="print the result as JSON only")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    return p


def run(args: argparse.Namespace) -> dict:
    """Train and return where everything went."""
    from .ppo import train

    try:
        gym.spec(args.env)
    except gym.error.Error:
        raise UsageError(f"--env: {args.env!r} is not a registered environment") from None
    try:
        hp = json.loads(args.hyperparams) if args.hyperparams else None
    except json.JSONDecodeError as exc:
        raise UsageError(f"--hyperparams is not JSON: {exc}") from None
    shaping = None if args.risk is None else {"risk": args.risk, "kappa": args.kappa,
                                               "mode": args.risk_mode}
    env_kwargs = {} if args.sigma is None else {"sigma": args.sigma}
    completed = True
    try:
        model = train(args.env, args.timesteps, args.seed, args.out, shaping, hyperparams=hp,
                      env_kwargs=env_kwargs, eval_freq=args.eval_freq,
                      checkpoint_freq=args.checkpoint_freq,
                      progress=not args.quiet and not args.json)
        steps = int(model.num_timesteps)
    except KeyboardInterrupt:
        completed, steps = False, None
    except (ValueError, TypeError) as exc:
        raise UsageError(str(exc)) from None
    files = sorted(str(p.relative_to(args.out)) for p in Path(args.out).rglob("*") if p.is_file())
    return {"completed": completed, "env_id": args.env, "seed": args.seed,
            "timesteps": steps, "out": str(args.out), "files": files}


def format_text(result: dict) -> str:
    status = "" if result["completed"] else " [INTERRUPTED: model and curve saved]"
    return (f"PPO on {result['env_id']} (seed {result['seed']}): {result['timesteps']} steps"
            f"{status}\nwrote to {result['out']}: " + ", ".join(result["files"]))
