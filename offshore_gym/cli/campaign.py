"""``offshore-gym campaign``: risk maps over sea states (run, status, report).

``campaign run FILE [--local-workers N | --scheduler ADDRESS]`` computes the chunks the
campaign's store lacks (in-process by default; Dask with the ``distributed`` extra);
Ctrl-C keeps every finished chunk and the next ``run`` computes only the rest.
``campaign status FILE`` counts finished chunks per cell; ``campaign report FILE --out DIR``
writes report.md, report.json and risk_maps.png.  The library lives in
``agents.campaign`` and is reached by the dotted strings below (the core never imports
``agents``).

Register in :data:`offshore_gym.cli.app.SUBCOMMANDS` as ``"offshore_gym.cli.campaign"``.
"""

from __future__ import annotations

import argparse
from typing import Any

from offshore_gym.cli.app import UsageError, add_subparser, call, positive_float, positive_int

__all__ = ["LIBRARIES", "LIBRARY", "add_parser", "format_text", "run"]

#: The library functions behind the actions (resolved at run time).
LIBRARIES = {"run": "agents.campaign.cli_support:run_file",
           "status": "agents.campaign.cli_support:status_file",
           "report": "agents.campaign.cli_support:report_file"}
#: The main one (``campaign run``).
LIBRARY = LIBRARIES["run"]
#: The report's --out is the report folder, written by the library (not a run folder).
RUN_FOLDER = False


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """The ``campaign`` parser with its three actions."""
    p = add_subparser(
        subparsers, "campaign", help="risk maps over sea states: run, status, report",
        description=(
            "A campaign file (YAML, see examples/campaign_small.yaml) sweeps controllers over\n"
            "a grid of sea states (hs, tp, sigma, wave_period, actuator limits, plant\n"
            "variants), each cell cut into chunks of paired episodes with seeds derived from\n"
            "(seed, cell, chunk): the results are bitwise the same on any executor. Chunks\n"
            "are stored checksummed beside the file (store: in the file to change it)."))
    actions = p.add_subparsers(dest="action", metavar="ACTION", required=True)
    r = actions.add_parser("run", help="compute the missing chunks")
    r.add_argument("file", help="campaign file (YAML)")
    where = r.add_mutually_exclusive_group()
    where.add_argument("--local-workers", type=positive_int, metavar="N",
                       help="start a Dask LocalCluster of N worker processes")
    where.add_argument("--scheduler", metavar="ADDRESS",
                       help="use the Dask scheduler at ADDRESS (tcp://host:8786)")
    r.add_argument("--timeout", type=positive_float, default=10.0, metavar="S",
                   help="seconds to wait for the scheduler (default 10)")
    r.add_argument("--max-chunks", type=positive_int, metavar="N",
                   help="stop after computing N chunks (the rest on the next run)")
    s = actions.add_parser("status", help="finished chunks per cell")
    s.add_argument("file", help="campaign file (YAML)")
    o = actions.add_parser("report", help="risk maps, difference map, Markdown + JSON")
    o.add_argument("file", help="campaign file (YAML)")
    o.add_argument("--out", metavar="DIR", help="write report.md, report.json, risk_maps.png")
    for q in (r, s, o):
        q.add_argument("--json", action="store_true", help="print one JSON document")
        q.add_argument("--quiet", action="store_true", help="no progress bars")
    return p


def run(args: argparse.Namespace) -> dict:
    """Dispatch the action to its library function; return its JSON-ready result."""
    if args.action == "run":
        try:
            result = call(LIBRARIES["run"], args.file, local_workers=args.local_workers,
                          scheduler=args.scheduler, timeout=args.timeout,
                          progress=not args.quiet and not args.json,
                          max_chunks=args.max_chunks)
        except (ConnectionError, ImportError) as exc:
            raise UsageError(str(exc)) from None
    elif args.action == "status":
        result = call(LIBRARIES["status"], args.file)
        return {**result.to_dict(), "completed": True}
    else:
        result = call(LIBRARIES["report"], args.file, args.out)
        return {**result.to_dict(), "completed": True}
    return result.to_dict()


def format_text(result: dict) -> str:
    """A few lines per action."""
    if "computed" in result:
        return (f"{result['campaign']}: {result['computed']} chunks computed, "
                f"{result['already_done']} already in the store, of {result['total_chunks']} "
                f"({result['executor']}, {result['wall_seconds']:.1f} s)"
                + (f"; recomputed corrupt: {len(result['corrupt_recomputed'])}"
                   if result["corrupt_recomputed"] else "")
                + ("" if result["completed"] else "; INTERRUPTED: run again to finish"))
    if "cells_complete" in result:
        lines = [f"{result['campaign']}: {result['done']}/{result['total_chunks']} chunks, "
                 f"{result['cells_complete']}/{len(result['cells'])} cells complete; store "
                 f"{result['store']}"]
        for c in result["cells"]:
            vals = ", ".join(f"{k}={v}" for k, v in c["values"].items())
            lines.append(f"  cell {c['cell']:4d} ({vals}): {c['done']}/{c['chunks']}")
        if result["corrupt"]:
            lines.append(f"  corrupt (recomputed by the next run): {len(result['corrupt'])}")
        return "\n".join(lines)
    lines = [f"campaign {result['campaign']['name']}"
             + ("" if all(c["n"] for c in result["cells"]) else " (incomplete)")]
    for c in result["cells"]:
        vals = ", ".join(f"{k}={v}" for k, v in c["values"].items())
        if c["n"]:
            lines.append(f"  {vals} {c['controller']}: P = {_p(c['estimate'])} "
                         f"[{_p(c['low'])}, {_p(c['high'])}]"
                         + (" operable" if c["operable"] else ""))
    if result.get("files"):
        lines.append("files: " + ", ".join(result["files"].values()))
    return "\n".join(lines)


def _p(value: float) -> str:
    """A probability for the text table: four decimals, or three significant digits below
    1e-3 (a rare-event campaign's estimates are 1e-6 and less)."""
    return f"{value:.4f}" if value == 0.0 or value >= 1e-3 else f"{value:.3g}"
