"""Natively vectorized versions of both environments: N sub-envs in one kernel call per step.

``gymnasium.make_vec("OffshoreCrane-v0", num_envs=N)`` returns :class:`OffshoreCraneVectorEnv`
(and likewise for the barge).  The state of all sub-environments lives in one (N, n)
array of a :class:`~offshore_gym.envs._base.Batch`; a step is one
:meth:`Simulator.advance` over the N paths with per-path forces and per-path noise
streams, followed by one kernel that computes every observation, reward and limit flag.

Seeding and equivalence: sub-environment i owns its own ``np.random.Generator`` (seeded
``seed + i`` for an int seed, ``seed[i]`` for a list, fresh entropy for None), draws its
start state and its noise key from it exactly as the single env does, and so reproduces
the single env seeded with the same number step by step -- including the episodes after
an autoreset, because the sea clock is shared the same way (see ``_base``).

Autoreset is NEXT_STEP (``metadata["autoreset_mode"]``): the step after a sub-environment
terminates or is truncated returns its reset observation, reward 0 and
terminated = truncated = False, and ignores its action.

Time limit: ``max_episode_steps`` truncates each sub-environment's episodes.  ``make_vec``
passes the registration's value; a vector env constructed directly
(``OffshoreCraneVectorEnv(num_envs=8)``) carries the registered limit of the base ids,
:data:`offshore_gym.EPISODE_STEPS` (800 control intervals), as well.  ``None`` means no
time limit.  The env does the truncating itself: do not wrap it in another time limit
(the stable-baselines3 adapter reads ``truncated`` and adds none).

Info: a dict of arrays over the sub-environments with the keys of the single env
("cost", "exceed_x", "exceed_alpha", "wave_phase", "time", "state" (N, n_mech, the user
order), "forces" (N, 2)) and the boolean masks "_<key>" (all True) of the Gymnasium vector
convention.

Reset options: ``{"state": s}`` (the user order, as the single env) with s of shape
(n_mech,) for every sub-env or (N, n_mech);
``{"attractor": name}`` starts every sub-env on that attractor (``_base``: at the shared
wave phase of the reset), ``{"attractor": [name_0, ..., name_{N-1}]}`` one each (None: the
default start); ``"attractor_point"`` likewise an int or N of them.  Options apply to the
reset they are passed to; autoresets use the default start.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from offshore_gym.envs._base import (
    F_EXCEED_A,
    F_EXCEED_X,
    F_FAIL,
    Batch,
    RendererOwner,
    Task,
    check_options,
    check_state,
    coerce_actions,
    model_config,
)
from offshore_gym.envs.config import EnvConfig
from offshore_gym.spec import BARGE, CRANE, ModelSpec
from offshore_gym.validators import check_int

__all__ = ["OffshoreCraneVectorEnv", "OffshoreBargeVectorEnv"]

_INFO_KEYS = ("cost", "exceed_x", "exceed_alpha", "wave_phase", "time", "state", "forces",
              "termination", "failure")


class _Registered:
    """The default of ``max_episode_steps``: the registered limit, EPISODE_STEPS."""

    def __repr__(self) -> str:
        return "offshore_gym.EPISODE_STEPS"


REGISTERED = _Registered()


class _OffshoreVectorEnv(RendererOwner, VectorEnv):
    metadata: dict[str, Any] = {
        "render_modes": ["rgb_array"],
        "render_fps": 2,
        "autoreset_mode": AutoresetMode.NEXT_STEP,
    }
    spec_model: ModelSpec  # set by the subclass (CRANE or BARGE)

    def __init__(self, num_envs: int = 1,
                 max_episode_steps: int | None | _Registered = REGISTERED,
                 config: EnvConfig | None = None, render_mode: str | None = None,
                 **kwargs: Any) -> None:
        num_envs = check_int("num_envs", num_envs)
        #: True when the time limit is the constructor's default (the registered one), so
        #: that an adapter asked for another limit may replace it
        self.default_time_limit = isinstance(max_episode_steps, _Registered)
        if self.default_time_limit:
            from offshore_gym import EPISODE_STEPS

            max_episode_steps = EPISODE_STEPS
        if max_episode_steps is not None:
            max_episode_steps = check_int("max_episode_steps", max_episode_steps, 1)
        self._check_render_mode(render_mode)
        self.num_envs = int(num_envs)
        self.max_episode_steps = None if max_episode_steps is None else int(max_episode_steps)
        self.render_mode = render_mode
        self._task = Task(self.spec_model, model_config(self.spec_model, type(self).__name__,
                                                        config, kwargs))
        self._batch = Batch(self._task, self.num_envs)
        n = self.num_envs
        self.single_observation_space = self._task.observation_space
        self.single_action_space = self._task.action_space
        self.observation_space = batch_space(self.single_observation_space, n)
        self.action_space = batch_space(self.single_action_space, n)
        self.metadata = {**self.metadata, "render_fps": 1.0 / self._task.control_interval}
        self._shape = (n, self._task.n_act)
        self.steps = np.zeros(n, dtype=np.int64)
        self.prev_done = np.zeros(n, dtype=np.bool_)
        self.np_randoms: list[np.random.Generator] = []
        self._mask = np.ones(n, dtype=np.bool_)
        self._mask.setflags(write=False)
        self._saved = np.zeros_like(self._batch.z)
        # the user order of the mechanical state (spec.to_user's index, computed once)
        self._user_index = self._task.spec.user_index
        self._masks = {"_" + key: self._mask for key in _INFO_KEYS}
        self._renderer: Any = None

    # --- attributes shared with the single env ------------------------------------------------
    task = property(lambda self: self._task, doc="The validated configuration.")
    Q = property(lambda self: self._task.Q, doc="State weight of the reward (SI).")
    R = property(lambda self: self._task.R, doc="Action weight of the reward.")
    B_force = property(lambda self: self._task.B_force, doc="(2, n_act) action -> (u_T, u_L).")
    x_eq = property(lambda self: self._task.x_eq, doc="Equilibrium surge, m.")
    z_eq = property(lambda self: self._task.z_eq, doc="Equilibrium mechanical state.")
    config = property(lambda self: self._task.config, doc="The env's EnvConfig.")
    params = property(lambda self: self._task.params)
    forcing = property(lambda self: self._task.forcing)
    simulator = property(lambda self: self._task.sim)

    @property
    def states(self) -> np.ndarray:
        """Current mechanical states (N, n_mech), SI (a copy), in the kernels' order (X,
        alpha, X', alpha'); ``info["state"]`` is the user order."""
        return self._batch.z[:, : self._task.n_mech].copy()

    # --- the Gymnasium vector API -------------------------------------------------------------
    def reset(
        self,
        *,
        seed: int | Sequence[int | None] | None = None,
        options: dict[str, Any] | None = None,
    ) -> tuple[np.ndarray, dict[str, Any]]:
        n = self.num_envs
        if seed is None or isinstance(seed, (int, np.integer)):
            if seed is not None and (isinstance(seed, bool) or seed < 0):
                raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
            seeds: list[int | None] = [None if seed is None else int(seed) + i for i in range(n)]
        else:
            seeds = list(seed)
            if len(seeds) != n:
                raise ValueError(f"seed must be an int or a list of {n} seeds, got {seed!r}")
        seeded = any(s is not None for s in seeds)
        # a given seed makes a new generator; otherwise a sub-env keeps its own (or gets
        # fresh entropy on the first reset), as a single env's reset(seed=None) does
        self.np_randoms = [
            seeding.np_random(s)[0] if (s is not None or not self.np_randoms)
            else self.np_randoms[i]
            for i, s in enumerate(seeds)
        ]
        self._np_random_seed = None if seed is None else seeds[0]
        per_env = self._split_options(options)
        b = self._batch
        step = b.next_clock(seeded)  # the episodes' start time (attractor starts need it)
        for i in range(n):
            b.reset_path(i, self.np_randoms[i], per_env[i], step)
        b.restart_clock(seeded)
        self.steps[:] = 0
        self.prev_done[:] = False
        b.evaluate()
        return b.obs.copy(), self._info()

    def _split_options(self, options: dict[str, Any] | None) -> list[dict[str, Any] | None]:
        """Per-sub-env options: ``"state"`` of shape (n_mech,) (all) or (N, n_mech);
        ``"attractor"`` a name (all) or a sequence of N names or None (None: the default
        start); ``"attractor_point"`` an int (all) or a sequence of N."""
        options = check_options(options)
        n = self.num_envs
        per_env: list[dict[str, Any]] = [{} for _ in range(n)]
        if options.get("state") is not None:
            nm = self._task.n_mech
            z = np.asarray(options["state"], dtype=np.float64)
            if z.ndim == 1:
                z = np.broadcast_to(check_state(z, nm), (n, nm))
            elif z.shape != (n, nm):
                raise ValueError(
                    f'options["state"] must have shape ({nm},) or ({n}, {nm}), '
                    f"got shape {z.shape}"
                )
            for i in range(n):
                per_env[i]["state"] = check_state(z[i], nm)
        for key in ("attractor", "attractor_point"):
            value = options.get(key)
            if value is None:
                continue
            if isinstance(value, (str, int, np.integer)):
                values = [value] * n
            else:
                values = list(value) if isinstance(value, Sequence) else [value]
                if len(values) != n:
                    raise ValueError(f'options["{key}"] must be one value or a sequence of {n} '
                                     f"(one per sub-environment), got {value!r}")
            for i, v in enumerate(values):
                if v is not None:
                    per_env[i][key] = v
        return [d or None for d in per_env]

    def step(
        self, actions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        b = self._batch
        if not b.started:
            raise RuntimeError("call reset() before step()")
        b.set_actions(coerce_actions(actions, self._shape))
        done = self.prev_done
        any_done = bool(done.any())
        if any_done:
            # NEXT_STEP autoreset: the finished sub-envs start afresh and are not advanced
            # (they are stepped with the others from their new state, which is then put back)
            for i in np.flatnonzero(done):
                b.reset_path(int(i), self.np_randoms[i], None)
            self._saved[done] = b.z[done]
        b.advance()
        if any_done:
            b.z[done] = self._saved[done]
            b.u[done] = 0.0
            b.act[done] = 0.0
        b.evaluate()
        reward = b.reward.copy()
        terminated = b.flags[:, F_FAIL].copy()
        self.steps += 1
        if self.max_episode_steps is None:
            truncated = np.zeros(self.num_envs, dtype=np.bool_)
        else:
            truncated = self.steps >= self.max_episode_steps
        if any_done:
            self.steps[done] = 0
            reward[done] = 0.0
            terminated[done] = False
            truncated[done] = False
        self.prev_done = terminated | truncated
        return b.obs.copy(), reward, terminated, truncated, self._info()

    def _reset_done(self) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset the sub-envs that finished in the last step right away (no clock tick).

        For adapters with same-step autoreset (stable-baselines3): afterwards the next
        :meth:`step` advances every sub-env.  Returns all observations and the info.
        """
        b = self._batch
        done = self.prev_done
        for i in np.flatnonzero(done):
            b.reset_path(int(i), self.np_randoms[i], None)
        self.steps[done] = 0
        self.prev_done = np.zeros(self.num_envs, dtype=np.bool_)
        b.evaluate()
        return b.obs.copy(), self._info()

    def _info(self) -> dict[str, Any]:
        # the hot path of every step: fresh arrays of the values, nothing per sub-env in
        # Python unless it ended (the causes), the masks shared (read-only)
        b = self._batch
        n = self.num_envs
        fx = b.flags[:, F_EXCEED_X].copy()
        fa = b.flags[:, F_EXCEED_A].copy()
        causes = b.cause_array()
        failure = np.full(n, None, dtype=object)
        failure[causes == "non_finite"] = "the state became non-finite (diverged)"
        info = {
            "cost": (fx | fa).astype(np.float64),
            "exceed_x": fx,
            "exceed_alpha": fa,
            "wave_phase": np.full(n, b.wave_phase),
            "time": np.full(n, b.time),
            "state": b.z[:, self._user_index],
            "forces": b.u.copy(),
            "termination": causes,
            "failure": failure,
        }
        info.update(self._masks)
        return info

    def render(self) -> tuple[np.ndarray, ...] | None:
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass "
                            "render_mode='rgb_array' to the constructor")
            return None
        from offshore_gym.envs.rendering import Renderer

        if self._renderer is None:
            self._renderer = Renderer(self._task, human=False)
        b, nm = self._batch, self._task.n_mech
        return tuple(self._renderer.draw(b.z[i, :nm], b.time, b.u[i]) for i in range(self.num_envs))

    def close_extras(self, **kwargs: Any) -> None:
        self._close_renderer()


