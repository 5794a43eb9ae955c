"""Adaptive multilevel splitting on batched path clones, R independent batches.

Generalized AMS (Cerou & Guyader 2007, Stoch. Anal. Appl. 25, 417-443; the unbiased
form for any k of Brehier, Gazeau, Goudenege, Lelievre & Rousset 2016, Ann. Appl.
Probab. 26, 3559-3601).  A batch is n particles, full paths over the horizon with their
running max score M_i.  Iteration j: the level Z_j is the k-th smallest M_i; every
particle with M_i <= Z_j is killed (K_j >= k of them: ties are all killed), each replaced
by a clone of a survivor chosen uniformly, which copies the survivor's path up to the
first control step its score exceeded Z_j and continues from there on a fresh noise
stream (a new path index of the same key: independent after branching) with the
parent's JONSWAP phases.  Stop at the first Z_j >= threshold; then

.. math::

    \\hat p_r = \\prod_j \\left(1 - \\frac{K_j}{n}\\right) \\cdot
                \\frac{1}{n} \\#\\{i : M_i > b\\},

unbiased for every n, k (Brehier et al., Theorem 4.1).  The same theorem with the stop
at a lower level L gives P(score > L) from the population at the first Z_j >= L, so one
run also estimates every lower level (:meth:`_Batch.estimate_above`).

CoV.  The idealized formula delta^2 = sum_j K_j / (n (n - K_j)) holds only when the
score is the committor; for a running max it under-estimates (on the Au-Beck oscillator
at p ~ 1e-4, n = 100, k = 10: 0.31 against an empirical 0.57 over 50 runs, the previous
release).  Here R independent batches (disjoint noise streams, their own parent draws)
give R unbiased estimates p_r; the result is their mean and its CoV the between-batch
one, delta = s_R / (sqrt(R) p) with s_R the sample standard deviation: valid for any
score.  Its own uncertainty: for normal p_r, (R - 1) s_R^2 / sigma^2 ~ chi^2_{R-1}, so
s_R / sigma lies in [sqrt(chi2_{0.025, R-1} / (R-1)), sqrt(chi2_{0.975, R-1} / (R-1))]
= [0.55, 1.45] at R = 10 (:func:`cov_ratio_interval`); the skewed p_r of a rare event
widen that and bias s_R low, the less the larger the batches.  Measured on the Au-Beck
oscillator at b = 2 (p = 1.18e-4), 50 repetitions: 10 batches of n = 20, k = 2: mean
1.11e-4 (-1.4 SE), CoV estimate 0.32 against the empirical 0.34 (ratio 0.94, bootstrap
95 % [0.80, 1.14]); 10 batches of n = 10, k = 1: ratio 0.76; 5 of 20: 0.50.  (The
one-run genealogy estimator of Cerou, Delyon, Guyader & Rousset 2019, SIAM/ASA J.
Uncertain. Quantif. 7, 1-30, is the alternative not implemented here; ``root`` keeps
each particle's initial ancestor for it.)

Batching of the work: the clones of one iteration (over all batches) branch at different
control steps but share the sea's clock, so they are resimulated together step by step,
the active set growing as the loop passes each clone's branch step: one model call (and
one batched policy call) per control step over all active clones.
"""

from __future__ import annotations

import math
import warnings

import numpy as np

from offshore_gym.rng import key_from_seed, path_streams
from offshore_gym.stats import wilson_interval
from offshore_gym.validators import check_int, check_real

from .result import RareResult, ThresholdUnreachableError, lognormal_interval

__all__ = ["multilevel_splitting", "cov_ratio_interval", "batch_sizes"]

#: Batches of the callers that give a total budget (rare_eval, the CLI).
BATCHES = 10


