"""agents.rare_eval: the rare-event method switch against plain Monte Carlo, bad input, and
the suite's rare-event part (gating by the plain-MC count, report)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from agents import rare_eval, suite
from agents.rare_eval import rare_exceedance
from agents.suite_report import markdown

ENV = "OffshoreCraneCalm-v1"
#: A 40 s episode (80 control intervals of 0.5 s): cheap paths.
SHORT = {"max_episode_steps": 80}
#: P(max |alpha| > THRESHOLD) ~ 1e-2 for the damping controller on SHORT (pilot of 20000
#: paths: the 0.99 quantile of the score is 0.111 rad).
THRESHOLD = 0.111


def damping(obs: np.ndarray) -> np.ndarray:
    """Thruster off, tagline against the sway rate (a controller in the loop)."""
    return np.column_stack([np.zeros(obs.shape[0]), np.clip(-20.0 * obs[:, 3], -1.0, 1.0)])


def _sd(p: float, cov: float) -> float:
    return p * cov


@pytest.mark.slow
def test_subset_and_ams_agree_with_monte_carlo() -> None:
    mc = rare_exceedance(ENV, damping, THRESHOLD, method="mc", n=6000, seed=1,
                         env_kwargs=SHORT)
    ss = rare_exceedance(ENV, damping, THRESHOLD, method="subset", n=400, seed=2,
                         env_kwargs=SHORT)
    ams = rare_exceedance(ENV, damping, THRESHOLD, method="ams", n=200, k=20, seed=3,
                          env_kwargs=SHORT)
    p_mc = mc.estimate.estimate
    assert 3e-3 < p_mc < 3e-2  # the case is the one both methods work on
    assert ss.completed and ams.completed and ss.levels[-1] == THRESHOLD
    # subset simulation: within 3 combined standard errors, each from the estimator's own
    # CoV (the Au-Beck CoV, validated in tests/analysis/rare), and the intervals overlap
    p = ss.estimate.estimate
    sd = math.hypot(_sd(p, ss.cov), _sd(p_mc, mc.cov))
    assert abs(p - p_mc) < 3.0 * sd, (p, p_mc, sd)
    assert ss.estimate.low < mc.estimate.high and mc.estimate.low < ss.estimate.high
    # AMS (10 batches of 20): here the event is mostly decided by the start state, which
    # clones inherit, so a batch's estimate is very skewed: only the order of magnitude
    # is checked
    assert p_mc / 10.0 < ams.estimate.estimate < 10.0 * p_mc
    # cost: subset used fewer path-steps than the Monte Carlo run
    assert ss.path_steps < mc.path_steps


def test_bad_input_names_the_argument() -> None:
    with pytest.raises(ValueError, match="method"):
        rare_exceedance(ENV, "zero", 0.1, method="importance")
    for bad in (0.0, -0.1):
        with pytest.raises(ValueError, match="threshold"):
            rare_exceedance(ENV, "zero", bad)
    with pytest.raises(ValueError, match="window"):
        rare_exceedance("OffshoreCrane-v0", "zero", 0.1, window="steady")


def test_nan_controller_raises_naming_the_controller() -> None:
    def broken(obs: np.ndarray) -> np.ndarray:
        return np.full((obs.shape[0], 2), np.nan)

    for method in ("subset", "mc"):
        with pytest.raises(ValueError, match="controller returned a non-finite action"):
            rare_exceedance(ENV, broken, 0.1, method=method, n=10, env_kwargs=SHORT)


def test_wrong_action_shape_raises() -> None:
    with pytest.raises(ValueError, match=r"controller must return actions of shape \(N, 2\)"):
        rare_exceedance(ENV, lambda obs: np.zeros((obs.shape[0], 3)), 0.1, method="mc", n=4,
                        env_kwargs=SHORT)


def test_window_start_is_skipped() -> None:
    # from 30 s on the zero controller's sway is the steady response, from 0 s the start
    # transient too: skipping can only lower the running max, and the score counts from
    # the window's first control instant (t = 30 s is step 60)
    full = rare_eval.env_problem(ENV, "zero", env_kwargs=SHORT, seed=0)
    late = rare_eval.env_problem(ENV, "zero", window_start=30.0, env_kwargs=SHORT, seed=0)
    assert full.first_scored == 0 and late.first_scored == 60
    u = np.random.default_rng(0).standard_normal((8, full.dim))
    assert np.all(late.scores_given(u) <= full.scores_given(u))


def test_rare_part_gates_on_the_plain_mc_count(monkeypatch) -> None:
    calls = []

    def fake_table(env, controllers, thresholds, **kw):
        calls.append((list(controllers), list(thresholds)))
        return {name: {f"{c:g}": {"status": "upper bound", "estimate": 0.0, "low": 0.0,
                                  "high": 1e-7, "cov": math.inf, "path_steps": 10}
                       for c in thresholds} for name in controllers}

    monkeypatch.setattr(rare_eval, "rare_table", fake_table)
    monkeypatch.setattr(suite, "RARE_EXTRA_PPO", {})
    n = 1024
    curves = {"zero": [{"threshold": c, "estimate": 1.0} for c in (0.03, 0.05, 0.1)],
              "lqr": [{"threshold": 0.03, "estimate": 0.5}, {"threshold": 0.05,
                                                              "estimate": 9 / n},
                      {"threshold": 0.1, "estimate": 0.0}]}
    part = suite.rare_part("Calm", {"zero": "zero", "lqr": "zero"}, curves, n)
    assert calls == [(["lqr"], [0.05, 0.1])]  # zero: never rare; lqr at 0.03: 512 events
    assert part["table"]["zero"]["0.1"] == {"status": "mc", "count": n}
    assert part["table"]["lqr"]["0.03"]["status"] == "mc"
    assert part["table"]["lqr"]["0.05"]["status"] == "upper bound"
    assert suite.rare_part("Swell", {"zero": "zero"}, {}, n) is None
    # the report shows it
    r = {"task": {"id": ENV, "headline": "full", "alpha_crit": 0.1, "x_crit": 5.0,
                  "cost_budget": 0.01, "plants": None,
                  "windows": [{"name": "full", "start_s": 0.0, "end_s": None}]},
         "n_episodes": n, "seed": 0, "baseline": None, "headline": {}, "worst_plant": {},
         "paired": {}, "metrics": {}, "rare": part}
    md = markdown({"Calm": r}, completed=True, settings={})
    assert "Rare events (subset simulation" in md and "< 1e-07" in md and "MC: 512 events" in md


def test_a_stalled_split_start_cell_is_bracketed(monkeypatch) -> None:
    # levels that stall just below c where the start nearly decides: the cell is still
    # bounded, below by the exact start share 2 Phi(-c / 0.01), above by the plain-MC Wilson
    # upper end of the suite's count (0 of 1024: 1 - 0.05^(1/1024)-like, 3.7e-3)
    from offshore_gym.stats import wilson_interval

    def fake_table(env, controllers, thresholds, **kw):
        assert kw["split_start"] and kw["repeats"] == suite.RARE_REPEATS
        return {name: {f"{c:g}": {"status": "not reached", "level": 0.02999,
                                  "message": "tie"} for c in thresholds}
                for name in controllers}

    monkeypatch.setattr(rare_eval, "rare_table", fake_table)
    monkeypatch.setattr(suite, "RARE_EXTRA_PPO", {})
    n = 1024
    curves = {"p": [{"threshold": c, "estimate": 0.0} for c in (0.03, 0.05, 0.1)]}
    part = suite.rare_part("Calm", {"p": "zero"}, curves, n)
    cell = part["table"]["p"]["0.03"]
    exact = math.erfc(0.03 / 0.01 / math.sqrt(2.0))  # 2 Phi(-3)
    assert cell["status"] == "bracket" and cell["low"] == pytest.approx(exact, rel=1e-12)
    assert cell["high"] == pytest.approx(float(wilson_interval(0, n).high), rel=1e-12)
    assert 2.6e-3 < cell["low"] < cell["high"] < 3.8e-3
    assert rare_eval.fmt(cell).startswith("[0.0027, 0.0037] (start alone to MC 0/1024")


def test_rare_table_reads_lower_thresholds_off_one_run(monkeypatch) -> None:
    from analysis.rare import RareResult, ThresholdUnreachableError
    from offshore_gym.stats import Estimate

    runs = []

    def fake(env, ctrl, c, lower=(), **kw):
        runs.append((c, list(lower)))
        if ctrl == "stall" and c > 0.04:
            raise ThresholdUnreachableError(f"no progress at score 0.0123 below threshold={c}")
        rows = [{"threshold": x, "estimate": 1e-3, "low": 5e-4, "high": 2e-3, "cov": 0.3}
                for x in lower]
        return RareResult("subset", c, Estimate(0.0, 0.0, 3e-9), float("inf"), 7, 100,
                          np.array([0.01, 0.02, c]), np.array([0.1, 0.1, 0.0]), lower=rows)

    monkeypatch.setattr(rare_eval, "rare_exceedance", fake)
    tab = rare_eval.rare_table(ENV, {"a": "a"}, [0.1, 0.03, 0.05], max_levels=7)
    assert runs == [(0.1, [0.03, 0.05])]  # one run, at the highest threshold
    assert tab["a"]["0.1"]["status"] == "upper bound" and tab["a"]["0.1"]["level"] == 0.02
    assert tab["a"]["0.03"]["from_run"] == 0.1 and tab["a"]["0.05"]["status"] == "estimate"
    assert rare_eval.fmt(tab["a"]["0.05"]) == "0.001 [0.0005, 0.002] CoV 0.30"
    # the highest cannot be reached: reported, then the next one is run
    runs.clear()
    tab = rare_eval.rare_table(ENV, {"s": "stall"}, [0.1, 0.03])
    assert runs == [(0.1, [0.03]), (0.03, [])]
    assert tab["s"]["0.1"]["status"] == "not reached" and tab["s"]["0.1"]["level"] == 0.0123
    with pytest.raises(ValueError, match=r"thresholds\[0\]"):
        rare_eval.rare_table(ENV, {"a": "a"}, [0.0])


def test_rare_table_bounds_higher_thresholds_by_monotonicity(monkeypatch) -> None:
    """Methods without lower levels (ams, mc): each threshold its own run."""
    from analysis.rare import RareResult
    from offshore_gym.stats import Estimate

    runs = []

    def fake(env, ctrl, c, lower=(), **kw):
        runs.append(c)
        p = {0.03: 1e-3, 0.05: 1e-8}[c]
        return RareResult("ams", c, Estimate(p, p / 3, p * 3), 0.5, 3, 100)

    monkeypatch.setattr(rare_eval, "rare_exceedance", fake)
    tab = rare_eval.rare_table(ENV, {"a": "a"}, [0.1, 0.03, 0.05], method="ams",
                               max_levels=7)
    # 0.05's upper end 3e-8 is below the budget's resolution 1e-6: 0.1 is bounded by it
    assert runs == [0.03, 0.05]
    row = tab["a"]["0.1"]
    assert row["status"] == "upper bound" and row["high"] == pytest.approx(3e-8)
    assert "not run" in rare_eval.fmt(row) and tab["a"]["0.03"]["status"] == "estimate"


def test_an_unresolved_estimate_is_flagged() -> None:
    row = {"status": "estimate", "estimate": 1e-7, "low": 1e-8, "high": 1e-6, "cov": 0.7}
    assert rare_eval.fmt(row).endswith("(unresolved: CoV > 0.5)")


def test_the_batch_actor_returns_what_predict_returns() -> None:
    from agents.loading import load_policy

    path = suite.RARE_EXTRA_PPO["Calm"]["ppo_crane"]
    actor = rare_eval._batch_actor(str(path), trust_pickle=False)
    policy = load_policy(path)
    obs = np.random.default_rng(0).normal(0.0, 2.0, (64, 6))
    np.testing.assert_array_equal(actor(obs), policy.predict(obs, deterministic=True)[0])
    assert rare_eval._batch_actor(damping, trust_pickle=False) is None


def test_the_start_alone_bounds_the_probability_from_below() -> None:
    """P(max |alpha| > c) >= P(|alpha(0)| > c) = 2 Phi(-c / 0.01) on Calm's full window."""
    from scipy.special import ndtr

    floor = rare_eval.start_floor(ENV, [0.03, 0.05])
    assert floor == pytest.approx({"0.03": 2 * ndtr(-3.0), "0.05": 2 * ndtr(-5.0)})
    assert rare_eval.start_floor(ENV, [0.03], window_start=8.0) is None


