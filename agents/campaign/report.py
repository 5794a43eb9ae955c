"""The campaign's report: risk maps per controller, a difference map, Markdown + JSON.

Per cell and controller, P = P(event) over the cell's episodes (chunks in index order) with
its Wilson interval [low, high] (:func:`offshore_gym.stats.wilson_interval`).  A cell is
**operable** when high < budget: the event's probability is below the budget at the
campaign's confidence (one-sided level (1 + confidence) / 2).  The **budget contour** is
the level P = budget of the point estimates.  The **difference map** of ``compare: [a, b]``
is p_a - p_b on the paired episodes (every controller of a cell saw the same seeds) with
Newcombe's paired interval (:func:`agents.evaluate.paired_interval`); a cell is marked
significant when that interval excludes 0.

Maps are drawn over the first two axes (y = the first, x = the second); further axes give
one row of panels per combination of their values.

A rare-event campaign (``method: subset | ams``) reports each cell's estimate with the
estimator's lognormal interval and CoV (:func:`agents.rare_eval.rare_exceedance`); an
"upper bound" cell has estimate 0 and the bound as ``high``; a "not reached" cell (the
levels stalled below the threshold) has no numbers.  There is no difference map.
"""

from __future__ import annotations

import itertools
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from agents.campaign.spec import CampaignSpec
from agents.campaign.store import ChunkStore
from agents.evaluate import exceedance_indicator, paired_interval, proportion

__all__ = ["CampaignReport", "build_report", "event_indicator"]


def event_indicator(spec: CampaignSpec, episodes: dict[str, np.ndarray]) -> np.ndarray:
    """Per episode: did the campaign's event happen (agents.evaluate's definitions:
    terminated episodes exceed every threshold below the failure limit)."""
    quantity, threshold = spec.event
    if quantity == "jump":
        return episodes["jump"].astype(bool)
    values = episodes["max_abs_alpha" if quantity == "alpha" else "max_abs_x"]
    limit = float(episodes["limits"][1 if quantity == "alpha" else 0])
    return exceedance_indicator(values, episodes["terminated"].astype(bool), limit, threshold)


