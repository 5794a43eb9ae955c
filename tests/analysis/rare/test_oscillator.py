"""The Au & Beck (2001) oscillator: exact reference, subset simulation and splitting."""

from __future__ import annotations

import math

import numpy as np
import pytest

from analysis.rare import (
    OscillatorProblem,
    monte_carlo,
    multilevel_splitting,
    subset_simulation,
)
from analysis.rare.reference import (
    _responses,
    impulse_response,
    isee_probability,
    poisson_probability,
    vanmarcke_probability,
)
from analysis.rare.subset import chain_correlation_factor

PROB = OscillatorProblem()


def _log_band(res, p_ref: float, cov_ref: float, z: float = 3.0) -> bool:
    """|log(p / p_ref)| within z combined lognormal standard deviations."""
    s = math.sqrt(math.log1p(res.cov**2) + math.log1p(cov_ref**2))
    return abs(math.log(res.estimate.estimate / p_ref)) <= z * s


def test_linear_map_is_the_kernel():
    u = np.random.default_rng(1).standard_normal((4, PROB.dim))
    x = _responses(impulse_response(PROB), u)
    np.testing.assert_allclose(np.abs(x).max(axis=1), PROB.scores_given(u), rtol=1e-12)


def test_impulse_response_variance_is_the_stationary_closed_form():
    # Var x_k = sum_n h_n^2 -> pi S / (2 zeta omega^3) (discretization error O((omega dt)^2))
    h = impulse_response(PROB)
    assert math.sqrt(np.sum(h * h)) == pytest.approx(PROB.stationary_std, rel=5e-3)


def test_isee_agrees_with_plain_monte_carlo():
    b = 1.6
    p_ref, cov_ref = isee_probability(PROB, b, n_samples=1000, seed=3)
    mc = monte_carlo(PROB, b, n_paths=20_000, seed=4)
    sd = math.sqrt(p_ref * (1 - p_ref) / 20_000 + (p_ref * cov_ref) ** 2)
    assert abs(mc.estimate.estimate - p_ref) <= 4 * sd
    # bracketed by the classical approximations: Poisson over-counts the clumped crossings
    assert p_ref < vanmarcke_probability(PROB, b) < poisson_probability(PROB, b)


@pytest.mark.parametrize("b", [1.6, 2.0, 2.4])
def test_subset_simulation_matches_the_reference(b):
    p_ref, cov_ref = isee_probability(PROB, b, n_samples=1000, seed=5)
    res = subset_simulation(PROB, b, n_samples=1000, seed=int(10 * b))
    assert res.completed and res.n_levels >= 1
    assert np.all(np.diff(res.levels) > 0) and res.levels[-1] == b
    assert _log_band(res, p_ref, cov_ref)
    assert res.estimate.low < res.estimate.estimate < res.estimate.high


def test_splitting_matches_the_reference():
    b = 2.0
    p_ref, cov_ref = isee_probability(PROB, b, n_samples=1000, seed=6)
    res = multilevel_splitting(PROB, b, n_particles=10, k=1, batches=10, seed=7)
    assert res.completed
    assert _log_band(res, p_ref, cov_ref)
    # the estimate is the mean of the batches, the CoV their standard error over the mean
    p_r = res.batch_estimates
    assert p_r.size == 10 and res.estimate.estimate == pytest.approx(p_r.mean())
    assert res.cov == pytest.approx(p_r.std(ddof=1) / (math.sqrt(10) * p_r.mean()))
    # the levels' estimates decrease, and prod(conditional) is P(score > levels[-1])
    assert np.all(np.diff(res.levels) >= 0) and np.all(res.conditional <= 1.0)
    assert np.prod(res.conditional) >= res.estimate.estimate


def test_one_run_estimates_its_lower_levels():
    """Stopping at a lower level L is the same algorithm (Brehier et al. Thm 4.1): the
    run's P(score > L) agrees with the reference at L."""
    res = multilevel_splitting(PROB, 2.0, n_particles=10, k=1, batches=10, seed=9)
    j = int(np.argmin(np.abs(res.levels - 1.6)))
    p_level = float(np.prod(res.conditional[: j + 1]))  # P(score > levels[j])
    p_ref, _ = isee_probability(PROB, float(res.levels[j]), n_samples=1000, seed=10)
    assert p_level >= res.estimate.estimate
    assert p_ref / 3 < p_level < 3 * p_ref, (res.levels[j], p_level, p_ref)


def test_ams_cov_ratio_interval_is_the_chi_square_one():
    from analysis.rare.ams import cov_ratio_interval

    lo, hi = cov_ratio_interval(10)
    assert lo == pytest.approx(0.548, abs=1e-3) and hi == pytest.approx(1.454, abs=1e-3)
    with pytest.raises(ValueError, match="batches"):
        cov_ratio_interval(1)


def test_chain_correlation_factor_closed_forms():
    # chains that never move: R(k) = R(0), gamma = 2 sum_k (1 - k/Ns) = Ns - 1
    ind = np.repeat(np.array([[1], [0], [0], [1], [0]]), 10, axis=1)
    assert chain_correlation_factor(ind) == pytest.approx(9.0)
    # independent indicators: gamma ~ 0 within its sampling error
    iid = np.random.default_rng(0).random((2000, 10)) < 0.1
    assert abs(chain_correlation_factor(iid)) < 0.1