@pytest.mark.slow
def test_split_start_is_the_exact_start_share_plus_the_simulated_rest() -> None:
    """P(max|alpha| > c) = 2 Phi(-c / 0.01) + P(max > c, |alpha(0)| <= c): against plain
    MC at p ~ 1.5e-2 with LQR+ff on the short episode, where the start decides most of it
    (measured: 0.0137 CoV 0.05 = 0.0124 + rest, MC 0.0148 CoV 0.13)."""
    from agents.lqr import LQRController
    from agents.suite_episodes import make_vector_env

    venv = make_vector_env(ENV, 1, SHORT)
    try:
        ctrl = LQRController.from_env(venv, feedforward=True)
    finally:
        venv.close()
    c = 0.025
    floor = rare_eval.start_floor(ENV, [c], env_kwargs=SHORT)[f"{c:g}"]
    split = rare_exceedance(ENV, ctrl, c, n=200, seed=5, env_kwargs=SHORT, split_start=True)
    mc = rare_exceedance(ENV, ctrl, c, method="mc", n=4000, seed=6, env_kwargs=SHORT)
    p, p_mc = split.estimate.estimate, mc.estimate.estimate
    assert split.method == "subset+start" and split.start_floor == pytest.approx(floor)
    assert split.estimate.low >= floor and p == pytest.approx(floor + split.remainder.estimate)
    sd = math.hypot(p * split.cov, p_mc * mc.cov)
    assert abs(p - p_mc) < 3.0 * sd, (p, p_mc, sd)
    with pytest.raises(ValueError, match="split_start needs method='subset'"):
        rare_exceedance(ENV, ctrl, c, method="ams", env_kwargs=SHORT, split_start=True)
    with pytest.raises(ValueError, match="window_start=0"):
        rare_exceedance(ENV, ctrl, c, window_start=8.0, env_kwargs=SHORT, split_start=True)


