"""The one library call behind ``offshore-gym rare`` and its figure."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from offshore_gym.forcing import WaveForcing
from offshore_gym.params import BargeParams
from offshore_gym.validators import check_choice, check_int

from .ams import batch_sizes, multilevel_splitting
from .montecarlo import monte_carlo
from .problems import Policy, SeaProblem
from .result import RareResult
from .subset import repeated_subset, subset_simulation

__all__ = ["METHODS", "estimate", "level_figure", "level_plot"]

METHODS = ("ams", "subset", "mc")


def estimate(params: BargeParams, forcing: WaveForcing, *, method: str, threshold: float,
             horizon: float, seed: int, policy: Policy | None = None,
             b_force: np.ndarray | None = None, skip: float = 0.0, score: str = "auto",
             n: int = 1000, k: int = 10, p0: float = 0.1, repeats: int = 1) -> RareResult:
    """P(max over the horizon of the score > threshold) for one model, sea and controller.

    ``n`` is the sample size: paths (mc), samples per level (subset), particles in all
    (ams, with ``k`` killed per iteration in all: :func:`~analysis.rare.ams.batch_sizes`
    cuts both into 10 independent batches).  ``repeats`` > 1 runs subset simulation that many
    times independently and reports the between-run CoV (:func:`repeated_subset`).  See
    :class:`~analysis.rare.problems.SeaProblem` for the other arguments.
    """
    method = check_choice("method", method, METHODS)
    problem = SeaProblem(params, forcing, horizon=horizon, policy=policy, b_force=b_force,
                         skip=skip, score=score)
    if method == "mc":
        return monte_carlo(problem, threshold, n_paths=n, seed=seed)
    repeats = check_int("repeats", repeats, minimum=1)
    if method == "subset" and repeats > 1:
        return repeated_subset(problem, threshold, repeats=repeats, n_samples=n, p0=p0,
                               seed=seed)
    if method == "subset":
        return subset_simulation(problem, threshold, n_samples=n, p0=p0, seed=seed)
    n_b, k_b, r = batch_sizes(n, k)
    return multilevel_splitting(problem, threshold, n_particles=n_b, k=k_b, batches=r,
                                seed=seed)


def level_figure(result: RareResult, path: Path) -> Path:
    """Levels and conditional probabilities of a run, as a PNG at ``path``
    (:func:`level_plot`)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    fig = level_plot(result)
    FigureCanvasAgg(fig)
    fig.savefig(path, dpi=120)
    return path


def _status(result: RareResult) -> str | None:
    """What makes the level plot degenerate, said in its title (None: nothing)."""
    cond = np.asarray(result.conditional, dtype=float)
    if result.estimate.estimate >= 1.0 and np.all(cond >= 1.0):
        return "P = 1 at the first level: nothing to split"
    if np.any(cond == 0.0):
        k = int(np.argmax(cond == 0.0))
        return (f"stalled at level {k + 1} (score {result.levels[k]:.3g}): "
                f"upper bound {result.estimate.high:.3g}")
    if not result.completed:
        return f"stopped after {len(result.levels)} levels (not completed)"
    return None


def level_plot(result: RareResult) -> Any:
    """The matplotlib Figure of :func:`level_figure` (no pyplot): the levels and the
    probabilities on a log axis clipped to the positive values drawn; a run with P = 1 at
    the first level, one that stalled (a conditional probability 0) or one stopped early
    says so in the title instead of showing "CoV inf"."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(9, 3.5), layout="constrained")
    ax1, ax2 = fig.subplots(1, 2)
    i = np.arange(1, len(result.levels) + 1)
    ax1.plot(i, result.levels, "o-")
    ax1.axhline(result.threshold, color="k", ls="--", lw=0.8, label="threshold")
    ax1.set(xlabel="level / iteration", ylabel="score level", title=f"{result.method} levels")
    ax1.legend()
    cond = np.asarray(result.conditional, dtype=float)
    cum = np.cumprod(cond)
    drawn = []
    for values, style, label in ((cum, "o-", "P(score > level)"),
                                 (cond, ".", "conditional")):
        keep = values > 0.0  # a log axis: the zeros are said in the title, not drawn
        if keep.any():
            ax2.plot(i[keep], values[keep], style, label=label)
            drawn.append(values[keep])
    ax2.set_yscale("log")
    if drawn:
        lo, hi = float(min(v.min() for v in drawn)), float(max(v.max() for v in drawn))
        ax2.set_ylim(lo / 2.0, min(2.0 * hi, 1.5))
        ax2.legend()
    status = _status(result)
    cov = f", CoV {result.cov:.2f}" if np.isfinite(result.cov) else ""
    title = f"estimate {result.estimate.estimate:.3g}{cov}"
    ax2.set(xlabel="level / iteration", ylabel="probability",
            title=title if status is None else f"{title}\n{status}")
    return fig
