"""The suite's report: one Markdown file, one JSON file and one figure per task.

Works on the JSON-ready task results (:meth:`agents.suite.TaskResult.to_dict`), so a resumed
run reports the tasks read back from disk exactly like the ones just computed.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

__all__ = ["exceedance_figure", "markdown", "text_summary", "write_suite_report"]

_ACT_LABEL = {"thruster": "thruster", "tagline": "tagline"}


def _p(e: Mapping[str, float]) -> str:
    return f"{e['estimate']:.3f} [{e['low']:.3f}, {e['high']:.3f}]"


def _d(e: Mapping[str, Any]) -> str:
    mark = " *" if e.get("excludes_0") else ""
    return f"{e['difference']:+.3f} [{e['low']:+.3f}, {e['high']:+.3f}]{mark}"


def _row(cells: Sequence[str]) -> str:
    return "| " + " | ".join(cells) + " |"


def _task_section(name: str, r: Mapping[str, Any]) -> list[str]:
    task = r["task"]
    head = task["headline"]
    win = {w["name"]: w for w in task["windows"]}

    def span(w: str) -> str:
        e = win[w]["end_s"]
        return f"{win[w]['start_s']:g}-{'end' if e is None else f'{e:g}'} s"

    plants = task["plants"] is not None
    lines = [f"## {name} (`{task['id']}`)", "",
             f"Headline: P(max |alpha| > {task['alpha_crit']:g} rad over {head} = "
             f"{span(head)}); {r['n_episodes']} paired episodes per controller"
             + (" and plant (worst plant shown)" if plants else "")
             + f", seeds {r['seed']}-{r['seed'] + r['n_episodes'] - 1}; cost budget "
             f"{task['cost_budget']:g}.  `*`: the paired interval against {r['baseline']} "
             "excludes 0.", ""]
    acts = None
    for m in r["headline"].values():
        acts = list(m["rms_force_kN"])
        break
    cols = ["controller", f"P(alpha > {task['alpha_crit']:g})", "CVaR0.95 max\\|alpha\\| (rad)",
            "cost rate (budget ok?)", f"P(\\|X-X_eq\\| > {task['x_crit']:g} m)"]
    cols += [f"RMS {_ACT_LABEL.get(a, a)} (kN)" for a in acts or []]
    cols += [f"vs {r['baseline']} (paired)"]
    if plants:
        cols.insert(1, "worst plant")
    lines += [_row(cols), _row(["---"] * len(cols))]
    for c, m in r["headline"].items():
        worst = r["worst_plant"][c]
        pair = r["paired"].get(c, {}).get(r["worst_plant"].get(r["baseline"], worst), {})
        cells = [c, _p(m["p_alpha"]), f"{m['cvar95_max_alpha']:.3f}",
                 f"{m['cost_rate']['estimate']:.4f} ({'yes' if m['cost_within_budget'] else 'no'})",
                 _p(m["p_x"])]
        cells += [f"{v:.0f}" for v in m["rms_force_kN"].values()]
        cells += [_d(pair[head]) if head in pair else "baseline" if c == r["baseline"] else "-"]
        if plants:
            cells.insert(1, worst)
        lines.append(_row(cells))
    lines += ["", "Windows (P(alpha > alpha_c) per window, " +
              ("worst plant" if plants else "nominal plant") + "):", ""]
    wcols = ["controller"] + [f"{w} ({span(w)})" for w in win]
    lines += [_row(wcols), _row(["---"] * len(wcols))]
    for c in r["headline"]:
        per = r["metrics"][c][r["worst_plant"][c]]
        lines.append(_row([c] + [_p(per[w]["p_alpha"]) for w in win]))
    nd = r.get("noise_decides")
    if nd:
        h = nd["headline"]
        lines += ["", f"Noise decides ({nd['controller']}, {nd['n_starts']} fixed starts x "
                  f"{len(nd['noise_seeds'])} noise seeds, plant {nd.get('plant', 'nominal')}):"
                  f" the outcome changes with the noise seed for {h['share']:.1%} of the "
                  f"starts (pooled P = {h['p_pooled']:.3f}; {h['share_if_start_irrelevant']:.1%}"
                  " if the start did not matter at all)."]
    info = r.get("controllers") or {}
    if info:
        desc = []
        for c, d in info.items():
            if d.get("kind") in ("lqr", "lqr_ff"):
                desc.append(f"{c}: R x {d['R_scale']:g}, Qv x {d['Qv_scale']:g}")
            elif d.get("kind") == "ppo":
                desc.append(f"{c}: {d['file']} ({d.get('timesteps')} steps, seed {d.get('seed')})")
            elif d.get("kind") == "learner":
                desc.append(f"{c}: {d['file']} ({d.get('algo')}, {d.get('timesteps')} steps, "
                            f"seed {d.get('seed')})")
        if desc:
            lines += ["", "Controllers: " + "; ".join(desc) + "."]
    lines += _rare_section(r.get("rare"))
    lines += ["", f"![{name}](exceedance_{name}.png)", ""]
    return lines


def _rare_cell(row: Mapping[str, Any]) -> str:
    if row.get("status") == "mc":
        return f"MC: {row['count']} events"
    from agents.rare_eval import fmt

    return fmt(row)


def _rare_section(rare: Mapping[str, Any] | None) -> list[str]:
    """Subset-simulation estimates per controller and threshold (agents.suite.rare_part)."""
    if not rare:
        return []
    ths = [f"{c:g}" for c in rare["thresholds"]]
    if rare.get("method") == "subset+start":
        how = ("P = P(\\|alpha(0)\\| > c) (exact, the start alone) + the rest P(max > c, "
               "\\|alpha(0)\\| <= c) by subset simulation, each threshold its own run; the "
               "CoV is the rest's standard deviation over P")
    else:
        how = ("one run per controller at its highest threshold, the lower ones read off "
               "the same run; the Au-Beck CoV")
    reps = rare.get("repeats", 1)
    if reps > 1:
        how += (f"; each estimate the mean of {reps} independent runs, its CoV the "
                "between-run one")
    lines = ["", f"Rare events (subset simulation, {rare['n_samples']} samples per level, "
             f"p0 = {rare['p0']:g}, at most {rare['max_levels']} levels, window "
             f"{rare['window']}; where the plain-MC count is below {rare['max_count']}; "
             f"{how}): P(max \\|alpha\\| > c) [95 % interval] and the CoV (flagged "
             "unresolved above 0.5); `<` an upper bound at the budget's resolution (no "
             f"sample above c at the last level); {rare['wall_seconds']:.0f} s.", ""]
    cols = ["controller"] + [f"P(alpha > {c})" for c in ths] + ["path-steps"]
    lines += [_row(cols), _row(["---"] * len(cols))]
    for c, rows in rare["table"].items():
        steps = sum(int(rows[t].get("path_steps", 0)) for t in ths if t in rows)
        lines.append(_row([c] + [_rare_cell(rows[t]) if t in rows else "-" for t in ths]
                          + [f"{steps:.2g}"]))
    floor = rare.get("start_floor")
    if floor:
        lines.append(_row(["start alone: P(\\|alpha(0)\\| > c), a lower bound"]
                          + [f"{floor[t]:.2g}" if t in floor else "-" for t in ths] + ["-"]))
    return lines


def _ppo_spread(r: Mapping[str, Any], prefix: str = "ppo", label: str = "PPO") -> str | None:
    """Mean +- sd over the training seeds (controllers ``<prefix>_s<seed>``) of the
    headline P."""
    ps = {c: m["p_alpha"]["estimate"] for c, m in r["headline"].items()
          if c.startswith(prefix + "_s")}
    if len(ps) < 2:
        return None
    import numpy as np

    v = np.array(list(ps.values()))
    each = ", ".join(f"{c} {p:.3f}" for c, p in ps.items())
    return (f"{label} over {len(ps)} training seeds: {v.mean():.3f} +- {v.std(ddof=1):.3f} "
            f"({each})")


def markdown(results: Mapping[str, Mapping[str, Any]], *, completed: bool,
             settings: Mapping[str, Any]) -> str:
    """The report's Markdown."""
    lines = ["# offshore-gym benchmark suite v1", "",
             f"Settings: {dict(settings)}." + ("" if completed else
                                               "  **Interrupted**: finished tasks only."), ""]
    for name, r in results.items():
        lines += _task_section(name, r)
        for prefix, label in (("ppo", "PPO"), ("residual", "Residual PPO-Lagrangian"),
                              ("ppo_lagrangian", "PPO-Lagrangian")):
            spread = _ppo_spread(r, prefix, label)
            if spread:
                lines[-3:-3] = ["", spread + "."]
    return "\n".join(lines) + "\n"


