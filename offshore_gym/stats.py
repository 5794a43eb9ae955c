"""Confidence intervals for Monte Carlo estimates: proportions, rates, means, survival.

Every function returns an :class:`Estimate` (point estimate with a two-sided interval at
the given confidence level); its fields are floats, or arrays for vectorised inputs, and
``to_dict()`` gives ``{"estimate", "low", "high"}``.

* proportions k/n: :func:`wilson_interval` (score interval, Wilson 1927; the bounds of
  :func:`_wilson_bounds`) and
  :func:`clopper_pearson_interval` (exact, conservative; Clopper & Pearson 1934), both
  computed by SciPy's ``binomtest(k, n).proportion_ci`` (methods "wilson" and "exact");
* rates k/E of a Poisson count k over an exposure E: :func:`poisson_rate_interval`
  (Garwood 1936, the exact chi-square interval);
* means: :func:`mean_interval` (Student t or normal) from samples or from moments;
* right-censored times: :func:`kaplan_meier` (product-limit estimate with Greenwood's
  variance) and its restricted mean ``integral_0^tau S(t) dt`` with the variance of
  Klein & Moeschberger, *Survival Analysis* (2003), section 4.5.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
from scipy import stats as _st

from offshore_gym.validators import is_real

__all__ = [
    "Estimate",
    "wilson_interval",
    "clopper_pearson_interval",
    "poisson_rate_interval",
    "mean_interval",
    "KaplanMeier",
    "kaplan_meier",
]


@dataclass(frozen=True)
class Estimate:
    """A point estimate and its two-sided confidence interval [low, high]."""

    estimate: float | np.ndarray
    low: float | np.ndarray
    high: float | np.ndarray
    confidence: float = 0.95

    @property
    def bounds(self) -> tuple[float | np.ndarray, float | np.ndarray]:
        """(low, high)."""
        return self.low, self.high

    def to_dict(self) -> dict[str, object]:
        """``{"estimate", "low", "high"}`` as floats (or nested lists for arrays)."""
        return {k: _plain(getattr(self, k)) for k in ("estimate", "low", "high")}


def _plain(v: object) -> object:
    if isinstance(v, np.ndarray):
        return v.tolist()
    return float(v)


def _pack(est, lo, hi, confidence: float, scalar: bool) -> Estimate:
    if scalar:
        return Estimate(float(est), float(lo), float(hi), confidence)
    return Estimate(np.asarray(est, float), np.asarray(lo, float), np.asarray(hi, float),
                    confidence)


def _check_confidence(confidence: float) -> float:
    if not (is_real(confidence) and 0.0 < confidence < 1.0):
        raise ValueError(f"confidence must be in (0, 1), got {confidence!r}")
    return float(confidence)


def _counts(k, n) -> tuple[np.ndarray, np.ndarray, bool]:
    scalar = np.ndim(k) == 0 and np.ndim(n) == 0
    k_arr = np.asarray(k, dtype=float)
    n_arr = np.asarray(n, dtype=float)
    if not (np.all(np.isfinite(k_arr)) and np.all(np.isfinite(n_arr))):
        raise ValueError(f"k and n must be finite, got k={k!r}, n={n!r}")
    if np.any(n_arr <= 0):
        raise ValueError(f"n must be positive, got n={n!r}")
    if np.any(k_arr < 0) or np.any(k_arr > n_arr):
        raise ValueError(f"k must be in [0, n], got k={k!r}, n={n!r}")
    return k_arr, n_arr, scalar


def wilson_interval(k: int | np.ndarray, n: int | np.ndarray,
                    confidence: float = 0.95) -> Estimate:
    """Wilson score interval of a binomial proportion k/n, as an :class:`Estimate`.

    The bounds come from :func:`_wilson_bounds` (see there for the formula): it stays
    inside [0, 1] and keeps close to nominal coverage down to n p ~ 5, unlike the Wald
    interval.

    Parameters
    ----------
    k, n : int or array
        Successes and trials (integers, 0 <= k <= n, n >= 1), broadcast together.
    confidence : float
        Two-sided level in (0, 1).

    Raises
    ------
    ValueError
        For non-integer counts, n < 1, k outside [0, n] or a level outside (0, 1).
    """
    lo, hi = _wilson_bounds(k, n, confidence)
    scalar = np.ndim(k) == 0 and np.ndim(n) == 0
    est = np.asarray(k, dtype=float) / np.asarray(n, dtype=float)
    return _pack(est, lo, hi, float(confidence), scalar)


def clopper_pearson_interval(k: int | np.ndarray, n: int | np.ndarray,
                             confidence: float = 0.95) -> Estimate:
    """Exact (Clopper-Pearson) interval of a binomial proportion, from beta quantiles.

    low = B^-1(a/2; k, n - k + 1), high = B^-1(1 - a/2; k + 1, n - k), a = 1 - confidence;
    low = 0 for k = 0 and high = 1 for k = n.  Its coverage is at least the nominal level.
    Computed by SciPy (``scipy.stats.binomtest(k, n).proportion_ci(method="exact")``).
    """
    confidence = _check_confidence(confidence)
    k_arr, n_arr, scalar = _counts(k, n)
    if not (np.all(k_arr == np.round(k_arr)) and np.all(n_arr == np.round(n_arr))):
        raise ValueError(f"k and n must be integer counts, got k={k!r}, n={n!r}")
    k_arr, n_arr = np.broadcast_arrays(k_arr, n_arr)
    lo, hi = _scipy_proportion_ci(k_arr, n_arr, confidence, "exact")
    return _pack(k_arr / n_arr, lo, hi, confidence, scalar)


def poisson_rate_interval(count: int | np.ndarray, exposure: float | np.ndarray,
                          confidence: float = 0.95) -> Estimate:
    """Rate count/exposure of a Poisson count with Garwood's exact interval.

    low = chi2^-1(a/2; 2k) / (2E) (0 for k = 0), high = chi2^-1(1 - a/2; 2k + 2) / (2E).

    Parameters
    ----------
    count : int or array
        Number of events k >= 0.
    exposure : float or array
        Exposure E > 0 (e.g. path-periods spent in a state); the rate is per unit of E.
    """
    confidence = _check_confidence(confidence)
    scalar = np.ndim(count) == 0 and np.ndim(exposure) == 0
    k = np.asarray(count, dtype=float)
    e = np.asarray(exposure, dtype=float)
    if not (np.all(np.isfinite(k)) and np.all(k >= 0)):
        raise ValueError(f"count must be finite and non-negative, got {count!r}")
    if not (np.all(np.isfinite(e)) and np.all(e > 0)):
        raise ValueError(f"exposure must be finite and positive, got {exposure!r}")
    a = 1.0 - confidence
    with np.errstate(invalid="ignore"):
        lo = np.where(k == 0, 0.0, _st.chi2.ppf(a / 2, np.maximum(2 * k, 1e-300)) / (2 * e))
    hi = _st.chi2.ppf(1 - a / 2, 2 * k + 2) / (2 * e)
    return _pack(k / e, lo, hi, confidence, scalar)


def mean_interval(samples: np.ndarray | None = None, *, n: int | None = None,
                  mean: float | None = None, var: float | None = None,
                  confidence: float = 0.95, method: str = "t") -> Estimate:
    """Sample mean with a t (or normal) interval, from samples or from (n, mean, var).

    Parameters
    ----------
    samples : array, optional
        The observations (1-D, finite).  Otherwise give ``n``, ``mean`` and ``var`` (the
        unbiased sample variance).
    method : {"t", "normal"}
        Student t with n - 1 degrees of freedom, or the normal quantile.

    Raises
    ------
    ValueError
        For fewer than two observations, non-finite values, or an unknown method.
    """
    confidence = _check_confidence(confidence)
    if method not in ("t", "normal"):
        raise ValueError(f"method must be 't' or 'normal', got {method!r}")
    if samples is not None:
        x = np.asarray(samples, dtype=float).ravel()
        if not np.all(np.isfinite(x)):
            raise ValueError("samples must be finite")
        n, mean = x.size, float(np.mean(x)) if x.size else math.nan
        var = float(np.var(x, ddof=1)) if x.size > 1 else math.nan
    elif n is None or mean is None or var is None:
        raise ValueError("give samples, or all of n, mean and var")
    if n < 2:
        raise ValueError(f"need at least 2 observations for an interval, got n={n}")
    if not (math.isfinite(mean) and math.isfinite(var) and var >= 0):
        raise ValueError(f"mean and var must be finite, var >= 0; got mean={mean}, var={var}")
    q = 0.5 * (1.0 + confidence)
    z = _st.t.ppf(q, n - 1) if method == "t" else _st.norm.ppf(q)
    half = z * math.sqrt(var / n)
    return Estimate(float(mean), float(mean - half), float(mean + half), confidence)


@dataclass(frozen=True)
class KaplanMeier:
    """Product-limit survival estimate of right-censored times.

    Attributes
    ----------
    times : array
        Distinct event times t_i, ascending.
    at_risk, events : int arrays
        n_i (subjects with time >= t_i) and d_i (events at t_i).
    survival : array
        S(t_i) = prod_{t_j <= t_i} (1 - d_j / n_j), the value right after t_i.
    variance : array
        Greenwood: S(t_i)^2 sum_{t_j <= t_i} d_j / (n_j (n_j - d_j)).
    n, n_events, n_censored : int
    """

    times: np.ndarray
    at_risk: np.ndarray
    events: np.ndarray
    survival: np.ndarray
    variance: np.ndarray
    n: int
    n_events: int
    n_censored: int

    def survival_at(self, t: float) -> float:
        """S(t), right-continuous step function (1 before the first event)."""
        j = np.searchsorted(self.times, t, side="right")
        return 1.0 if j == 0 else float(self.survival[j - 1])

    def restricted_mean(self, tau: float, confidence: float = 0.95) -> Estimate:
        """Restricted mean E[min(T, tau)] = integral_0^tau S(t) dt with a normal interval.

        Variance (Klein & Moeschberger 2003, eq. 4.5.2):
        sum_{t_i <= tau} A_i^2 d_i / (n_i (n_i - d_i)), A_i = integral_{t_i}^tau S(u) du.
        """
        confidence = _check_confidence(confidence)
        if not (math.isfinite(tau) and tau > 0):
            raise ValueError(f"tau must be positive and finite, got {tau!r}")
        keep = self.times <= tau
        t = self.times[keep]
        s = self.survival[keep]
        grid = np.concatenate([[0.0], t, [tau]])
        level = np.concatenate([[1.0], s])  # S on [grid[j], grid[j+1])
        pieces = level * np.diff(grid)
        rmst = float(np.sum(pieces))
        # A_i = integral from t_i to tau = sum of the pieces after t_i
        tail = np.cumsum(pieces[::-1])[::-1][1:]
        n_i = self.at_risk[keep].astype(float)
        d_i = self.events[keep].astype(float)
        ok = n_i > d_i
        var = float(np.sum(tail[ok] ** 2 * d_i[ok] / (n_i[ok] * (n_i[ok] - d_i[ok]))))
        half = _st.norm.ppf(0.5 * (1.0 + confidence)) * math.sqrt(var)
        return Estimate(rmst, max(rmst - half, 0.0), min(rmst + half, float(tau)), confidence)


def kaplan_meier(times: np.ndarray, observed: np.ndarray) -> KaplanMeier:
    """Kaplan-Meier estimate from times and event flags (False = right-censored there).

    At tied times events come before censorings (a subject censored at t was at risk at t).

    Raises
    ------
    ValueError
        For mismatched shapes, no subjects, or negative or non-finite times.
    """
    t = np.asarray(times, dtype=float).ravel()
    e = np.asarray(observed, dtype=bool).ravel()
    if t.shape != e.shape:
        raise ValueError(f"times and observed must have the same size, got {t.size} and {e.size}")
    if t.size == 0:
        raise ValueError("kaplan_meier needs at least one subject")
    if not np.all(np.isfinite(t)) or np.any(t < 0):
        raise ValueError("times must be finite and non-negative")
    ev_times, d = np.unique(t[e], return_counts=True)
    sorted_t = np.sort(t)
    at_risk = t.size - np.searchsorted(sorted_t, ev_times, side="left")
    frac = 1.0 - d / at_risk
    surv = np.cumprod(frac)
    with np.errstate(divide="ignore", invalid="ignore"):
        g = np.where(at_risk > d, d / (at_risk * (at_risk - d)), 0.0)
    var = surv**2 * np.cumsum(g)
    return KaplanMeier(ev_times, at_risk.astype(np.int64), d.astype(np.int64), surv, var,
                       int(t.size), int(e.sum()), int((~e).sum()))


def _wilson_bounds(
    k: int | np.ndarray, n: int | np.ndarray, confidence: float = 0.95
) -> tuple[float | np.ndarray, float | np.ndarray]:
    """Wilson score interval of a binomial proportion.

    With p^ = k/n and z the standard-normal quantile of (1 + confidence)/2, the bounds are
    the two roots p of (p^ - p)^2 = z^2 p (1 - p) / n (E. B. Wilson, "Probable inference,
    the law of succession, and statistical inference", JASA 22, 209-212, 1927):

    .. math::

        \\frac{\\hat p + \\frac{z^2}{2n}}{1 + \\frac{z^2}{n}} \\pm
        \\frac{z}{1 + \\frac{z^2}{n}}\\sqrt{\\frac{\\hat p(1-\\hat p)}{n} + \\frac{z^2}{4n^2}}

    Unlike the Wald interval p^ +- z sqrt(p^(1-p^)/n) it keeps its coverage near the nominal
    level for small counts and never leaves [0, 1]; for k = 0 it is [0, z^2 / (n + z^2)].
    Computed by SciPy (``scipy.stats.binomtest(k, n).proportion_ci(method="wilson")``).

    Parameters
    ----------
    k : int or array of int
        Successes, 0 <= k <= n.
    n : int or array of int
        Trials, n >= 1 (broadcast against ``k``).
    confidence : float
        Two-sided confidence level in (0, 1).

    Returns
    -------
    (lower, upper) : floats, or arrays of the broadcast shape of ``k`` and ``n``.

    Raises
    ------
    ValueError
        For a count that is not an integer in [0, n], n < 1, or confidence outside (0, 1).
    """
    _check_confidence(confidence)
    scalar = np.ndim(k) == 0 and np.ndim(n) == 0
    k_arr, n_arr = np.asarray(k), np.asarray(n)
    for name, value, arr in (("k", k, k_arr), ("n", n, n_arr)):
        integral = np.issubdtype(arr.dtype, np.integer) or (
            np.issubdtype(arr.dtype, np.floating) and np.all(arr == np.round(arr))
        )
        if arr.dtype == bool or not integral:
            raise ValueError(f"{name} must be an integer count, got {value!r}")
    k_arr, n_arr = np.broadcast_arrays(k_arr.astype(float), n_arr.astype(float))
    if np.any(n_arr < 1):
        raise ValueError(f"n must be a positive integer, got {n!r}")
    if np.any((k_arr < 0) | (k_arr > n_arr)):
        raise ValueError(f"k must be in [0, n], got k={k!r}, n={n!r}")
    lower, upper = _scipy_proportion_ci(k_arr, n_arr, confidence, "wilson")
    if scalar:
        return float(lower), float(upper)
    return lower, upper


@functools.lru_cache(maxsize=65536)
def _proportion_ci_cached(k: int, n: int, confidence: float,
                          method: str) -> tuple[float, float]:
    """One SciPy interval, memoized: a report asks for the same (k, n) many times and
    each ``binomtest(...).proportion_ci`` call costs ~1.7 ms (measured on these machines)."""
    ci = _st.binomtest(k, n).proportion_ci(confidence_level=confidence, method=method)
    return float(ci.low), float(ci.high)


def _scipy_proportion_ci(k: np.ndarray, n: np.ndarray, confidence: float,
                         method: str) -> tuple[np.ndarray, np.ndarray]:
    """SciPy's ``binomtest(k, n).proportion_ci(confidence, method)`` over broadcast arrays
    of valid integer counts (one SciPy call per distinct (k, n) pair), with the exact
    endpoints 0 at k = 0 and 1 at k = n."""
    pairs, inverse = np.unique(np.stack([k.ravel(), n.ravel()], axis=1), axis=0,
                               return_inverse=True)
    lo = np.empty(len(pairs))
    hi = np.empty(len(pairs))
    for i, (ki, ni) in enumerate(pairs):
        lo[i], hi[i] = _proportion_ci_cached(int(ki), int(ni), float(confidence), method)
    inverse = np.asarray(inverse).ravel()
    lower = np.clip(lo[inverse].reshape(k.shape), 0.0, 1.0)
    upper = np.clip(hi[inverse].reshape(k.shape), 0.0, 1.0)
    lower = np.where(k == 0, 0.0, lower)
    upper = np.where(k == n, 1.0, upper)
    return lower, upper