class CampaignReport:
    """Figures of a campaign's store: ``cells`` (one row per cell and controller),
    ``difference`` (per cell, when ``compare`` is set), ``completed`` (every cell in)."""

    def __init__(self, spec: CampaignSpec, cells: list[dict[str, Any]],
                 difference: list[dict[str, Any]] | None) -> None:
        self.spec = spec
        self.cells = cells
        self.difference = difference
        self.completed = all(c["n"] == spec.episodes for c in cells)
        self.files: dict[str, str] = {}

    def grid(self, controller: str, key: str) -> np.ndarray:
        """``key`` ("estimate", "low", "high", "width") of ``controller`` over the grid's
        shape (NaN where a cell is missing)."""
        out = np.full(len(self.spec.cells()), np.nan)
        for row in self.cells:
            if row["controller"] == controller and row["n"] > 0:
                out[row["cell"]] = row["high"] - row["low"] if key == "width" else row[key]
        return out.reshape(self.spec.shape)

    def to_dict(self) -> dict[str, Any]:
        return {"campaign": self.spec.to_dict(), "cells": self.cells,
                "difference": self.difference, "completed": self.completed,
                "files": self.files}

    # --- presentation --------------------------------------------------------------------
    def markdown(self) -> str:
        s = self.spec
        q, c = s.event
        event = "jump" if q == "jump" else f"max |{'alpha' if q == 'alpha' else 'X - X_eq'}|" \
                                           f" > {c:g}"
        if s.is_rare:
            how = (f"{'subset simulation' if s.method == 'subset' else 'AMS'} "
                   f"({s.episodes} {'samples per level' if s.method == 'subset' else 'particles'}, "
                   f"{dict(s.rare)}) over paths of {s.horizon_steps} steps per cell, 95 % "
                   "lognormal intervals from the estimator's CoV")
        else:
            how = (f"{s.episodes} paired episodes of {s.horizon_steps} steps per cell, "
                   f"Wilson {s.confidence:.0%} intervals")
        lines = [f"# Campaign {s.name}", "",
                 f"P({event}) on {s.env_id}, {how}; "
                 f"budget {s.budget:g}; operable = upper bound below the budget.  Seed "
                 f"{s.seed}, fingerprint `{s.fingerprint[:12]}`.", ""]
        if not self.completed:
            lines += ["**Incomplete**: cells without all chunks are left empty.", ""]
        names = list(s.axis_names)
        lines.append("| " + " | ".join(names) + " | controller | P | low | high | operable |")
        lines.append("|" + "---|" * (len(names) + 5))
        cells = s.cells()
        for row in self.cells:
            vals = [str(v) for _, v in cells[row["cell"]].values]
            if row["n"] == 0:
                lines.append("| " + " | ".join(vals) + f" | {row['controller']} | - | - | - | - |")
                continue
            f = ".3g" if s.is_rare else ".4f"  # rare estimates span decades
            if row.get("status") == "not reached":
                lo = row["level"]
                lines.append("| " + " | ".join(vals) + f" | {row['controller']} | not reached"
                             + ("" if lo is None else f" (levels stall at {lo:.3g})")
                             + " | - | - | no |")
                continue
            lines.append("| " + " | ".join(vals) + f" | {row['controller']} | "
                         f"{row['estimate']:{f}} | {row['low']:{f}} | {row['high']:{f}} | "
                         f"{'yes' if row['operable'] else 'no'} |")
        if self.difference:
            a, b = s.compare
            lines += ["", f"## Difference {a} - {b} (Newcombe paired interval)", "",
                      "| " + " | ".join(names) + " | difference | low | high | significant |",
                      "|" + "---|" * (len(names) + 4)]
            for row in self.difference:
                vals = [str(v) for _, v in cells[row["cell"]].values]
                lines.append("| " + " | ".join(vals) + f" | {row['difference']:+.4f} | "
                             f"{row['low']:+.4f} | {row['high']:+.4f} | "
                             f"{'yes' if row['significant'] else 'no'} |")
        if "figure" in self.files:
            lines += ["", f"![risk maps]({Path(self.files['figure']).name})"]
        return "\n".join(lines) + "\n"

    def figure(self, path: str | Path) -> Path:
        """Risk maps (P with budget contour and operable cells; interval width) per
        controller, and the difference map; saved to ``path`` (PNG)."""
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        s = self.spec
        shape = s.shape
        ny, nx = (shape[0], shape[1]) if len(shape) >= 2 else (1, shape[0])
        facets = list(itertools.product(*(range(n) for n in shape[2:])))
        cols = len(s.controllers) + (1 if self.difference else 0)
        rows = 2 * len(facets)
        fig, axs = plt.subplots(rows, cols, figsize=(3.6 * cols, 3.0 * rows), squeeze=False)
        names = s.axis_names
        xv = [str(v) for v in (s.axes[1][1] if len(shape) >= 2 else s.axes[0][1])]
        yv = [str(v) for v in s.axes[0][1]] if len(shape) >= 2 else [""]
        xl = names[1] if len(shape) >= 2 else names[0]
        yl = names[0] if len(shape) >= 2 else ""
        for f, facet in enumerate(facets):
            sub = (slice(None), slice(None), *facet) if len(shape) >= 2 else (slice(None),)
            tag = ", ".join(f"{names[2 + i]}={s.axes[2 + i][1][j]}" for i, j in enumerate(facet))
            for j, ctrl in enumerate(s.controllers):
                p = self.grid(ctrl, "estimate")[sub].reshape(ny, nx)
                high = self.grid(ctrl, "high")[sub].reshape(ny, nx)
                width = self.grid(ctrl, "width")[sub].reshape(ny, nx)
                ax = axs[2 * f, j]
                im = ax.imshow(p, origin="lower", vmin=0.0, vmax=1.0, cmap="magma_r",
                               aspect="auto")
                if ny > 1 and nx > 1 and np.isfinite(p).all() and p.min() < s.budget < p.max():
                    ax.contour(p, levels=[s.budget], colors="cyan", linewidths=1.5)
                oy, ox = np.nonzero(high < s.budget)
                ax.scatter(ox, oy, marker="s", s=160, facecolors="none", edgecolors="lime",
                           linewidths=1.5, label="operable")
                ax.set_title(f"P: {Path(ctrl).name}" + (f" ({tag})" if tag else ""), fontsize=9)
                fig.colorbar(im, ax=ax, fraction=0.046)
                ax2 = axs[2 * f + 1, j]
                im2 = ax2.imshow(width, origin="lower", vmin=0.0, cmap="viridis", aspect="auto")
                ax2.set_title(f"interval width: {Path(ctrl).name}", fontsize=9)
                fig.colorbar(im2, ax=ax2, fraction=0.046)
                for a in (ax, ax2):
                    _ticks(a, xv, yv, xl, yl)
            if self.difference:
                d = np.full(len(s.cells()), np.nan)
                sig = np.zeros(len(s.cells()), dtype=bool)
                for row in self.difference:
                    d[row["cell"]], sig[row["cell"]] = row["difference"], row["significant"]
                d = d.reshape(shape)[sub].reshape(ny, nx)
                sig = sig.reshape(shape)[sub].reshape(ny, nx)
                ax = axs[2 * f, cols - 1]
                im = ax.imshow(d, origin="lower", vmin=-1.0, vmax=1.0, cmap="RdBu_r",
                               aspect="auto")
                sy, sx = np.nonzero(sig)
                ax.scatter(sx, sy, marker="*", s=80, color="k", label="significant")
                a, b = (Path(c).name for c in s.compare)
                ax.set_title(f"P({a}) - P({b}); * = significant", fontsize=9)
                fig.colorbar(im, ax=ax, fraction=0.046)
                _ticks(ax, xv, yv, xl, yl)
                axs[2 * f + 1, cols - 1].axis("off")
        fig.suptitle(f"{s.name}: P(event) with budget {s.budget:g} (cyan contour), "
                     f"operable cells (green squares: upper bound < budget)", fontsize=10)
        fig.tight_layout()
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(path, dpi=110)
        plt.close(fig)
        return path

    def write(self, out: str | Path) -> dict[str, str]:
        """``report.md``, ``report.json`` and ``risk_maps.png`` in the folder ``out``."""
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        self.files["figure"] = str(self.figure(out / "risk_maps.png"))
        (out / "report.md").write_text(self.markdown())
        self.files["markdown"] = str(out / "report.md")
        self.files["json"] = str(out / "report.json")
        (out / "report.json").write_text(json.dumps(self.to_dict(), indent=1, default=_json))
        return self.files