def test_a_split_result_with_no_rest_above_its_floor_is_an_upper_bound() -> None:
    from analysis.rare import RareResult
    from offshore_gym.stats import Estimate

    rest = RareResult("subset", 0.1, Estimate(0.0, 0.0, 4e-9), math.inf, 7, 10,
                      np.array([0.02, 0.06, 0.1]), np.array([0.1, 0.1, 0.0]))
    tiny = rare_eval.describe(rare_eval._plus_floor(rest, 1.5e-23), max_levels=7)
    assert tiny["status"] == "upper bound" and tiny["high"] == pytest.approx(4e-9)
    assert rare_eval.fmt(tiny) == "< 4e-09 (levels reached 0.06)"
    big = rare_eval.describe(rare_eval._plus_floor(rest, 5.7e-7), max_levels=7)
    assert big["status"] == "estimate" and big["low"] == 5.7e-7 and big["cov"] < 0.01


def test_repeats_give_the_mean_of_independent_subset_runs() -> None:
    # repeats=R: R independent subset runs with the controller in the loop, their mean and
    # between-run CoV (analysis.rare.repeated_subset), agreeing with the one-run estimator
    # within the combined intervals; R > 1 is refused where it does not apply
    rep = rare_exceedance(ENV, damping, THRESHOLD, method="subset", n=100, seed=4,
                          env_kwargs=SHORT, repeats=3)
    runs = np.asarray(rep.batch_estimates)
    assert runs.shape == (3,) and rep.estimate.estimate == pytest.approx(runs.mean())
    assert rep.cov == pytest.approx(runs.std(ddof=1) / (math.sqrt(3) * runs.mean()))
    assert 3e-3 < rep.estimate.estimate < 3e-2      # P ~ 1e-2 on this case (pilot above)
    with pytest.raises(ValueError, match="repeats"):
        rare_exceedance(ENV, damping, THRESHOLD, method="ams", repeats=2, env_kwargs=SHORT)
