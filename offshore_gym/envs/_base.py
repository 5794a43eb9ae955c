"""What the single and the vector environments share: the task, the batch and two kernels.

* :class:`Task` validates the constructor arguments once and holds everything derived from
  them: the :class:`~offshore_gym.Simulator`, the spaces, the cost matrices ``Q`` and
  ``R``, the equilibrium, the actuator matrix ``B_force`` and the limits.
* :class:`Batch` holds the live state of N sub-environments as arrays and advances them
  with one :meth:`Simulator.advance` call per control interval.  The single environment
  is a batch of one, so the single and the vector environments run the same code and
  agree bit for bit.
* ``_forces`` and ``_evaluate`` are the two small numba kernels around the integrator:
  action -> forces, and state -> observation, reward and the limit flags.

The sea clock.  Every path of one simulator call shares the time t = k dt (the harmonic
wave force is tabulated once per call), so a batch keeps one global substep counter ``k``
and the sub-environments of a vector env share it.  A reset with a seed restarts the clock
at t = 0; a reset without a seed keeps the sea running and starts the new episode one
control interval after the previous one ended -- exactly what happens to a sub-environment
of the vector env, whose reset (NEXT_STEP autoreset) takes one vector step while the sea
goes on.  Episodes therefore start at varied wave phases.

Randomness.  At each reset a sub-environment draws, from its own ``np_random`` and in this
order, the start-state perturbation (unless ``options["state"]`` or
``options["attractor"]`` is given) and the key of its noise stream
(:func:`offshore_gym.rng.key_from_seed`); its white-noise draws are path 0 of that key at
the global substep index.  Sub-environment i of a vector env seeded with s is therefore
the single env seeded with s + i, draw for draw.

State order.  ``reset(options={"state": s})`` and ``info["state"]`` use the user order
of :mod:`offshore_gym.spec`, (X, X', alpha, alpha') for the crane (the observation's
order); the batch, ``Task.z_eq``, ``Task.Q`` and ``env.state`` keep the kernels' order
(X, alpha, X', alpha'), converted at the API with ``spec.from_user`` / ``spec.to_user``.

Starting on an attractor.  ``reset(options={"attractor": name})`` starts the episode on
the named periodic attractor of the undisturbed system (the env's params and regular
wave, noise "none"), at the wave phase of the reset: the attractors' stroboscopic points
sit at wave phase 0 (t = 0 mod T_w), so the start state is the stroboscopic point
``points[j]`` (``j = options.get("attractor_point", 0)``) carried forward over the phase
offset tau = t mod T_w by the deterministic flow (the core Simulator, RK4 on the env's
time grid, noise none).  With tau = 0 it is the point itself.  The attractors are
``EnvConfig.attractors`` when given, else the catalogue shipped for the default
parameters (:func:`offshore_gym.attractors.shipped_catalog`, box "near").  For other
parameters without ``attractors`` the reset raises ValueError: the env never runs the
survey (seconds) or writes a cache inside ``reset``.  An unknown name raises ValueError
listing the valid ones.
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numba import njit

from offshore_gym.attractors.catalog import shipped_catalog
from offshore_gym.attractors.record import Attractor
from offshore_gym.envs.config import CONFIG_FIELDS, CRANE_ONLY_FIELDS, EnvConfig, build_config
from offshore_gym.forcing import SIGMA_PRESETS, WaveForcing
from offshore_gym.models import equilibrium
from offshore_gym.params import BargeParams
from offshore_gym.rng import key_from_seed, path_streams
from offshore_gym.simulator import NonFiniteStateError, Simulator
from offshore_gym.spec import ModelSpec, spec_of
from offshore_gym.validators import check_int, check_matrix

__all__ = ["Task", "Batch", "OffshoreEnv", "RendererOwner", "ACTUATORS", "RESET_OPTIONS"]

#: Actuators and the column of (u_T, u_L) each drives.
ACTUATORS: dict[str, int] = {"thruster": 0, "tagline": 1}

#: Standard deviation of the start-state perturbation, as a fraction of the reference
#: scales (x_crit, alpha_crit, and the velocities of those amplitudes at the natural
#: frequencies).
INIT_FRACTION = 0.1
#: Weight of the velocity errors in the default Q (relative to the positions).
VELOCITY_WEIGHT = 0.1
#: Default R: weight of the normalized action (a = +-1 costs as much as 0.1 x_crit^2 ...).
ACTION_WEIGHT = 0.1
# flags columns of the _evaluate kernel
F_EXCEED_X, F_EXCEED_A, F_FAIL = 0, 1, 2


def _model(spec: ModelSpec, config: EnvConfig) -> tuple[BargeParams, WaveForcing]:
    """The parameters (checked against the model) and the forcing of a config."""
    params = spec.params_class() if config.params is None else config.params
    if spec_of(params) is not spec:
        hint = " (use CraneParams.barge() for the hull alone)" if not spec.is_crane else ""
        raise TypeError(f"params must be a {spec.params_class.__name__}, "
                        f"got {type(params).__name__}{hint}")
    forcing = config.forcing
    if forcing is None:
        sigma = SIGMA_PRESETS["small"] if config.sigma is None else config.sigma
        forcing = WaveForcing(noise="white", sigma=sigma)
    return params, forcing


def _actuator_matrix(spec: ModelSpec, config: EnvConfig) -> tuple[tuple[str, ...], np.ndarray]:
    """The actuator names and ``B_force`` (2, n_act): (u_T, u_L) = B_force @ action."""
    actuators = spec.actuators if config.actuators is None else config.actuators
    if not actuators or len(set(actuators)) != len(actuators) or any(
        a not in spec.actuators for a in actuators
    ):
        raise ValueError(f"actuators must be distinct names from {list(spec.actuators)}, "
                         f"got {actuators!r}")
    b = np.zeros((2, len(actuators)))
    for j, a in enumerate(actuators):
        b[ACTUATORS[a], j] = config.max_thrust if a == "thruster" else config.max_tagline
    b.setflags(write=False)
    return actuators, b


class Task:
    """Everything an environment derives from its model and :class:`EnvConfig`.

    Parameters
    ----------
    spec : ModelSpec
        The model (:data:`~offshore_gym.spec.CRANE` or :data:`~offshore_gym.spec.BARGE`).
    config : EnvConfig
        Validated already; here the model-dependent checks (parameter class, actuators,
        shapes of Q and R) follow, raising TypeError / ValueError naming the argument.

    Attributes hold the kernels' state order (X, alpha, X', alpha') for ``z_eq``,
    ``reference_scale``, ``init_std`` and ``Q``.
    """

    def __init__(self, spec: ModelSpec, config: EnvConfig) -> None:
        self.spec = spec
        self.config = config
        self.params, self.forcing = _model(spec, config)
        self.actuators, self.B_force = _actuator_matrix(spec, config)
        self.max_thrust, self.max_tagline = config.max_thrust, config.max_tagline
        self.n_act = len(self.actuators)

        forcing = self.forcing
        self.control_interval = (forcing.wave_period / 16.0 if config.control_interval is None
                                 else config.control_interval)
        self.substeps = config.substeps
        # the Simulator checks the step against the stiffest mode and names scheme / dt
        self.sim = Simulator(self.params, forcing, dt=self.control_interval / self.substeps,
                             scheme=config.scheme)
        self.scheme = self.sim.scheme.name
        self.dt = self.sim.dt
        self.n_mech = self.sim.n_mech

        self.x_crit, self.alpha_crit = config.x_crit, config.alpha_crit
        self.x_fail, self.alpha_fail = config.x_fail, config.alpha_fail
        # limits vector of the kernel: x_crit, alpha_crit, x_fail, alpha_fail (barge: no alpha)
        crane = spec.is_crane
        inf = math.inf
        self.limits = np.array([self.x_crit, self.alpha_crit if crane else inf, self.x_fail,
                                self.alpha_fail if crane else inf])
        self.z_eq = equilibrium(self.params, forcing.total_mean_force(self.params))
        self.x_eq = float(self.z_eq[0])
        self.omega = forcing.omega
        self._init_costs()
        self._init_spaces()
        # attractor starts (reset options): the catalogue, looked up on first use, and the
        # start states already integrated to a phase offset
        self._attractors: dict[str, Attractor] | None = None
        self._offset_states: dict[tuple[str, int, int, float], np.ndarray] = {}

    def _natural_frequencies(self) -> tuple[float, float]:
        """(w_s, w_p): surge natural frequency and, for the crane, sqrt(g / l) (else 0)."""
        p = self.params
        w_p = math.sqrt(p.gravity / p.rope_length) if self.spec.is_crane else 0.0
        return p.natural_frequency, w_p

    def _init_costs(self) -> None:
        """Reference scales of [X - X_eq, (alpha,) X', (alpha')] -- the crit amplitudes and
        the velocities of those amplitudes at the natural frequencies --, the start-state
        spread and the cost weights Q, R."""
        w_s, w_p = self._natural_frequencies()
        if self.spec.is_crane:
            scale = np.array([self.x_crit, self.alpha_crit, self.x_crit * w_s,
                              self.alpha_crit * w_p])
            weight = np.array([1.0, 1.0, VELOCITY_WEIGHT, VELOCITY_WEIGHT])
        else:
            scale = np.array([self.x_crit, self.x_crit * w_s])
            weight = np.array([1.0, VELOCITY_WEIGHT])
        self.reference_scale = scale
        self.init_std = INIT_FRACTION * scale
        config = self.config
        q = np.diag(weight / scale**2) if config.Q is None else config.Q
        r = ACTION_WEIGHT * np.eye(self.n_act) if config.R is None else config.R
        self.Q = check_matrix("Q", q, self.n_mech, definite="semidefinite")
        self.R = check_matrix("R", r, self.n_act, definite="positive")

    def _init_spaces(self) -> None:
        """Observation [X - X_eq, X', (alpha, alpha',) cos phi, sin phi] and action spaces.

        The mechanical part of the observation is the state error in the user order, so
        ``obs_index`` (observation entry -> state column) is ``spec.user_index``."""
        spec = self.spec
        self.obs_index = spec.user_index.astype(np.int64)
        self.alpha_col = spec.internal_names.index("alpha") if spec.is_crane else -1
        w_s, w_p = self._natural_frequencies()
        w_ref = max(self.omega, w_s, w_p)
        if spec.is_crane:
            high = [2 * self.x_fail, 4 * self.x_fail * w_ref, 2 * self.alpha_fail,
                    4 * self.alpha_fail * w_ref, 1.0, 1.0]
        else:
            high = [2 * self.x_fail, 4 * self.x_fail * w_ref, 1.0, 1.0]
        self.obs_high = np.array(high, dtype=np.float32)
        self.observation_space = spaces.Box(-self.obs_high, self.obs_high, dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(self.n_act,), dtype=np.float32)
        self.n_obs = len(high)

    @property
    def crane(self) -> bool:
        """True for Model B (``spec.is_crane``)."""
        return self.spec.is_crane

    def start_state(self, rng: np.random.Generator, options: dict[str, Any] | None,
                    step: int = 0) -> np.ndarray:
        """The mechanical start state (kernel order) at global substep ``step``:
        ``options["state"]`` (user order), the attractor ``options["attractor"]`` at the
        wave phase of that step (see the module docstring and :meth:`attractor_state`), or
        z_eq + N(0, diag(init_std^2))."""
        options = check_options(options)
        state = options.get("state")
        name = options.get("attractor")
        point = options.get("attractor_point")
        if state is not None and name is not None:
            raise ValueError('give options["state"] or options["attractor"], not both')
        if point is not None and name is None:
            raise ValueError(f'options["attractor_point"]={point!r} needs options["attractor"]')
        if state is not None:
            return self.check_within_limits(self.spec.from_user(check_state(state, self.n_mech)))
        if name is not None:
            return self.attractor_state(name, step, 0 if point is None else point)
        return self.z_eq + self.init_std * rng.standard_normal(self.n_mech)

    def check_within_limits(self, z: np.ndarray) -> np.ndarray:
        """``z`` (kernel order) if its deviation from z_eq is within the failure limits
        (|X - X_eq| < x_fail, |alpha| < alpha_fail), else a ValueError giving the
        admissible range (such a start would have failed already)."""
        e = z - self.z_eq
        if abs(e[0]) >= self.x_fail:
            raise ValueError(f'options["state"]: X = {z[0]:g} m is beyond the failure limit; '
                             f"admissible: |X - X_eq| < x_fail = {self.x_fail:g} m "
                             f"(X_eq = {self.z_eq[0]:.4g} m)")
        if self.spec.is_crane and abs(e[self.alpha_col]) >= self.alpha_fail:
            raise ValueError(f'options["state"]: alpha = {z[self.alpha_col]:g} rad is beyond '
                             f"the failure limit; admissible: |alpha| < alpha_fail = "
                             f"{self.alpha_fail:g} rad")
        return z

    def termination_cause(self, z: np.ndarray, failed: bool, diverged: bool) -> str | None:
        """Why an episode ended: ``"non_finite"`` (the state diverged), ``"x_fail"``
        (|X| > x_fail), ``"alpha_fail"`` (|alpha| > alpha_fail), or None (it goes on)."""
        if diverged:
            return "non_finite"
        if not failed:
            return None
        return "x_fail" if abs(z[0] - self.z_eq[0]) >= self.x_fail else "alpha_fail"

    def attractors(self) -> dict[str, Attractor]:
        """The periodic attractors of the undisturbed system by name: ``config.attractors``
        when given, else the shipped catalogue of the default parameters (box "near").

        Raises
        ------
        ValueError
            For other parameters without ``config.attractors``, saying how to compute them
            once (the env never runs the survey itself).
        """
        if self._attractors is None:
            atts = self.config.attractors
            if atts is None:
                atts = shipped_catalog(self.params, self.forcing)
            if atts is None:
                raise ValueError(
                    'options["attractor"] needs the attractors of these parameters and this '
                    "regular wave, and only those of the defaults are shipped: compute them "
                    "once with offshore_gym.attractors.attractor_catalog(params, forcing) "
                    "and pass the result as attractors=... (EnvConfig); the environment "
                    "never runs the attractor survey itself"
                )
            for a in atts:
                if np.shape(a.points)[1:] != (self.n_mech,):
                    raise ValueError(f"attractors must be {self.spec.name} attractors with "
                                     f"states of length {self.n_mech}, got {a.name} with "
                                     f"points of shape {np.shape(a.points)}")
            self._attractors = {a.name: a for a in atts}
        return self._attractors

    def attractor_state(self, name: Any, step: int, point: Any = 0) -> np.ndarray:
        """State at global substep ``step`` on attractor ``name``: its stroboscopic point
        ``point`` (at wave phase 0) advanced by the deterministic flow over the phase
        offset tau = (step dt) mod T_w.

        The flow is the core Simulator with RK4 and noise "none": on the env's own grid of
        ``tau / dt`` steps when dt divides T_w, else on ceil(tau / dt) equal steps that land
        on tau exactly.
        """
        atts = self.attractors()
        if not isinstance(name, str) or name not in atts:
            raise ValueError(f'options["attractor"] must be one of {sorted(atts)} (the '
                             f"attractors of the undisturbed system), got {name!r}")
        a = atts[name]
        try:
            point = check_int('options["attractor_point"]', point, 0, a.period - 1)
        except (TypeError, ValueError):
            raise ValueError(f'options["attractor_point"] must be an integer in [0, {a.period}) '
                             f"for the period-{a.period} attractor {name}, got {point!r}"
                             ) from None
        t_w = self.forcing.wave_period
        spp = round(t_w / self.dt)
        if spp >= 1 and abs(spp * self.dt - t_w) <= 1e-9 * t_w:
            n, h = int(step) % spp, self.dt
        else:
            tau = math.fmod(step * self.dt, t_w)
            n = math.ceil(tau / self.dt - 1e-9)
            h = tau / n if n else self.dt
        key = (name, int(point), n, h)
        if key not in self._offset_states:
            z = np.array(a.points[int(point)], dtype=np.float64)
            if n:
                sim = Simulator(self.params, self.forcing.undisturbed(), dt=h, scheme="rk4")
                z = sim.run(z, n_steps=n, record=False, seed=0).final[0, : self.n_mech].copy()
            z.setflags(write=False)
            if len(self._offset_states) > 4096:  # many control-interval phases: bound it
                self._offset_states.clear()
            self._offset_states[key] = z
        return self._offset_states[key].copy()

    def time(self, k: int) -> float:
        """Sea time of global substep k, s."""
        return k * self.dt


#: The keys of reset(options=...).
RESET_OPTIONS = ("state", "attractor", "attractor_point")


def check_options(options: Any) -> dict[str, Any]:
    """``options`` as a dict (None -> {}), or TypeError / ValueError naming the bad key."""
    if options is None:
        return {}
    if not isinstance(options, dict):
        raise TypeError(f"options must be a dict or None, got {options!r}")
    if set(options) - set(RESET_OPTIONS):
        understood = ", ".join(f'"{k}"' for k in RESET_OPTIONS)
        raise ValueError(f"reset options understood: {understood}; got {sorted(options)}")
    return options


def check_state(value: Any, n: int, name: str = 'options["state"]') -> np.ndarray:
    """A finite float64 state of shape (n,) (as given: no reordering), or ValueError naming
    the option."""
    try:
        z = np.array(value, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise ValueError(f"{name} must be a real array of shape ({n},), got {value!r}") from err
    if z.shape != (n,):
        raise ValueError(f"{name} must have shape ({n},), got shape {z.shape}: {value!r}")
    if not np.all(np.isfinite(z)):
        raise ValueError(f"{name} must be finite, got {z.tolist()}")
    return z


@njit(cache=True)
def _forces(actions, bforce, act, u):
    """Clip ``actions`` (N, n_act) to [-1, 1] into ``act`` and map them to forces ``u``
    (N, 2) = act @ bforce.T.  Returns the first row holding a non-finite value, or -1."""
    n, m = actions.shape
    for i in range(n):
        for j in range(m):
            a = actions[i, j]
            if not np.isfinite(a):
                return i
            act[i, j] = min(1.0, max(-1.0, a))
        for r in range(2):
            acc = 0.0
            for j in range(m):
                acc += bforce[r, j] * act[i, j]
            u[i, r] = acc
    return -1


@njit(cache=True)
def _evaluate(z, act, zeq, q, r, limits, phase, obs_index, obs_high, alpha_col, obs, reward,
              flags):
    """Observation, reward -(e'Qe + a'Ra) and limit flags of every path (see Task);
    ``alpha_col`` is the state column of alpha, -1 for the barge."""
    nm = q.shape[0]
    na = r.shape[0]
    c, s = np.cos(phase), np.sin(phase)
    e = np.empty(nm)
    for i in range(z.shape[0]):
        for j in range(nm):
            e[j] = z[i, j] - zeq[j]
        cost = 0.0
        for j in range(nm):
            for k in range(nm):
                cost += e[j] * q[j, k] * e[k]
        for j in range(na):
            for k in range(na):
                cost += act[i, j] * r[j, k] * act[i, k]
        reward[i] = -cost
        for j in range(nm):
            hi = obs_high[j]
            obs[i, j] = min(hi, max(-hi, e[obs_index[j]]))
        obs[i, nm] = c
        obs[i, nm + 1] = s
        dx = abs(e[0])
        da = abs(e[alpha_col]) if alpha_col >= 0 else 0.0
        flags[i, 0] = dx > limits[0]
        flags[i, 1] = da > limits[1]
        flags[i, 2] = dx >= limits[2] or da >= limits[3]


class Batch:
    """The live arrays of ``n`` sub-environments of one :class:`Task` and their clock."""

    def __init__(self, task: Task, n: int) -> None:
        self.task = task
        self.n = n
        sim = task.sim
        self.z = np.zeros((n, sim.n_states))
        self.streams = np.zeros(n, dtype=np.uint64)
        jonswap = task.forcing.noise == "jonswap"
        self.phases = np.zeros((n, task.forcing.n_harmonics)) if jonswap else sim.phases(0, 0, 1)
        self.u = np.zeros((n, 2))
        self.act = np.zeros((n, task.n_act))
        self.obs = np.zeros((n, task.n_obs), dtype=np.float32)
        self.reward = np.zeros(n)
        self.flags = np.zeros((n, 3), dtype=np.bool_)
        self.bad = np.zeros(n, dtype=np.int64)
        self.diverged = np.zeros(n, dtype=np.bool_)  # became non-finite in the last step
        self.previous = np.zeros_like(self.z)
        self.k = 0  # the global substep counter (sea clock)
        self.started = False

    def next_clock(self, seeded: bool) -> int:
        """The substep counter a full reset sets: 0 after a seed (or the first reset), else
        one control interval later."""
        return 0 if (seeded or not self.started) else self.k + self.task.substeps

    def restart_clock(self, seeded: bool) -> None:
        """Apply the clock rule of a full reset (:meth:`next_clock`)."""
        self.k = self.next_clock(seeded)
        self.started = True

    def reset_path(self, i: int, rng: np.random.Generator, options: dict[str, Any] | None,
                   step: int | None = None) -> None:
        """Draw path ``i``'s start state (for the episode starting at global substep
        ``step``, default the current one) and noise key from ``rng`` (in that order)."""
        task = self.task
        z0 = task.start_state(rng, options, self.k if step is None else step)
        key = key_from_seed(rng)
        self.z[i] = 0.0
        self.z[i, : task.n_mech] = z0
        self.streams[i] = path_streams(key, 0, 1)[0]
        if task.forcing.noise == "jonswap":
            self.phases[i] = task.sim.phases(key, 0, 1)[0]
        self.u[i] = 0.0
        self.act[i] = 0.0
        self.diverged[i] = False

    def set_actions(self, actions: np.ndarray) -> None:
        """Validate, clip and convert actions (N, n_act) float64 to the forces ``u``."""
        bad = _forces(actions, self.task.B_force, self.act, self.u)
        if bad >= 0:
            value = actions[bad] if self.n > 1 else actions[0]
            where = f" (sub-environment {bad})" if self.n > 1 else ""
            raise ValueError(f"action must be finite, got {value.tolist()}{where}")

    def advance(self) -> None:
        """One control interval for every path (one kernel call; the Simulator picks the
        serial or the parallel kernel by the batch size)."""
        task = self.task
        self.previous[:] = self.z
        try:
            task.sim.advance(self.z, step0=self.k, n_steps=task.substeps, streams=self.streams,
                             u=self.u, phases=self.phases, bad=self.bad)
            self.diverged[:] = False
        except NonFiniteStateError:
            # per-path failure: the diverged paths keep their last finite state and end
            # their episode (evaluate() marks them failed); the others went on
            self.diverged[:] = self.bad != 0
            self.z[self.diverged] = self.previous[self.diverged]
        self.k += task.substeps

    def evaluate(self) -> None:
        """Fill obs, reward and flags from the current state, actions and clock."""
        t = self.task
        _evaluate(self.z, self.act, t.z_eq, t.Q, t.R, t.limits, t.omega * (self.k * t.dt),
                  t.obs_index, t.obs_high, t.alpha_col, self.obs, self.reward, self.flags)
        if self.diverged.any():
            self.flags[self.diverged, F_FAIL] = True

    def causes(self) -> list[str | None]:
        """:meth:`Task.termination_cause` of every path (after :meth:`evaluate`)."""
        t = self.task
        return [t.termination_cause(self.z[i], bool(self.flags[i, F_FAIL]),
                                    bool(self.diverged[i])) for i in range(self.n)]

    def cause_array(self) -> np.ndarray:
        """:meth:`causes` as an object array (N,): None for the paths that go on, the
        cause computed only for those that failed or diverged (the vector env's hot step)."""
        out = np.full(self.n, None, dtype=object)
        t = self.task
        for i in np.flatnonzero(self.flags[:, F_FAIL] | self.diverged):
            out[i] = t.termination_cause(self.z[i], bool(self.flags[i, F_FAIL]),
                                         bool(self.diverged[i]))
        return out

    @property
    def time(self) -> float:
        return self.k * self.task.dt

    @property
    def wave_phase(self) -> float:
        """Omega t mod 2 pi, rad."""
        return math.fmod(self.task.omega * self.time, 2.0 * math.pi)


def model_config(spec: ModelSpec, owner: str, config: EnvConfig | None,
                 kwargs: dict[str, Any]) -> EnvConfig:
    """The :class:`EnvConfig` of an env class of model ``spec``: ``config`` with ``kwargs``
    replacing fields (:func:`~offshore_gym.envs.config.build_config`); the barge accepts
    no crane-only keyword.  Unknown keywords raise TypeError naming them."""
    allowed = CONFIG_FIELDS if spec.is_crane else tuple(
        f for f in CONFIG_FIELDS if f not in CRANE_ONLY_FIELDS)
    return build_config(config, owner=owner, allowed=allowed, **kwargs)


def coerce_actions(action: Any, shape: tuple[int, ...]) -> np.ndarray:
    """``action`` as a float64 array of exactly ``shape``, or ValueError naming it."""
    try:
        a = np.asarray(action, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise ValueError(f"action must be a real array of shape {shape}, got {action!r}") from err
    if a.shape != shape:
        raise ValueError(f"action must have shape {shape}, got shape {a.shape}: {action!r}")
    return a


class RendererOwner:
    """What the single and the vector env share about rendering: the render-mode check, and
    a lazily built renderer (it holds a matplotlib figure) that is closed, and dropped when
    the env is copied or pickled."""

    metadata: dict[str, Any]
    _renderer: Any = None

    def _check_render_mode(self, render_mode: str | None) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode must be None or one of {self.metadata['render_modes']}, "
                f"got {render_mode!r}"
            )

    def _close_renderer(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state["_renderer"] = None
        return state


class OffshoreEnv(RendererOwner, gym.Env):
    """Common body of :class:`OffshoreCraneEnv` and :class:`OffshoreBargeEnv` (a batch of 1).

    The environment cards are the docstrings of the two subclasses.
    """

    metadata: dict[str, Any] = {"render_modes": ["human", "rgb_array"], "render_fps": 2}
    spec_model: ModelSpec  # set by the subclass (CRANE or BARGE)

    def __init__(self, config: EnvConfig | None = None, render_mode: str | None = None,
                 **kwargs: Any) -> None:
        self._check_render_mode(render_mode)
        self.render_mode = render_mode
        self._task = Task(self.spec_model, model_config(self.spec_model, type(self).__name__,
                                                        config, kwargs))
        self._batch = Batch(self._task, 1)
        self._shape = (self._task.n_act,)
        self.observation_space = self._task.observation_space
        self.action_space = self._task.action_space
        # real time: one frame per control interval
        self.metadata = {**self.metadata, "render_fps": 1.0 / self._task.control_interval}
        self._renderer: Any = None

    # --- what controllers and analyses read -----------------------------------------------
    @property
    def task(self) -> Task:
        """The validated configuration (simulator, spaces, limits)."""
        return self._task

    @property
    def Q(self) -> np.ndarray:  # noqa: N802 (the textbook name)
        """State weight (n_mech, n_mech) of the reward, on e = z - z_eq in SI units."""
        return self._task.Q

    @property
    def R(self) -> np.ndarray:  # noqa: N802
        """Action weight (n_act, n_act) of the reward, on the normalized action."""
        return self._task.R

    @property
    def B_force(self) -> np.ndarray:  # noqa: N802
        """(2, n_act): (u_T, u_L) in N = B_force @ action."""
        return self._task.B_force

    @property
    def x_eq(self) -> float:
        """Equilibrium surge X_eq under the mean drift force, m."""
        return self._task.x_eq

    @property
    def z_eq(self) -> np.ndarray:
        """Equilibrium mechanical state, SI."""
        return self._task.z_eq

    @property
    def params(self) -> BargeParams:
        return self._task.params

    @property
    def forcing(self) -> WaveForcing:
        return self._task.forcing

    @property
    def simulator(self) -> Simulator:
        return self._task.sim

    @property
    def config(self) -> EnvConfig:
        """The configuration the env was built from."""
        return self._task.config

    @property
    def state(self) -> np.ndarray:
        """Current mechanical state (copy), SI, in the kernels' order (X, alpha, X', alpha')
        of ``z_eq`` and ``Q``; ``info["state"]`` is the user order."""
        return self._batch.z[0, : self._task.n_mech].copy()

    # --- the Gymnasium API ----------------------------------------------------------------
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        b = self._batch
        # validates options before the clock moves; an attractor start needs the new time
        b.reset_path(0, self.np_random, options, b.next_clock(seed is not None))
        b.restart_clock(seed is not None)
        b.evaluate()
        if self.render_mode == "human":
            self.render()
        return b.obs[0].copy(), self._info()

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        b = self._batch
        if not b.started:
            raise RuntimeError("call reset() before step()")
        b.set_actions(coerce_actions(action, self._shape).reshape(1, -1))
        b.advance()
        b.evaluate()
        if self.render_mode == "human":
            self.render()
        fx, fa, fail = b.flags[0].tolist()
        return b.obs[0].copy(), b.reward.item(), fail, False, self._info(fx, fa)

    def _info(self, fx: bool | None = None, fa: bool | None = None) -> dict[str, Any]:
        b = self._batch
        if fx is None:
            fx, fa, _ = b.flags[0].tolist()
        t = b.k * self._task.dt
        cause = b.causes()[0]
        return {
            "termination": cause,
            "failure": "the state became non-finite (diverged)" if cause == "non_finite"
            else None,
            "cost": 1.0 if (fx or fa) else 0.0,
            "exceed_x": fx,
            "exceed_alpha": fa,
            "wave_phase": math.fmod(self._task.omega * t, 2.0 * math.pi),
            "time": t,
            "state": self._task.spec.to_user(b.z[0, : self._task.n_mech]),
            "forces": b.u[0].copy(),
        }

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode="
                            "'rgb_array' or 'human' to the constructor")
            return None
        from offshore_gym.envs.rendering import Renderer

        if self._renderer is None:
            self._renderer = Renderer(self._task, human=self.render_mode == "human")
        b = self._batch
        frame = self._renderer.draw(b.z[0, : self._task.n_mech], b.time, b.u[0])
        return None if self.render_mode == "human" else frame

    def close(self) -> None:
        self._close_renderer()