@pytest.mark.slow
def test_subset_is_unbiased_and_its_cov_estimate_is_calibrated():
    """12 seeded repetitions at p ~ 1.2e-4 (the 50-repetition table: bench_rare.py)."""
    b, reps = 2.0, 12
    p_ref, _ = isee_probability(PROB, b, n_samples=2000, seed=8)
    runs = [subset_simulation(PROB, b, n_samples=500, seed=100 + i) for i in range(reps)]
    est = np.array([r.estimate.estimate for r in runs])
    cov_hat = float(np.mean([r.cov for r in runs]))
    cov_emp = float(est.std(ddof=1) / est.mean())
    assert abs(est.mean() - p_ref) <= 3 * est.std(ddof=1) / math.sqrt(reps)
    # the sample CoV of 12 runs has a relative error of about 1 / sqrt(2 * 11) = 21 %
    assert cov_emp == pytest.approx(cov_hat, rel=0.6)


@pytest.mark.slow
def test_ams_is_unbiased_and_its_batch_cov_is_calibrated():
    """24 seeded repetitions, 10 batches of 20 particles each (the 50-repetition table at
    p ~ 1e-4: bench_rare.py).  The idealized one-run formula this replaces was 0.54 of the
    empirical CoV there; the sample CoV of 24 runs has a relative error of about
    1 / sqrt(2 * 23) = 15 %, so the band is 2 of those."""
    prob = OscillatorProblem(horizon=10.0)
    b, reps = 1.2, 24
    p_ref, _ = isee_probability(prob, b, n_samples=2000, seed=8)
    runs = [multilevel_splitting(prob, b, n_particles=20, k=2, batches=10, seed=500 + i)
            for i in range(reps)]
    est = np.array([r.estimate.estimate for r in runs])
    cov_hat = float(np.mean([r.cov for r in runs]))
    cov_emp = float(est.std(ddof=1) / est.mean())
    assert abs(est.mean() - p_ref) <= 3 * est.std(ddof=1) / math.sqrt(reps)
    assert 0.7 <= cov_hat / cov_emp <= 1.3, (cov_hat, cov_emp)


def test_repeated_subset_is_the_mean_of_its_independent_runs():
    # R runs seeded by SeedSequence(seed).spawn(R): the estimate is exactly their mean, the
    # CoV the between-run one, the cost their sum; it agrees with the exact reference
    from analysis.rare import repeated_subset

    prob = OscillatorProblem(horizon=10.0)
    b, reps = 1.2, 5
    res = repeated_subset(prob, b, repeats=reps, n_samples=200, seed=7)
    runs = [subset_simulation(prob, b, n_samples=200, seed=np.random.default_rng(child))
            for child in np.random.SeedSequence(7).spawn(reps)]
    p_r = np.array([r.estimate.estimate for r in runs])
    np.testing.assert_array_equal(res.batch_estimates, p_r)
    assert res.estimate.estimate == p_r.mean()
    assert res.cov == pytest.approx(p_r.std(ddof=1) / (math.sqrt(reps) * p_r.mean()),
                                    rel=1e-12)
    assert res.path_steps == sum(r.path_steps for r in runs)
    assert res.estimate.low < res.estimate.estimate < res.estimate.high
    p_ref, cov_ref = isee_probability(prob, b, n_samples=2000, seed=8)
    assert _log_band(res, p_ref, cov_ref)
    with pytest.raises(ValueError, match="repeats"):
        repeated_subset(prob, b, repeats=1, n_samples=200, seed=7)


def test_repeated_subset_reads_lower_thresholds_off_every_run():
    # lower=...: each run's CCDF value at the lower thresholds, combined as the top one
    # (mean, between-run CoV); the runs are the same as without lower (it only reads them),
    # and each lower estimate agrees with the exact reference at its own threshold
    from analysis.rare import repeated_subset

    prob = OscillatorProblem(horizon=10.0)
    b, lows, reps = 1.2, (0.8, 1.0), 5
    res = repeated_subset(prob, b, repeats=reps, n_samples=200, seed=7, lower=lows)
    plain = repeated_subset(prob, b, repeats=reps, n_samples=200, seed=7)
    np.testing.assert_array_equal(res.batch_estimates, plain.batch_estimates)
    runs = [subset_simulation(prob, b, n_samples=200, seed=np.random.default_rng(child),
                              lower=lows)
            for child in np.random.SeedSequence(7).spawn(reps)]
    assert [row["threshold"] for row in res.lower] == list(lows)
    for i, row in enumerate(res.lower):
        q = np.array([r.lower[i]["estimate"] for r in runs])
        assert row["estimate"] == q.mean()
        assert row["cov"] == pytest.approx(q.std(ddof=1) / (math.sqrt(reps) * q.mean()),
                                           rel=1e-12)
        p_ref, cov_ref = isee_probability(prob, lows[i], n_samples=2000, seed=8)
        # within 3 combined standard errors on the log scale
        assert abs(math.log(row["estimate"] / p_ref)) <= 3 * math.hypot(row["cov"], cov_ref)
    assert res.lower[0]["estimate"] > res.lower[1]["estimate"] > res.estimate.estimate
