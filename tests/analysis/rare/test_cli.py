"""``offshore-gym rare`` (registered here on top of the app's list of subcommands)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from offshore_gym.cli import app, rare
from offshore_gym.cli.app import to_json


def _run(argv: list[str]) -> dict:
    parser = app.build_parser([*app.SUBCOMMANDS, "offshore_gym.cli.rare"]
                              if "offshore_gym.cli.rare" not in app.SUBCOMMANDS
                              else None)
    args = parser.parse_args(argv)
    args._argv = argv
    return args._command.run(args)


def test_rare_subset_with_lqr_writes_a_figure(tmp_path):
    out = tmp_path / "run"
    res = _run(["rare", "--model", "crane", "--controller", "lqr", "--method", "subset",
                "--threshold", "0.024", "--horizon", "80", "--skip", "24", "--n", "200",
                "--seed", "1", "--sigma", "large", "--out", str(out), "-q"])
    assert res["method"] == "subset" and res["controller"] == "lqr"
    p = res["probability"]
    assert 0.0 < p["low"] <= p["estimate"] <= p["high"] < 1e-2
    assert (out / "rare_levels.png").stat().st_size > 0
    assert json.loads((out / "summary.json").read_text())["n_levels"] == res["n_levels"]
    assert "estimate" in rare.format_text(json.loads(to_json(res)))


def test_rare_rejects_k_not_below_n():
    with pytest.raises(app.UsageError, match="k must be smaller than n_particles=10"):
        _run(["rare", "--model", "barge", "--method", "ams", "--threshold", "5",
              "--horizon", "40", "--n", "10", "--k", "10", "--seed", "0"])


def _result(levels, cond, estimate, high, cov, completed=True):
    from analysis.rare.result import RareResult
    from offshore_gym.stats import Estimate

    return RareResult("subset", 0.5, Estimate(estimate, 0.0 if estimate == 0 else estimate / 2,
                                              high), cov, len(levels), 100,
                      np.array(levels, dtype=float), np.array(cond, dtype=float), completed)


def test_level_plot_of_degenerate_runs_says_so_and_clips_the_axis():
    """Issue 11: no log axis down to 1e-314 and no "CoV inf" -- the title says why."""
    from analysis.rare.cli_support import level_plot

    ones = level_plot(_result([0.5], [1.0], 1.0, 1.0, 0.0))
    ax = ones.axes[1]
    assert "P = 1 at the first level: nothing to split" in ax.get_title()
    assert ax.get_ylim()[0] >= 0.1
    stalled = level_plot(_result([0.2, 0.3], [0.1, 0.0], 0.0, 3e-3, math.inf))
    ax = stalled.axes[1]
    assert "stalled at level 2" in ax.get_title() and "inf" not in ax.get_title()
    lo, hi = ax.get_ylim()
    assert 1e-2 <= lo < 0.1 and hi <= 1.5  # the positive values drawn: 0.1 (twice)
    normal = level_plot(_result([0.2, 0.5], [0.1, 0.2], 0.02, 0.05, 0.3))
    assert normal.axes[1].get_title() == "estimate 0.02, CoV 0.30"
    assert normal.axes[1].get_ylim()[0] == pytest.approx(0.01)


def test_rare_repeats_reports_the_between_run_spread():
    # --repeats R: R independent subset runs; the summary holds their estimates, whose mean
    # is the estimate and whose spread gives the CoV
    res = _run(["rare", "--model", "crane", "--controller", "lqr", "--method", "subset",
                "--threshold", "0.024", "--horizon", "80", "--skip", "24", "--n", "200",
                "--seed", "1", "--sigma", "large", "--repeats", "3", "-q"])
    runs = np.array(res["batch_estimates"])
    assert runs.shape == (3,) and np.all(runs > 0.0)
    assert res["probability"]["estimate"] == pytest.approx(runs.mean(), rel=1e-12)
    assert res["cov"] == pytest.approx(runs.std(ddof=1) / (math.sqrt(3) * runs.mean()),
                                       rel=1e-9)
