"""Subset simulation (Au & Beck 2001) over the discretized standard-normal noise.

P(F) for F = {g(U) > b}, U ~ N(0, I_d), is written as a product of conditional
probabilities of nested events F_i = {g(U) > b_i}, b_1 < b_2 < ... < b_m = b:

.. math::

    P(F) = P(F_1) \\prod_{i=2}^{m} P(F_i \\mid F_{i-1}),

each level b_i the (1 - p0) sample quantile, so every conditional probability is about
p0.  Level 1 is plain Monte Carlo with N samples; the N p0 samples above b_i seed N p0
Markov chains of length 1/p0 that sample N(0, I) restricted to F_i.  The moves are
preconditioned Crank-Nicolson (Cotter, Roberts, Stuart & White 2013, Statist. Sci. 28,
424-446): v = rho u + sqrt(1 - rho^2) xi, which leaves N(0, I) invariant in any
dimension, so the acceptance test reduces to v in F_i.  The spread sqrt(1 - rho^2) is
adapted between levels towards an acceptance rate of 0.3 (fixed within a level).

Coefficient of variation (Au & Beck 2001, eqs. 19-29): for level i with chains of
length N_s = 1/p0 and indicator I_jk = 1{g(u_jk) > b_i},

.. math::

    \\delta_i^2 = \\frac{1 - p_i}{N p_i} (1 + \\gamma_i), \\quad
    \\gamma_i = 2 \\sum_{k=1}^{N_s - 1} \\left(1 - \\frac{k}{N_s}\\right)
                \\frac{R_i(k)}{R_i(0)},

with the correlation sequence R_i(k) = (1 / (N - k N_c)) sum_j sum_l I_jl I_j,l+k - p_i^2
estimated from the chains, and delta^2 ~ sum_i delta_i^2 (levels taken as uncorrelated,
as Au & Beck do; their section 4 shows the resulting underestimate is small).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence

import numpy as np

from offshore_gym.stats import wilson_interval
from offshore_gym.validators import check_int, check_real

from .result import RareResult, ThresholdUnreachableError, lognormal_interval

__all__ = ["subset_simulation", "chain_correlation_factor"]


def chain_correlation_factor(indicator: np.ndarray) -> float:
    """gamma of Au & Beck (2001) eq. 27 from the indicators (N_c chains, N_s samples)."""
    ind = np.asarray(indicator, dtype=np.float64)
    n_c, n_s = ind.shape
    p = ind.mean()
    r0 = p * (1.0 - p)
    if r0 <= 0.0:
        return 0.0
    gamma = 0.0
    for k in range(1, n_s):
        rk = float(np.sum(ind[:, : n_s - k] * ind[:, k:])) / (n_c * (n_s - k)) - p * p
        gamma += 2.0 * (1.0 - k / n_s) * rk / r0
    return max(gamma, 0.0)


def subset_simulation(problem, threshold: float, *, n_samples: int = 1000, p0: float = 0.1,
                      max_levels: int = 20, max_stall: int = 3, rho: float = 0.8,
                      seed: int | np.random.Generator | None = 0,
                      confidence: float = 0.95, lower: Sequence[float] = ()) -> RareResult:
    """P(score > threshold) by subset simulation.

    Parameters
    ----------
    problem : OscillatorProblem or SeaProblem
        Anything with ``dim`` and ``scores_given(u (N, dim)) -> (N,)``.
    threshold : float
        The event is score > threshold.
    n_samples : int
        Samples per level N; N p0 must be an integer >= 1 dividing N.
    p0 : float
        Target conditional probability per level, in (0, 0.5].
    max_levels : int
        Most levels (>= 1); the last one ends with the count above the threshold.
    max_stall : int
        Raise :class:`ThresholdUnreachableError` when the level has not risen for this
        many consecutive levels (a score bounded below the threshold).
    rho : float
        Initial pCN correlation in [0, 1).
    seed : int or Generator
        Seeds every draw (numpy Generator).
    lower : sequence of float
        Lower thresholds c < threshold estimated from the same run (Au & Beck 2001,
        section 6: the CCDF): c in (b_{i-1}, b_i] (or past the last intermediate level) is
        prod_{j<i} p_j times the fraction of level i's samples above c, with the CoV of
        eq. 19-29 for that indicator.  They are in ``result.lower``.

    Returns
    -------
    RareResult
        With the lognormal interval p exp(+-z sqrt(log(1 + delta^2))) and the Au-Beck CoV.
        A KeyboardInterrupt returns the levels finished, ``completed=False`` (the estimate
        is then that of the last finished intermediate level, P(score > levels[-1])).
    """
    threshold = check_real("threshold", threshold)
    n = check_int("n_samples", n_samples, minimum=2)
    p0 = check_real("p0", p0, low=0.0, high=0.5, low_open=True)
    max_levels = check_int("max_levels", max_levels, minimum=1)
    max_stall = check_int("max_stall", max_stall, minimum=1)
    rho = check_real("rho", rho, low=0.0, high=1.0, high_open=True)
    n_c = int(round(n * p0))
    if n_c < 1 or n % n_c:
        raise ValueError(f"n_samples * p0 must be a whole divisor of n_samples, got "
                         f"n_samples={n}, p0={p0}")
    n_s = n // n_c
    if problem.dim == 0:
        raise ThresholdUnreachableError(
            f"the problem has no random input (dim=0): threshold={threshold} is either "
            "always or never exceeded")
    lows = sorted(check_real(f"lower[{i}]", c, high=threshold, high_open=True)
                  for i, c in enumerate(lower))
    lower_rows: dict[float, dict[str, float]] = {}
    gen = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    steps_per_path = problem.n_control * problem.n_sub
    cost, levels, cond, deltas2 = 0, [], [], []
    u = gen.standard_normal((n, problem.dim))
    y = problem.scores_given(u)
    cost += n * steps_per_path
    indicator_chains = None  # chains of the previous level, (n_c, n_s, ...) for gamma
    stall, sigma, completed = 0, math.sqrt(1.0 - rho * rho), True
    try:
        for level in range(max_levels):
            order = np.argsort(y)[::-1]
            b_i = 0.5 * (y[order[n_c - 1]] + y[order[n_c]])
            final = b_i >= threshold or level == max_levels - 1
            if final:
                b_i = threshold
            below = levels[-1] if levels else -math.inf
            for c in lows:
                if below < c <= b_i and c not in lower_rows:
                    lower_rows[c] = _lower_row(c, y, indicator_chains, cond, deltas2, n,
                                               confidence)
            hit = y > b_i
            p_i = float(np.count_nonzero(hit)) / n
            gamma = 0.0
            if indicator_chains is not None:
                gamma = chain_correlation_factor(indicator_chains > b_i)
            if p_i > 0.0:
                deltas2.append((1.0 - p_i) / (n * p_i) * (1.0 + gamma))
            levels.append(b_i)
            cond.append(p_i)
            if final:
                break
            if p_i == 0.0:
                raise ThresholdUnreachableError(
                    f"the top {n_c} samples tie at the score {b_i:.6g} below "
                    f"threshold={threshold!r}: the score saturates and does not reach it")
            if levels[-1] <= (levels[-2] if len(levels) > 1 else -math.inf):
                stall += 1
                if stall >= max_stall:
                    raise ThresholdUnreachableError(
                        f"subset simulation made no progress for {stall} levels at score "
                        f"{b_i:.6g} below threshold={threshold!r}: the score does not reach it")
            else:
                stall = 0
            # seeds: the n_c samples above b_i; chains of n_s states each
            seeds = order[:n_c]
            cu, cy = u[seeds].copy(), y[seeds].copy()
            new_u = np.empty((n_c, n_s, problem.dim))
            new_y = np.empty((n_c, n_s))
            new_u[:, 0], new_y[:, 0] = cu, cy
            accepted = 0
            c = math.sqrt(max(1.0 - sigma * sigma, 0.0))
            for step in range(1, n_s):
                v = c * cu + sigma * gen.standard_normal(cu.shape)
                yv = problem.scores_given(v)
                cost += n_c * steps_per_path
                ok = yv > b_i
                accepted += int(np.count_nonzero(ok))
                cu[ok], cy[ok] = v[ok], yv[ok]
                new_u[:, step], new_y[:, step] = cu, cy
            rate = accepted / (n_c * (n_s - 1)) if n_s > 1 else 0.3
            sigma = float(np.clip(sigma * math.exp(rate - 0.3), 0.02, 1.0))
            u, y = new_u.reshape(n, problem.dim), new_y.reshape(n)
            indicator_chains = new_y
    except KeyboardInterrupt:
        completed = False
        warnings.warn(f"subset simulation interrupted after {len(levels)} levels",
                      RuntimeWarning, stacklevel=2)
    p = float(np.prod(cond)) if cond else 1.0
    cov = math.sqrt(sum(deltas2)) if p > 0.0 else math.inf
    zero_high = float(np.prod(cond[:-1])) * float(wilson_interval(0, n, confidence).high)
    interval = lognormal_interval(p, cov, confidence, upper_if_zero=zero_high)
    return RareResult("subset", threshold, interval, cov,
                      len(levels), cost, np.array(levels), np.array(cond), completed,
                      lower=[lower_rows[c] for c in lows if c in lower_rows])


def _lower_row(c: float, y: np.ndarray, chains: np.ndarray | None, cond: list[float],
               deltas2: list[float], n: int, confidence: float) -> dict[str, float]:
    """P(score > c) from a level's samples ``y`` (from F_{i-1}) and the levels before."""
    q = float(np.count_nonzero(y > c)) / n
    gamma = chain_correlation_factor(chains > c) if chains is not None else 0.0
    p = float(np.prod(cond)) * q if cond else q
    if p > 0.0:
        cov = math.sqrt(sum(deltas2) + (1.0 - q) / (n * q) * (1.0 + gamma))
    else:
        cov = math.inf
    zero_high = (float(np.prod(cond)) if cond else 1.0) * float(
        wilson_interval(0, n, confidence).high)
    est = lognormal_interval(p, cov, confidence, upper_if_zero=zero_high)
    return {"threshold": c, **est.to_dict(), "cov": cov}


