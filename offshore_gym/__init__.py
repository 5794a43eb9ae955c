"""offshore-gym: risk-aware control of a floating crane barge in random seas.

Importing the package registers the Gymnasium environments ``OffshoreCrane-v0`` and
``OffshoreBarge-v0``.
"""

from __future__ import annotations

from .forcing import SIGMA_PRESETS, WaveForcing
from .params import OPERATING_POINT, BargeParams, CraneParams
from .simulator import NonFiniteStateError, SimulationResult, Simulator

__version__ = "0.1.0"

__all__ = [
    "OPERATING_POINT",
    "SIGMA_PRESETS",
    "BargeParams",
    "CraneParams",
    "NonFiniteStateError",
    "SimulationResult",
    "Simulator",
    "WaveForcing",
    "__version__",
]
