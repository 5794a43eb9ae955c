"""A two-env ``VecEnv`` skeleton for scripted cost/force tests of the Lagrangian learners."""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np
from stable_baselines3.common.vec_env import VecEnv


class ScriptedVecEnv(VecEnv):
    """Two envs with a 1-d box observation and action; subclasses script ``step_wait``.
    ``ATTRS`` maps attribute names to the value ``get_attr`` returns for both envs."""

    ATTRS: dict[str, Any] = {}

    def __init__(self) -> None:
        box = gymnasium.spaces.Box(-1.0, 1.0, (1,), np.float32)
        super().__init__(2, box, box)

    def reset(self):
        return np.zeros((2, 1), np.float32)

    def step_async(self, actions):
        pass

    def close(self):
        pass

    def get_attr(self, name, indices=None):
        return [self.ATTRS.get(name)] * 2

    def set_attr(self, name, value, indices=None):
        pass

    def env_method(self, *args, **kwargs):
        return [None, None]

    def env_is_wrapped(self, wrapper_class, indices=None):
        return [False, False]