def batch_sizes(n: int, k: int, batches: int = BATCHES) -> tuple[int, int, int]:
    """(particles per batch, killed per batch, batches) of a total n and k.

    R = min(batches, n // 20) batches (at least 2) of n // R particles, max(1, k // R)
    killed each: batches of >= 20 particles keep the batch estimates' skew small enough
    for the between-batch CoV (10 batches of 20 at p ~ 1e-4: 0.94 of the empirical CoV
    over 50 runs, 10 of 10: 0.76, 5 of 20: 0.50; benchmarks/bench_rare.py).  ValueError
    naming k when k >= n or when the per-batch k is not below the batch size.
    """
    n = check_int("n_particles", n, minimum=4)
    k = check_int("k", k, minimum=1)
    if k >= n:
        raise ValueError(f"k must be smaller than n_particles={n}, got k={k}")
    r = max(2, min(check_int("batches", batches, minimum=2), n // 20))
    n_b, k_b = n // r, max(1, k // r)
    if k_b >= n_b:
        raise ValueError(f"k={k} kills {k_b} of the {n_b} particles of each of {r} batches: "
                         f"k must be smaller than n_particles={n} / batches")
    return n_b, k_b, r


def cov_ratio_interval(batches: int, confidence: float = 0.95) -> tuple[float, float]:
    """The range of s_R / sigma (chi-square with R - 1 degrees of freedom, normal p_r)."""
    from scipy.stats import chi2

    r = check_int("batches", batches, minimum=2)
    a = (1.0 - confidence) / 2.0
    return (math.sqrt(chi2.ppf(a, r - 1) / (r - 1)),
            math.sqrt(chi2.ppf(1.0 - a, r - 1) / (r - 1)))


class _Particles:
    """Paths of a problem stored at every control step: states, running max, phases."""

    def __init__(self, problem, key: np.uint64, n: int) -> None:
        self.problem, self.key, self.n_next = problem, key, n
        kc = problem.n_control
        z = problem.initial_states(n)
        self.traj = np.empty((n, kc + 1, z.shape[1]))
        self.score = np.empty((n, kc + 1))
        self.traj[:, 0], self.score[:, 0] = z, problem.coordinate(z, 0)
        ph = problem.phases(key, 0, n)
        self.phases = ph if problem.jonswap else None
        self.root = np.arange(n)  # the initial ancestor of each particle (its Eve)
        self.cost = self.run(self.traj, self.score, np.zeros(n, dtype=np.int64),
                             path_streams(key, 0, n), self.phases)

    def run(self, traj, score, branch, streams, phases) -> int:
        """Continue row i of traj/score from its step ``branch[i]`` (non-decreasing in i)."""
        prob = self.problem
        no_phases = prob.phases(self.key, 0, 1)
        for k in range(int(branch[0]) if branch.size else prob.n_control, prob.n_control):
            m = int(np.searchsorted(branch, k, side="right"))  # the active rows: a prefix
            z = traj[:m, k].copy()  # a copy: the model advances it in place
            prob.advance(z, k, streams[:m], phases[:m] if phases is not None else no_phases)
            traj[:m, k + 1] = z
            np.maximum(score[:m, k], prob.coordinate(z, k + 1), out=score[:m, k + 1])
        return int(np.sum(prob.n_control - branch)) * prob.n_sub

    def clone(self, killed: np.ndarray, parents: np.ndarray, level) -> int:
        """Replace rows ``killed`` by clones of ``parents`` branched where they pass
        ``level`` (a scalar or one level per clone)."""
        level = np.broadcast_to(np.asarray(level, dtype=np.float64), killed.shape)
        branch = np.argmax(self.score[parents] > level[:, None], axis=1)
        order = np.argsort(branch, kind="stable")
        killed, parents, branch = killed[order], parents[order], branch[order]
        traj, score = self.traj[parents].copy(), self.score[parents].copy()
        phases = self.phases[parents].copy() if self.phases is not None else None
        streams = path_streams(self.key, self.n_next, killed.size)
        cost = self.run(traj, score, branch, streams, phases)
        # commit only a finished iteration (an interrupt leaves the population intact)
        self.traj[killed], self.score[killed] = traj, score
        self.root[killed] = self.root[parents]
        if phases is not None:
            self.phases[killed] = phases
        self.n_next += killed.size
        return cost


class _Batch:
    """One independent AMS run on rows ``rows`` of the particles: its levels and the
    populations' scores at each iteration (for :meth:`estimate_above`)."""

    def __init__(self, rows: np.ndarray) -> None:
        self.rows = rows
        self.levels: list[float] = []
        self.survived: list[float] = []  # 1 - K_j / n
        self.populations: list[np.ndarray] = []  # M before iteration j's killing
        self.done, self.extinct, self.stall, self.last = False, False, 0, -math.inf

    def estimate_above(self, level: float, final: np.ndarray) -> float:
        """P(score > level) of this batch: the population of its first iteration with
        Z_j >= level (else the current one ``final``), Brehier et al. Theorem 4.1."""
        prod = 1.0
        for z, s, m in zip(self.levels, self.survived, self.populations, strict=True):
            if z >= level:
                return prod * float(np.mean(m > level))
            prod *= s
        if self.extinct:
            return 0.0
        return prod * float(np.mean(final > level))


def multilevel_splitting(problem, threshold: float, *, n_particles: int = 20, k: int = 2,
                         batches: int = 10, max_iterations: int = 100_000,
                         max_stall: int = 50, seed: int | None = 0,
                         confidence: float = 0.95) -> RareResult:
    """P(score > threshold) by generalized adaptive multilevel splitting in R batches.

    Parameters
    ----------
    problem : OscillatorProblem or SeaProblem
        The paths and their score (see :mod:`analysis.rare.problems`).
    threshold : float
        The event is score > threshold.
    n_particles : int
        Particles per batch n >= 2 (``batches * n_particles`` paths in all).
    k : int
        Particles killed per iteration and batch (at least; ties too), 1 <= k < n.
    batches : int
        Independent batches R >= 2; the estimate is their mean, its CoV the
        between-batch one (module docstring).
    max_iterations : int
        Most iterations (>= 1); the result then has ``completed=False``.
    max_stall : int
        Raise :class:`ThresholdUnreachableError` when a batch's level has not risen for
        this many consecutive iterations, or at once when every particle ties at one
        score (a score that cannot reach the threshold, e.g. a deterministic sea).
    seed : int
        Key of every noise stream (:func:`offshore_gym.rng.key_from_seed`) and of the
        parent choice.
    confidence : float
        Of the lognormal interval p exp(+-z sqrt(log(1 + delta^2))).

    Returns
    -------
    RareResult
        ``levels`` are the iteration levels of the slowest batch, L_j = min over batches
        (running max), ``conditional`` the ratios of the estimates of P(score > L_j), so
        ``prod(conditional)`` is the estimate of P(score > levels[-1]); ``n_levels`` is the
        number of iterations; ``batch_estimates`` the R estimates p_r.  A KeyboardInterrupt
        (or ``max_iterations``) returns, with ``completed=False``, the estimate of
        P(score > levels[-1]) from the iterations finished, as subset simulation does.
    """
    threshold = check_real("threshold", threshold)
    n = check_int("n_particles", n_particles, minimum=2)
    k = check_int("k", k, minimum=1)
    if k >= n:
        raise ValueError(f"k must be smaller than n_particles={n}, got k={k}")
    n_b = check_int("batches", batches, minimum=2)
    max_iterations = check_int("max_iterations", max_iterations, minimum=1)
    max_stall = check_int("max_stall", max_stall, minimum=1)
    key = key_from_seed(seed)
    gen = np.random.default_rng(np.random.SeedSequence([int(key), 1]))
    parts = _Particles(problem, key, n * n_b)
    cost, completed = parts.cost, True
    runs = [_Batch(np.arange(b * n, (b + 1) * n)) for b in range(n_b)]
    try:
        for _ in range(max_iterations):
            killed_all, parents_all, level_all, pending = [], [], [], []
            for run in runs:
                if run.done:
                    continue
                m = parts.score[run.rows, -1]
                level = float(np.partition(m, k - 1)[k - 1])
                if level >= threshold:
                    run.done = True
                    continue
                killed = run.rows[m <= level]
                survivors = run.rows[m > level]
                if survivors.size == 0:
                    if not run.levels and np.ptp(parts.score[:, -1]) == 0.0:
                        raise ThresholdUnreachableError(
                            f"every path has the score {level:.6g} < threshold={threshold!r}: "
                            "the score does not depend on the noise and cannot reach the "
                            "threshold")
                    # extinction: all particles tie (descend from one path whose maximum
                    # lies before its branch points); the unbiased estimate is then 0
                    warnings.warn(f"splitting batch went extinct at level {level:.6g} after "
                                  f"{len(run.levels)} iterations: its estimate is 0",
                                  RuntimeWarning, stacklevel=2)
                    run.done = run.extinct = True
                    continue
                run.stall = run.stall + 1 if level <= run.last else 0
                if run.stall >= max_stall:
                    raise ThresholdUnreachableError(
                        f"the splitting level stayed at {level:.6g} for {run.stall} "
                        f"iterations, below threshold={threshold!r}: the score does not "
                        "reach it")
                run.last = level
                killed_all.append(killed)
                parents_all.append(survivors[gen.integers(0, survivors.size, killed.size)])
                level_all.append(np.full(killed.size, level))
                pending.append((run, level, 1.0 - killed.size / n, m.copy()))
            if not killed_all:
                break
            cost += parts.clone(np.concatenate(killed_all), np.concatenate(parents_all),
                                np.concatenate(level_all))
            # commit the iteration's levels only once its clones exist
            for run, level, survived, population in pending:
                run.levels.append(level)
                run.survived.append(survived)
                run.populations.append(population)
        else:
            completed = False
    except KeyboardInterrupt:
        completed = False
        done = max(len(r.levels) for r in runs)
        warnings.warn(f"splitting interrupted after {done} iterations", RuntimeWarning,
                      stacklevel=2)
    return _result(runs, parts, threshold, n, completed, cost, confidence)


def _result(runs: list[_Batch], parts: _Particles, threshold: float, n: int,
            completed: bool, cost: int, confidence: float) -> RareResult:
    """The batch mean, its between-batch CoV and the levels of the slowest batch."""
    final = parts.score[:, -1]
    depth = max(len(r.levels) for r in runs)
    # L_j: the smallest level over the batches at iteration j (a finished batch is past
    # the threshold), made non-decreasing
    levels: list[float] = []
    for j in range(depth):
        lj = min(r.levels[j] if j < len(r.levels) else math.inf for r in runs)
        if math.isfinite(lj) and lj < threshold:
            levels.append(max(lj, levels[-1]) if levels else lj)

    def above(level: float) -> np.ndarray:
        return np.array([r.estimate_above(level, final[r.rows]) for r in runs])

    cum = [float(np.mean(above(lv))) for lv in levels]
    cond = [c / p if p > 0.0 else 0.0 for c, p in zip(cum, [1.0, *cum[:-1]], strict=True)]
    target = threshold if completed or not levels else levels[-1]
    p_r = above(target)
    p = float(np.mean(p_r))
    n_b = len(runs)
    cov = float(np.std(p_r, ddof=1)) / (math.sqrt(n_b) * p) if p > 0.0 else math.inf
    passed = cum[-1] if cum else 1.0
    zero_high = passed * float(wilson_interval(0, n * n_b, confidence).high)
    interval = lognormal_interval(p, cov, confidence, upper_if_zero=zero_high)
    return RareResult("ams", threshold, interval, cov, depth, cost, np.array(levels),
                      np.array(cond), completed, batch_estimates=p_r)
