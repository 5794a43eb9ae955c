"""Evaluation of learners on a suite task against the tuned baselines, written atomically."""

from __future__ import annotations

import json
import os
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

__all__ = ["compare_on_task"]


def compare_on_task(task: str, controllers: Mapping[str, object], out: str | os.PathLike, *,
                    n_episodes: int = 256, seed: int | None = None,
                    baseline: str = "lqr_ff", with_ppo: bool = False) -> dict[str, Any]:
    """:func:`agents.suite.evaluate_task` of ``controllers`` plus the task's tuned LQR+ff
    (the baseline of the paired differences), the result written to ``out`` as JSON.

    With ``with_ppo`` the task's shipped plain PPOs (``ppo_<task>_s<k>.zip``) are scored
    too, and ``"paired_vs_ppo"`` holds, per controller of ``controllers``, per PPO and
    plant, the headline-window difference P(controller) - P(PPO) with Newcombe's paired
    interval (the same episodes: seeds ``seed ..``).

    The JSON is written to a temporary name and renamed only after every controller has
    been evaluated: a controller returning NaN (evaluate_task raises ValueError naming
    it) or an interrupt leaves no file behind.
    """
    from agents.evaluate import paired_interval
    from agents.suite import TEST_SEED, evaluate_task, get_task, task_controllers

    task_ = get_task(task)
    base, _ = task_controllers(task_, ppo=with_ppo)
    # the plain PPOs only (ppo_s<k>): task_controllers also lists the shipped learners,
    # e.g. ppo_lagrangian_s<k>, which are not references of the paired comparison
    ppos = ({k: v for k, v in base.items() if re.fullmatch(r"ppo_s\d+", k)}
            if with_ppo else {})
    ctrls = {baseline: base[baseline], **ppos, **controllers}
    res = evaluate_task(task_, ctrls, TEST_SEED if seed is None else seed, n_episodes,
                        baseline=baseline, keep_traces=bool(ppos))
    data = res.to_dict()
    if ppos:
        head = task_.window(task_.headline)
        vs: dict[str, Any] = {}
        for name in controllers:
            vs[name] = {}
            for ref in ppos:
                vs[name][ref] = {}
                for plant, trace in res.traces[name].items():
                    ia = trace.exceeds("alpha", head, task_.alpha_crit)
                    ib = res.traces[ref][plant].exceeds("alpha", head, task_.alpha_crit)
                    d, lo, hi = paired_interval(ia, ib)
                    vs[name][ref][plant] = {"difference": d, "low": lo, "high": hi,
                                            "excludes_0": bool(lo > 0 or hi < 0)}
        data["paired_vs_ppo"] = vs
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(out.name + ".tmp")
    tmp.write_text(json.dumps(data, indent=1, default=float))
    os.replace(tmp, out)
    return data


def main(argv: list[str] | None = None) -> int:
    """``python -m agents.learners.evaluate TASK POLICY.zip ... --out FILE [--episodes N]``:
    the policies (each with its JSON beside it, :func:`agents.learners.load_policy`)
    against the tuned LQR+ff and the shipped plain PPOs of the task, 1024 paired episodes
    by default (the suite's test seeds)."""
    import argparse

    from agents.learners.train import load_policy
    from agents.suite import get_task

    ap = argparse.ArgumentParser(prog="python -m agents.learners.evaluate",
                                 description=main.__doc__)
    ap.add_argument("task")
    ap.add_argument("policies", nargs="+", type=Path)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--episodes", type=int, default=1024)
    args = ap.parse_args(argv)
    task = get_task(args.task)
    ctrls = {p.stem if p.stem != "model" else p.parent.name: load_policy(p, task.id)
             for p in args.policies}
    data = compare_on_task(task.name, ctrls, args.out, n_episodes=args.episodes,
                           with_ppo=True)
    for name, h in data["headline"].items():
        p = h["p_alpha"]
        print(f"{name:40s} P {p['estimate']:.3f} [{p['low']:.3f}, {p['high']:.3f}] "
              f"CVaR {h['cvar95_max_alpha']:.3f} P_x {h['p_x']['estimate']:.3f} "
              f"RMS {h['rms_force_kN']}")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    import sys

    sys.exit(main())
