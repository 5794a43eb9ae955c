"""A native vector env presented as a stable-baselines3 ``VecEnv``.

stable-baselines3 expects same-step autoreset: ``step_wait`` returns, for a finished
sub-environment, ``done = True``, the first observation of its next episode, and the last
observation of the finished one in ``info["terminal_observation"]``.  The native env
autoresets on the NEXT step instead, so after each step the adapter resets the finished
sub-envs at once through the vector env's ``_reset_done`` (drawing from each sub-env's own
generator as an autoreset would) and the next native step advances every sub-env.
``info["TimeLimit.truncated"]`` is True when an episode ended by the time limit only, so
that SB3 bootstraps from the terminal observation.

Episodes that end: the vector env truncates its own episodes (``make_vec`` gives it the
registered limit, and a vector env constructed directly, ``OffshoreCraneVectorEnv(num_envs=8)``,
carries :data:`offshore_gym.EPISODE_STEPS` = 800 control intervals by default), so SB3's
learners and ``evaluate_policy`` see episodes end.  The adapter adds no time limit of its
own: it reports the env's ``truncated`` (no double truncation).  ``max_episode_steps``
replaces a default limit (an env constructed without one, or with ``None``); an env given
an explicit, different limit is an error.

Episode statistics: like ``VecMonitor``, the adapter puts ``info["episode"] = {"r": return,
"l": length, "t": wall seconds since the adapter was made}`` into the info of the step that
ends an episode, so SB3's logger shows ``ep_rew_mean``/``ep_len_mean`` and
``evaluate_policy`` counts whole episodes (``env_is_wrapped(Monitor)`` answers True for it).
Wrapping the adapter in ``VecMonitor`` as well is harmless (it records the same numbers).

Attributes (``get_attr``/``set_attr``/``env_method``) live on the vector env and are shared
by all sub-envs: ``get_attr(name, indices)`` returns the one value once per index, and
``env_method`` calls the vector env's method once and returns its result per index.

Example
-------
>>> import gymnasium as gym, offshore_gym
>>> from offshore_gym.envs import SB3VecEnvAdapter
>>> venv = SB3VecEnvAdapter(gym.make_vec("OffshoreCrane-v0", num_envs=8))
>>> venv.seed(0)
[0, 1, 2, 3, 4, 5, 6, 7]
>>> venv.reset().shape
(8, 6)
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices

from offshore_gym.envs.vector import _OffshoreVectorEnv

__all__ = ["SB3VecEnvAdapter"]


class SB3VecEnvAdapter(VecEnv):
    """stable-baselines3 view of :class:`OffshoreCraneVectorEnv` / :class:`OffshoreBargeVectorEnv`.

    Parameters
    ----------
    venv : the native vector env (``gymnasium.make_vec`` output is accepted as is).
    max_episode_steps : int, optional
        Time limit for a vector env whose limit is the constructor's default (it replaces
        it) or that has none (default then: the registered
        :data:`offshore_gym.EPISODE_STEPS`); an env given an explicit limit keeps it, and a
        different value here is an error.
    """

    def __init__(self, venv: Any, max_episode_steps: int | None = None) -> None:
        from offshore_gym import EPISODE_STEPS
        from offshore_gym.validators import check_int

        native = getattr(venv, "unwrapped", venv)
        if not isinstance(native, _OffshoreVectorEnv):
            raise TypeError(
                "venv must be an offshore_gym native vector env (gymnasium.make_vec("
                f"'OffshoreCrane-v0', ...)), got {type(venv).__name__}"
            )
        if max_episode_steps is not None:
            max_episode_steps = check_int("max_episode_steps", max_episode_steps, 1)
        if native.max_episode_steps is None:
            # SB3 needs episodes that end (learning statistics, evaluate_policy)
            native.max_episode_steps = (EPISODE_STEPS if max_episode_steps is None
                                        else max_episode_steps)
        elif getattr(native, "default_time_limit", False) and max_episode_steps is not None:
            native.max_episode_steps = max_episode_steps
            native.default_time_limit = False
        elif max_episode_steps not in (None, native.max_episode_steps):
            raise ValueError(f"max_episode_steps={max_episode_steps!r}: the vector env already "
                             f"truncates at {native.max_episode_steps} steps")
        self.venv = native
        self._actions: np.ndarray | None = None
        self._t_start = time.time()
        self._ep_return = np.zeros(native.num_envs)
        self._ep_length = np.zeros(native.num_envs, dtype=np.int64)
        super().__init__(native.num_envs, native.single_observation_space,
                         native.single_action_space)

    # --- VecEnv API ---------------------------------------------------------------------
    def reset(self) -> np.ndarray:
        seeds = list(self._seeds)
        options = self._options[0] if any(self._options) else None
        if any(o != self._options[0] for o in self._options):
            raise ValueError("SB3VecEnvAdapter passes one options dict to all sub-envs; "
                             f"got different options {self._options!r}")
        obs, info = self.venv.reset(seed=seeds if any(s is not None for s in seeds) else None,
                                    options=options)
        self.reset_infos = self._split_info(info)
        self._ep_return[:] = 0.0
        self._ep_length[:] = 0
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions)

    def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict[str, Any]]]:
        if self._actions is None:
            raise RuntimeError("step_async must be called before step_wait")
        obs, reward, terminated, truncated, info = self.venv.step(self._actions)
        self._actions = None
        dones = terminated | truncated
        infos = self._split_info(info)
        self._ep_return += reward
        self._ep_length += 1
        for i in range(self.num_envs):
            infos[i]["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
        if dones.any():
            t = round(time.time() - self._t_start, 6)
            for i in np.flatnonzero(dones):
                infos[i]["terminal_observation"] = obs[i].copy()
                # VecMonitor's record of the finished episode
                infos[i]["episode"] = {"r": float(self._ep_return[i]),
                                       "l": int(self._ep_length[i]), "t": t}
            self._ep_return[dones] = 0.0
            self._ep_length[dones] = 0
            obs, reset_info = self.venv._reset_done()
            fresh = self._split_info(reset_info)
            for i in np.flatnonzero(dones):
                self.reset_infos[i] = fresh[i]
        return obs, reward.astype(np.float32), dones, infos

    def close(self) -> None:
        self.venv.close()

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        value = getattr(self.venv, attr_name)
        return [value for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        setattr(self.venv, attr_name, value)

    def env_method(self, method_name: str, *method_args: Any, indices: VecEnvIndices = None,
                   **method_kwargs: Any) -> list[Any]:
        result = getattr(self.venv, method_name)(*method_args, **method_kwargs)
        return [result for _ in self._get_indices(indices)]

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper],
                       indices: VecEnvIndices = None) -> list[bool]:
        # the native env has no per-sub-env wrappers; the adapter records the episode
        # statistics Monitor would (evaluate_policy asks for Monitor to trust info["episode"])
        from stable_baselines3.common.monitor import Monitor

        answer = wrapper_class is Monitor
        return [answer for _ in self._get_indices(indices)]

    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        """Seeds ``seed + i`` for the next reset; None means fresh entropy in each sub-env
        (no global ``np.random`` is used to invent a seed)."""
        if seed is None:
            self._seeds = [None] * self.num_envs
        else:
            self._seeds = [int(seed) + i for i in range(self.num_envs)]
        return list(self._seeds)

    def get_images(self) -> Sequence[np.ndarray | None]:
        if self.render_mode != "rgb_array":
            return [None] * self.num_envs
        return list(self.venv.render())

    # --- helpers ------------------------------------------------------------------------
    def _split_info(self, info: dict[str, Any]) -> list[dict[str, Any]]:
        keys = [k for k in info if not k.startswith("_")]
        # scalars per sub-env as Python numbers, vectors ("state", "forces") as array rows
        cols = {k: info[k].tolist() if info[k].ndim == 1 else list(info[k]) for k in keys}
        return [{k: cols[k][i] for k in keys} for i in range(self.num_envs)]