def exceedance_figure(name: str, r: Mapping[str, Any], path: Path) -> None:
    """P(max |alpha| > c) vs c over the headline window, every controller on one axis,
    Wilson intervals shaded."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.0, 4.0))
    for c, curve in r["curves"].items():
        x = [row["threshold"] for row in curve]
        line, = ax.plot(x, [row["estimate"] for row in curve], label=c)
        ax.fill_between(x, [row["low"] for row in curve], [row["high"] for row in curve],
                        color=line.get_color(), alpha=0.2, lw=0)
    ax.axvline(r["task"]["alpha_crit"], color="k", ls=":", lw=1)
    ax.set_xlabel("threshold c (rad)")
    ax.set_ylabel(f"P(max |alpha| > c), {r['task']['headline']} window")
    worst = " per controller's worst plant" if r["task"]["plants"] else ""
    ax.set_title(f"{r['task']['id']} ({r['n_episodes']} episodes{worst})", fontsize=10)
    ax.set_ylim(-0.02, 1.02)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_suite_report(out: str | Path, results: Mapping[str, Mapping[str, Any]], *,
                       completed: bool, settings: Mapping[str, Any]) -> list[str]:
    """Write ``suite.md``, ``suite.json`` and ``exceedance_<task>.png`` to ``out``; returns
    the file names."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    files = []
    for name, r in results.items():
        exceedance_figure(name, r, out / f"exceedance_{name}.png")
        files.append(f"exceedance_{name}.png")
    (out / "suite.json").write_text(json.dumps({"completed": completed, "settings": settings,
                                                "tasks": results}, indent=1) + "\n")
    (out / "suite.md").write_text(markdown(results, completed=completed, settings=settings))
    return ["suite.md", "suite.json", *files]


