"""Gymnasium environments: the floating crane (Model B) and the moored barge (Model A).

``OffshoreCraneEnv`` / ``OffshoreBargeEnv`` are the single environments (ids
``OffshoreCrane-v0`` / ``OffshoreBarge-v0``), ``OffshoreCraneVectorEnv`` /
``OffshoreBargeVectorEnv`` their native vector versions (``gymnasium.make_vec``), and
``SB3VecEnvAdapter`` presents a vector env to stable-baselines3.
"""

from __future__ import annotations

from .barge import OffshoreBargeEnv
from .crane import OffshoreCraneEnv
from .sb3 import SB3VecEnvAdapter
from .vector import OffshoreBargeVectorEnv, OffshoreCraneVectorEnv

__all__ = [
    "OffshoreBargeEnv",
    "OffshoreBargeVectorEnv",
    "OffshoreCraneEnv",
    "OffshoreCraneVectorEnv",
    "SB3VecEnvAdapter",
]
