"""``offshore-gym rare``: exceedance probabilities far below plain Monte Carlo's reach.

P(max over the horizon of |alpha| (crane) or |X - X_eq| (barge) > threshold) with a
controller in the loop, by adaptive multilevel splitting, subset simulation or plain
Monte Carlo (:func:`analysis.rare.cli_support.estimate`, named by :data:`LIBRARY` and
resolved at run time: the core does not import ``analysis``).  The LQR controllers are
the environments' designs (``agents.lqr.LQRController.from_env``, also resolved by name).
Printed: the estimate, its 95 % interval, the estimator's CoV and the path-steps spent;
with --out a figure of the levels and conditional probabilities.
"""

from __future__ import annotations

import argparse
from typing import Any

from offshore_gym.cli.app import (
    add_common_options,
    add_subparser,
    call,
    load,
    note,
    positive_float,
    positive_int,
    resolve_args,
    resolve_seed,
    write_run_files,
)
from offshore_gym.spec import spec_of

__all__ = ["LIBRARY", "FIGURE", "add_parser", "run", "format_text"]

LIBRARY = "analysis.rare.cli_support:estimate"
FIGURE = "analysis.rare.cli_support:level_figure"
LQR = "agents.lqr:LQRController"
CONTROLLERS = ("zero", "lqr", "lqr_ff")


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """The ``rare`` parser."""
    p = add_subparser(
        subparsers, "rare",
        help="rare-event probabilities (splitting, subset simulation, MC) with a controller",
        description=(
            "Estimate P(max |alpha| > threshold) (crane) or P(max |X - X_eq| > threshold)\n"
            "(barge) over --horizon seconds, the score sampled every control interval\n"
            "(T_w / 16), with the zero action or the environment's LQR in the loop.  Ctrl-C\n"
            "stops the run and prints the levels finished."
        ),
        epilog=(
            "examples:\n"
            "  offshore-gym rare --model crane --controller lqr --method subset "
            "--threshold 0.024 --horizon 80 --skip 24 --seed 1\n"
            "  offshore-gym rare --model barge --method ams --threshold 5.5 --horizon 80 "
            "--seed 2 --out out/rare_barge"
        ),
    )
    g = p.add_argument_group("estimator")
    g.add_argument("--controller", choices=CONTROLLERS, default="zero",
                   help="zero action (default), LQR, or LQR with wave feedforward")
    g.add_argument("--method", choices=("ams", "subset", "mc"), default="subset",
                   help="ams: adaptive multilevel splitting; subset: subset simulation "
                        "(default); mc: plain Monte Carlo with a Wilson interval")
    g.add_argument("--threshold", type=positive_float, required=True,
                   help="the score level: rad for the crane, m for the barge")
    g.add_argument("--horizon", type=positive_float, default=80.0, metavar="SECONDS",
                   help="path length, s (default 80)")
    g.add_argument("--skip", type=float, default=0.0, metavar="SECONDS",
                   help="start-up time before the score counts, s (default 0)")
    g.add_argument("--n", type=positive_int, default=1000, metavar="N",
                   help="paths (mc), samples per level (subset) or particles (ams); "
                        "default 1000")
    g.add_argument("--k", type=positive_int, default=10,
                   help="particles killed per AMS iteration (default 10, < N)")
    g.add_argument("--repeats", type=positive_int, default=1, metavar="R",
                   help="subset: R independent runs, their mean and between-run CoV (default "
                        "1: one run with the Au-Beck CoV, which can be optimistic with a "
                        "controller in the loop; R = 10 is the honest choice there)")
    add_common_options(p)
    return p


def _controller(args: argparse.Namespace, params, forcing):
    if args.controller == "zero":
        return None, None
    import gymnasium as gym

    import offshore_gym  # noqa: F401  (registers the environments)

    env_id = f"Offshore{spec_of(params).name.capitalize()}-v0"
    env = gym.make(env_id, params=params, forcing=forcing)
    ctrl = load(LQR).from_env(env, feedforward=args.controller == "lqr_ff")
    return ctrl, env.unwrapped.B_force


def run(args: argparse.Namespace) -> dict:
    """Parse, estimate, return the result's dict (plus the run's settings)."""
    params, forcing = resolve_args(args)
    seed, drawn = resolve_seed(args)
    policy, b_force = _controller(args, params, forcing)
    res = call(LIBRARY, params, forcing, method=args.method, threshold=args.threshold,
               horizon=args.horizon, seed=seed, policy=policy, b_force=b_force,
               skip=args.skip, n=args.n, k=args.k, repeats=args.repeats)
    result = {"model": args.model, "controller": args.controller, "seed": seed,
              "seed_drawn": drawn, "horizon": args.horizon, **res.to_dict()}
    if args.out is not None:
        files = write_run_files(args.out, args, result)
        args.out.mkdir(parents=True, exist_ok=True)
        files.append(load(FIGURE)(res, args.out / "rare_levels.png"))
        note(args, "wrote " + ", ".join(str(f) for f in files))
    return result


def format_text(result: dict) -> str:
    """The human-readable summary."""
    p = result["probability"]
    low, high = p["low"], p["high"]
    cov = result["cov"]
    lines = [
        f"{result['model']}, controller {result['controller']}, {result['method']}: "
        f"P(score > {result['threshold']:g}) over {result['horizon']:g} s",
        f"  estimate {p['estimate']:.4g}  95% interval [{low:.4g}, "
        f"{high if high is None else format(high, '.4g')}]",
        f"  CoV {'n/a' if cov is None else format(cov, '.3f')}, levels {result['n_levels']}, "
        f"cost {result['path_steps']:.4g} path-steps",
    ]
    if not result["completed"]:
        lines.append("  interrupted: the estimate is that of the last level finished")
    return "\n".join(lines)
