"""Local statistical linearization: Gaussian-mixture propagation that splits and merges.

* :mod:`.mixture` -- the mixture, splitting, merging, pruning;
* :mod:`.moments` -- the Gaussian moment equations (expectations, cubature);
* :mod:`.propagate` -- propagation of a mixture (:func:`propagate`, :class:`LSLOptions`);
* :mod:`.stationary` -- the stationary density of an autonomous problem (fixed components,
  weights from the stationary Fokker-Planck equation);
* :mod:`.weights` -- Fokker-Planck weight updates (Terejanu et al. 2008);
* :mod:`.risk` -- the online risk of one Gaussian from a known state (:func:`lsl_risk`);
* :mod:`._kernels` -- the numba kernels of the moment equations;
* :mod:`.figures` -- the paper's Figs. 6-9 and the Monte Carlo comparison.
"""

from analysis.lsl.mixture import GaussianMixture
from analysis.lsl.propagate import LSLOptions, LSLResult, propagate
from analysis.lsl.risk import lsl_risk

__all__ = ["GaussianMixture", "LSLOptions", "LSLResult", "lsl_risk", "propagate"]
