"""Small statistics helpers shared by the command line and the analysis package."""

from __future__ import annotations

import numpy as np
from scipy.special import ndtri

__all__ = ["wilson_interval"]


def wilson_interval(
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
    if isinstance(confidence, bool) or not isinstance(confidence, (int, float)) or not (
        0.0 < confidence < 1.0
    ):
        raise ValueError(f"confidence must be in (0, 1), got {confidence!r}")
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
    z = float(ndtri(0.5 * (1.0 + confidence)))
    p_hat = k_arr / n_arr
    z2n = z * z / n_arr
    centre = (p_hat + 0.5 * z2n) / (1.0 + z2n)
    half = z / (1.0 + z2n) * np.sqrt(p_hat * (1.0 - p_hat) / n_arr + 0.25 * z2n / n_arr)
    lower = np.clip(centre - half, 0.0, 1.0)
    upper = np.clip(centre + half, 0.0, 1.0)
    # exact endpoints where rounding would leave a few ulps off 0 or 1
    lower = np.where(k_arr == 0, 0.0, lower)
    upper = np.where(k_arr == n_arr, 1.0, upper)
    if scalar:
        return float(lower), float(upper)
    return lower, upper

