"""Rare events: exceedance probabilities far below what plain Monte Carlo resolves.

* :func:`subset_simulation` -- Au & Beck (2001) over the discretized noise, pCN moves
  (:func:`repeated_subset`: R independent runs, the between-run CoV);
* :func:`multilevel_splitting` -- adaptive multilevel splitting (Cerou & Guyader 2007;
  the unbiased generalized form of Brehier et al. 2016) on batched path clones;
* :func:`monte_carlo` -- the plain estimator with a Wilson interval, same interface;
* problems (:class:`OscillatorProblem`, :class:`SeaProblem`) and the exact reference of
  the linear benchmark (:mod:`analysis.rare.reference`).
"""

from .ams import multilevel_splitting
from .montecarlo import monte_carlo
from .problems import OscillatorProblem, SeaProblem
from .result import RareResult, ThresholdUnreachableError
from .subset import repeated_subset, subset_simulation

__all__ = [
    "OscillatorProblem",
    "SeaProblem",
    "RareResult",
    "ThresholdUnreachableError",
    "monte_carlo",
    "multilevel_splitting",
    "repeated_subset",
    "subset_simulation",
]