class OffshoreCraneVectorEnv(_OffshoreVectorEnv):
    """Native vector version of :class:`~offshore_gym.envs.OffshoreCraneEnv`:
    ``OffshoreCraneVectorEnv(num_envs=1, max_episode_steps=EPISODE_STEPS, config=None,
    render_mode=None, **kwargs)`` with the config and keywords of the single env's card
    (see the module docstring for seeding, autoreset, the time limit and info).

    Time limit: 800 steps (:data:`offshore_gym.EPISODE_STEPS`, the registration's) unless
    ``max_episode_steps`` says otherwise (``None``: no limit); each sub-env's episode is
    then truncated (``truncated[i] = True``) at its 800th step.

    Example
    -------
    >>> import gymnasium as gym, offshore_gym
    >>> envs = gym.make_vec("OffshoreCrane-v0", num_envs=4)
    >>> obs, info = envs.reset(seed=0)
    >>> obs.shape
    (4, 6)
    """

    spec_model = CRANE


class OffshoreBargeVectorEnv(_OffshoreVectorEnv):
    """Native vector version of :class:`~offshore_gym.envs.OffshoreBargeEnv` (arguments,
    the 800-step default time limit included, as :class:`OffshoreCraneVectorEnv`; keywords
    as the barge's card).

    Example
    -------
    >>> import gymnasium as gym, offshore_gym
    >>> envs = gym.make_vec("OffshoreBarge-v0", num_envs=4)
    >>> obs, info = envs.reset(seed=0)
    >>> obs.shape
    (4, 4)
    """

    spec_model = BARGE
