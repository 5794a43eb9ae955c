"""What every rare-event estimator returns."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from offshore_gym.stats import Estimate

__all__ = ["RareResult", "ThresholdUnreachableError", "lognormal_interval"]


class ThresholdUnreachableError(ValueError):
    """The levels stopped rising below the threshold: the score cannot reach it."""


@dataclass
class RareResult:
    """A rare-event probability estimate and what it cost.

    Attributes
    ----------
    method : str
        ``"subset"``, ``"ams"`` or ``"mc"``.
    threshold : float
        The event is score > threshold.
    estimate : Estimate
        Point estimate and its 95 % interval.
    cov : float
        The estimator's own coefficient-of-variation estimate.
    n_levels : int
        Intermediate levels (subset), iterations (AMS) or 1 (MC).
    path_steps : int
        Integrator steps spent over all paths (the cost).
    levels : array
        The intermediate levels, increasing.
    conditional : array
        The conditional probability of each level given the previous.
    completed : bool
        False when interrupted (KeyboardInterrupt): the fields cover the levels finished
        and ``estimate`` is then that of P(score > levels[-1]) (MC: of the paths run).
    batch_estimates : array
        AMS: the estimates of its independent batches (their mean is ``estimate``, their
        spread gives ``cov``); empty for the other methods.
    lower : list of dict
        Subset simulation: P(score > c) of the lower thresholds asked for, from the same
        run, as ``{"threshold", "estimate", "low", "high", "cov"}``.
    start_floor, remainder : float and Estimate, optional
        ``agents.rare_eval`` with ``split_start``: the exact part P(|c(z(0))| > b) the
        start decides and the estimated rest (``estimate`` is their sum).
    """

    method: str
    threshold: float
    estimate: Estimate
    cov: float
    n_levels: int
    path_steps: int
    levels: np.ndarray = field(default_factory=lambda: np.zeros(0))
    conditional: np.ndarray = field(default_factory=lambda: np.zeros(0))
    completed: bool = True
    batch_estimates: np.ndarray = field(default_factory=lambda: np.zeros(0))
    lower: list[dict[str, float]] = field(default_factory=list)
    start_floor: float | None = None
    remainder: Estimate | None = None

    def to_dict(self) -> dict[str, object]:
        """Plain types for JSON: the estimate as ``{"estimate", "low", "high"}``."""
        return {
            "method": self.method,
            "threshold": self.threshold,
            "probability": self.estimate.to_dict(),
            "cov": self.cov,
            "n_levels": self.n_levels,
            "path_steps": self.path_steps,
            "levels": np.asarray(self.levels).tolist(),
            "conditional": np.asarray(self.conditional).tolist(),
            "completed": self.completed,
            "batch_estimates": np.asarray(self.batch_estimates).tolist(),
            "lower": list(self.lower),
            "start_floor": self.start_floor,
            "remainder": None if self.remainder is None else self.remainder.to_dict(),
        }


def lognormal_interval(p: float, cov: float, confidence: float = 0.95, *,
                       upper_if_zero: float = 1.0) -> Estimate:
    """p exp(-+ z s) with s^2 = log(1 + cov^2): a positive interval for a product estimator.

    For p = 0 the interval is [0, upper_if_zero] (the caller's bound: the product of the
    levels passed times the Wilson upper bound of a zero count).
    """
    from scipy.special import ndtri

    if p <= 0.0:
        return Estimate(0.0, 0.0, upper_if_zero, confidence)
    if not math.isfinite(cov):
        return Estimate(p, 0.0, 1.0, confidence)
    s = math.sqrt(math.log1p(cov * cov))
    zq = float(ndtri(0.5 + confidence / 2.0))
    return Estimate(p, p * math.exp(-zq * s), p * math.exp(zq * s), confidence)