def _ticks(ax: Any, xv: list[str], yv: list[str], xl: str, yl: str) -> None:
    ax.set_xticks(range(len(xv)), xv)
    ax.set_yticks(range(len(yv)), yv)
    ax.set_xlabel(xl)
    ax.set_ylabel(yl)


def _json(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    if isinstance(value, (np.floating, np.integer, np.bool_)):
        return value.item()
    raise TypeError(f"not JSON-serialisable: {value!r}")


def build_report(spec: CampaignSpec) -> CampaignReport:
    """The figures of every cell whose chunks are all in the store (module docstring)."""
    store = ChunkStore(spec)
    if spec.is_rare:
        return CampaignReport(spec, _rare_rows(spec, store), None)
    rows: list[dict[str, Any]] = []
    indicators: dict[tuple[int, str], np.ndarray] = {}
    for cell in spec.cells():
        for ctrl in spec.controllers:
            ep = store.episodes(cell.index, ctrl)
            row: dict[str, Any] = {"cell": cell.index, "values": dict(cell.values),
                                   "controller": ctrl}
            if ep is None:
                rows.append({**row, "n": 0})
                continue
            ind = event_indicator(spec, ep)
            indicators[cell.index, ctrl] = ind
            prop = proportion(ind, spec.confidence)
            rows.append({**row, **prop, "operable": bool(prop["high"] < spec.budget),
                         "terminated": int(ep["terminated"].sum())})
    difference = None
    if spec.compare is not None:
        a, b = spec.compare
        difference = []
        for cell in spec.cells():
            if (cell.index, a) in indicators and (cell.index, b) in indicators:
                d, lo, hi = paired_interval(indicators[cell.index, a],
                                            indicators[cell.index, b], spec.confidence)
                difference.append({"cell": cell.index, "values": dict(cell.values),
                                   "difference": d, "low": lo, "high": hi,
                                   "significant": bool(lo > 0.0 or hi < 0.0)})
    return CampaignReport(spec, rows, difference)


def _rare_rows(spec: CampaignSpec, store: ChunkStore) -> list[dict[str, Any]]:
    """One row per cell and controller from its rare-event chunk (``n`` 0 if missing)."""
    from agents.campaign.chunks import RARE_STATUS, Task, chunk_seed
    from agents.campaign.store import CorruptChunkError

    rows = []
    for cell in spec.cells():
        for ctrl in spec.controllers:
            row: dict[str, Any] = {"cell": cell.index, "values": dict(cell.values),
                                   "controller": ctrl}
            task = Task(cell.index, ctrl, 0, chunk_seed(spec.seed, cell.index, 0),
                        spec.episodes)
            try:
                a = store.read(task)
            except (FileNotFoundError, CorruptChunkError):
                rows.append({**row, "n": 0})
                continue
            status = RARE_STATUS[int(a["status"][0])]
            est, low, high = (float(v) for v in a["probability"])
            level = float(a["level"][0])
            rows.append({**row, "n": spec.episodes, "status": status, "estimate": est,
                         "low": low, "high": high, "cov": float(a["cov"][0]),
                         "level": None if math.isnan(level) else level,
                         "path_steps": int(a["path_steps"][0]),
                         "operable": bool(status != "not reached" and high < spec.budget)})
    return rows
