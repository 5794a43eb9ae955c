"""``offshore-gym benchmark``: evaluate controllers on paired episodes (agents.evaluate).

Register in :data:`offshore_gym.cli.SUBCOMMANDS` as ``"agents.cli_benchmark"``.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import Any

import gymnasium as gym

from offshore_gym.cli import (
    UsageError,
    add_subparser,
    command_line,
    float_list,
    nonnegative_int,
    note,
    positive_float,
    positive_int,
    write_run_files,
)
from offshore_gym.overrides import parse_sigma

from .evaluate import compare, evaluate
from .lqr import LQRController

__all__ = ["add_parser", "run", "format_text", "BUILTIN"]

#: Controllers known by name (anything else is taken as a path to a PPO zip).
BUILTIN = ("zero", "lqr", "lqr_ff", "lqr_sampled", "lqr_ff_sampled")


def _sigma(text: str) -> float:
    try:
        return parse_sigma(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """The ``benchmark`` parser."""
    p = add_subparser(
        subparsers, "benchmark", help="compare controllers by exceedance and jump probabilities",
        description=(
            "Run N paired episodes (episode j seeded seed + j for every controller) of an\n"
            "offshore environment under each controller and report P(max |alpha| > a_c),\n"
            "P(max |X - X_eq| > x_c) and P(jump to the large-amplitude attractors) with Wilson\n"
            "intervals, RMS and 99th percentile of |alpha|, RMS actuator force and the mean\n"
            "return; then each controller against the first one (paired differences with\n"
            "Newcombe intervals). Ctrl-C stops after the current batch and reports it."),
    )
    p.add_argument("--env", default="OffshoreCrane-v0", help="environment id")
    p.add_argument("--controllers", default="zero,lqr,lqr_ff",
                   help="comma-separated: zero, lqr, lqr_ff (LQR + wave feedforward), "
                        "lqr_sampled, lqr_ff_sampled (the sampled-data designs) or paths to "
                        "PPO zips; the first is the reference of the comparisons")
    p.add_argument("--episodes", type=positive_int, default=256, help="episodes (paired)")
    p.add_argument("--seed", type=nonnegative_int, default=0, help="seed of episode 0")
    p.add_argument("--sigma", type=_sigma, default=None, metavar="S",
                   help="noise level or preset (small, large); default: the env's (small)")
    p.add_argument("--horizon", type=positive_int, default=None,
                   help="control intervals per episode (default: the registered limit)")
    p.add_argument("--transient", type=nonnegative_int, default=0,
                   help="observations at the start left out of maxima and RMS")
    p.add_argument("--alpha", type=float_list, default=[0.02, 0.05, 0.1],
                   help="thresholds of max |alpha|, rad (comma-separated)")
    p.add_argument("--x", type=float_list, default=[2.0, 3.0, 5.0],
                   help="thresholds of max |X - X_eq|, m (comma-separated)")
    p.add_argument("--jump-amplitude", type=positive_float, default=5.0,
                   help="per-period surge amplitude (m) above which a jump is counted")
    p.add_argument("--batch", type=positive_int, default=256, help="episodes at once")
    p.add_argument("--out", type=Path, metavar="DIR", help="write summary.json and command.txt")
    p.add_argument("--json", action="store_true", help="print the result as JSON only")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    return p


def _controller(name: str, env_id: str, sigma: float | None) -> Any:
    if name == "zero":
        return "zero"
    if name in BUILTIN:
        env = gym.make(env_id, **({} if sigma is None else {"sigma": sigma}))
        try:
            return LQRController.from_env(env, feedforward=name.startswith("lqr_ff"),
                                          sampled=name.endswith("_sampled"))
        finally:
            env.close()
    if not Path(name).is_file():
        raise UsageError(f"--controllers: {name!r} is neither one of {BUILTIN} nor a model file")
    return name


def run(args: argparse.Namespace) -> dict:
    """Evaluate every controller; returns the reports and the paired comparisons."""
    names = [n.strip() for n in args.controllers.split(",") if n.strip()]
    if not names:
        raise UsageError("--controllers: give at least one controller")
    try:
        gym.spec(args.env)
    except gym.error.Error:
        raise UsageError(f"--env: {args.env!r} is not a registered environment") from None
    reports, completed = {}, True
    for name in names:
        ctrl = _controller(name, args.env, args.sigma)
        try:
            rep = evaluate(ctrl, args.env, n_episodes=args.episodes, seed=args.seed,
                           sigma=args.sigma, horizon_steps=args.horizon,
                           transient_steps=args.transient, thresholds_alpha=args.alpha,
                           thresholds_x=args.x, jump_band=(args.jump_amplitude, math.inf),
                           batch_size=args.batch, progress=not args.quiet and not args.json)
        except ValueError as exc:
            raise UsageError(str(exc)) from None
        reports[name] = rep
        if not rep.completed:
            completed = False
            note(args, f"interrupted during {name}: reporting the batches that finished")
            break
    comparisons = []
    ref = names[0]
    if completed:
        comparisons = [compare(reports[n], reports[ref]) for n in names[1:]]
        for c, n in zip(comparisons, names[1:], strict=True):
            c["a"], c["b"] = n, ref
    result = {"command": command_line(args), "completed": completed,
              "reports": {n: r.to_dict() for n, r in reports.items()},
              "summaries": {n: r.summary() for n, r in reports.items()},
              "comparisons": comparisons}
    if args.out is not None:
        write_run_files(args.out, args, result)
    return result


def format_text(result: dict) -> str:
    """Summaries, then the paired differences."""
    lines = [] if result["completed"] else ["[INTERRUPTED]"]
    for name, text in result["summaries"].items():
        lines.append(f"[{name}] " + text)
    for c in result["comparisons"]:
        lines.append(f"paired: {c['a']} - {c['b']} ({c['confidence']:.0%} Newcombe intervals)")
        for key, label in (("exceed_alpha", "alpha"), ("exceed_x", "|X-X_eq|")):
            for row in c[key]:
                lines.append(f"  dP(max {label} > {row['threshold']:g}) = "
                             f"{row['difference']:+.4f} [{row['lower']:+.4f}, "
                             f"{row['upper']:+.4f}]")
        j, r = c["jump"], c["return"]
        lines.append(f"  dP(jump) = {j['difference']:+.4f} [{j['lower']:+.4f}, "
                     f"{j['upper']:+.4f}]; d(return) = {r['difference']:+.5g} "
                     f"[{r['lower']:+.5g}, {r['upper']:+.5g}]")
    return "\n".join(lines)