def repeated_subset(problem, threshold: float, *, repeats: int = 10, n_samples: int = 1000,
                    p0: float = 0.1, seed: int | None = 0, confidence: float = 0.95,
                    **options) -> RareResult:
    """Subset simulation as ``repeats`` independent runs; the estimate is their mean and
    its CoV the between-run one.

    The Au-Beck CoV of one run assumes the chains' correlation is captured by the
    indicator autocorrelation of its own chains.  With the controller in the loop on the
    crane it is not: P(max |alpha| > 0.05 rad) for LQR at sigma = 0.03 (the README's
    example) read 6.0e-9 ... 3.1e-7 over seeds 1-6, each run claiming CoV 0.45-0.5.  The
    between-run CoV (the same construction as :func:`~analysis.rare.ams.multilevel_splitting`'s
    batches) is valid whatever the chains do; with R runs the CoV estimate itself has a
    chi-square spread of about 1/sqrt(2(R-1)).

    Parameters
    ----------
    repeats : int
        Independent runs R >= 2, seeded by ``numpy.random.SeedSequence(seed).spawn(R)``
        (the result does not depend on anything else).
    n_samples, p0, confidence, **options
        Of each run (:func:`subset_simulation`), ``lower`` among them: every run reads the
        lower thresholds off its own levels, and ``result.lower`` holds their mean with the
        between-run CoV (one set of R runs for every threshold instead of R per threshold).

    Returns
    -------
    RareResult
        ``batch_estimates`` the R estimates; ``levels``/``conditional`` those of the first
        run; ``path_steps`` their sum.  A KeyboardInterrupt keeps the runs finished (at least
        two are needed for an interval; ``completed=False``).
    """
    repeats = check_int("repeats", repeats, minimum=2)
    if seed is not None:
        seed = check_int("seed", seed, minimum=0)
    children = np.random.SeedSequence(seed).spawn(repeats)
    runs: list[RareResult] = []
    completed = True
    try:
        for child in children:
            r = subset_simulation(problem, threshold, n_samples=n_samples, p0=p0,
                                  seed=np.random.default_rng(child), confidence=confidence,
                                  **options)
            if not r.completed:
                completed = False
                break
            runs.append(r)
    except KeyboardInterrupt:
        completed = False
    if not completed:
        warnings.warn(f"repeated subset simulation interrupted after {len(runs)} of "
                      f"{repeats} runs", RuntimeWarning, stacklevel=2)
    if not runs:
        raise KeyboardInterrupt
    p_r = np.array([r.estimate.estimate for r in runs])
    interval, cov = _between_runs(p_r, [float(r.estimate.high) for r in runs], confidence)
    # the lower thresholds (lower=...): each run's CCDF value, combined the same way
    lower = []
    for c in sorted({row["threshold"] for r in runs for row in r.lower}):
        rows = [row for r in runs for row in r.lower if row["threshold"] == c]
        if len(rows) < len(runs):  # a run that did not pass c (interrupted): leave c out
            continue
        est, cov_c = _between_runs(np.array([row["estimate"] for row in rows]),
                                   [row["high"] for row in rows], confidence)
        lower.append({"threshold": c, **est.to_dict(), "cov": cov_c})
    first = runs[0]
    return RareResult("subset", threshold, interval, cov, max(r.n_levels for r in runs),
                      sum(r.path_steps for r in runs), first.levels, first.conditional,
                      completed, batch_estimates=p_r, lower=lower)


def _between_runs(p_r: np.ndarray, highs: Sequence[float], confidence: float):
    """Mean of independent run estimates ``p_r``, its between-run CoV and interval; with
    every run at 0, the resolution bound min(run upper ends) / R."""
    p = float(p_r.mean())
    cov = (float(np.std(p_r, ddof=1)) / (math.sqrt(p_r.size) * p)
           if p > 0.0 and p_r.size > 1 else math.inf)
    zero_high = min(highs) / p_r.size
    return lognormal_interval(p, cov, confidence, upper_if_zero=zero_high), cov