def text_summary(suite: Mapping[str, Any]) -> str:
    """A plain-text table per task of :meth:`agents.suite.SuiteResult.to_dict` (the CLI)."""
    lines = [] if suite.get("completed", True) else ["[INTERRUPTED: finished tasks only]"]
    for r in suite["tasks"].values():
        task = r["task"]
        lines.append(f"{task['id']}: P(max|alpha| > {task['alpha_crit']:g}) over "
                     f"{task['headline']}, {r['n_episodes']} paired episodes"
                     + (" (worst plant)" if task["plants"] else ""))
        for c, m in r["headline"].items():
            pair = r["paired"].get(c, {}).get(r["worst_plant"].get(r["baseline"], ""), {})
            d = pair.get(task["headline"])
            vs = "baseline" if c == r["baseline"] else ("" if d is None else _d(d))
            forces = " ".join(f"{a} {v:.0f} kN" for a, v in m["rms_force_kN"].items())
            lines.append(f"  {c:<10} {_p(m['p_alpha'])}  CVaR95 {m['cvar95_max_alpha']:.3f}  "
                         f"cost {m['cost_rate']['estimate']:.4f}  {forces}  {vs}")
        rare = r.get("rare")
        if rare:
            lines.append(f"  rare events ({rare['method']}, window {rare['window']}):")
            for c, rows in rare["table"].items():
                cells = "  ".join(f"P(>{t}) {_rare_cell(v)}" for t, v in rows.items())
                lines.append(f"    {c:<10} {cells}")
        nd = r.get("noise_decides")
        if nd:
            lines.append(f"  noise decides {nd['headline']['share']:.1%} of the outcomes "
                         f"({nd['controller']}, {nd['n_starts']} starts)")
    if suite.get("out"):
        lines.append(f"report in {suite['out']}/suite.md")
    return "\n".join(lines)
