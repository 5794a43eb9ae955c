"""Closed-loop risk: P(exceedance within a horizon | state, wave phase, policy).

The uncontrolled risk of :mod:`analysis.risk` asks what happens if the controller lets go;
in the states a controlled policy visits it is practically 0 or 1 (issue 12).  Here the
policy stays in the loop over the horizon h (seconds to a wave group, 30-60 s):

.. math::

    r_\\pi(\\mathrm{obs}) = P\\Big(\\exists k \\in \\{1, \\dots, n_h\\}:\\;
        |X_k - X_{eq}| > x_c \\;\\lor\\; |\\alpha_k| > \\alpha_c
        \\;\\Big|\\; z_0, \\phi_0, a_k = \\pi(\\mathrm{obs}_k)\\Big),

the probability that ``info["cost"]`` of the environment is 1 at one of the next
n_h = ceil(h / T_c) control steps (T_c the control interval; the actions are held over each
interval, as in the env).  Two estimators:

* :func:`closed_loop_monte_carlo` -- the truth: every state cloned M times with fresh
  noise streams, the policy evaluated in batch on all clones at every control step, the
  env's own simulator (dt, scheme, noise) in between; the fraction of clones exceeding.
* :class:`ClosedLoopLSL` -- the local statistical linearization of the closed loop.  Each
  state is one Gaussian (known state: zero covariance), propagated by the Gaussian moment
  equations of :mod:`analysis.lsl.moments` (unscented cubature of
  :func:`~analysis.lsl.moments.cubature_rule`, the core's ``rhs`` / ``jacobian``) on the
  state augmented with the held forces and the sea's filter states, y = (z, u_T, u_L, s),
  u' = 0 between control steps, s' = F s + G xi with the surge force f_e(t) + C . s
  (:mod:`.sea_filter`: none for a white-noise sea, whose noise enters the mechanics
  directly; the forcing's own two-state filter for ``"filtered"``, exactly; a fitted
  order-2 or order-4 rational filter of the force spectrum for ``"jonswap"``, the
  components' mean drift in the constant force).  The sea states start from their
  stationary Gaussian N(0, P_s), independent of z: the sea is not in the observation.
  At each control step the policy is linearized at the component mean, v = v(mu) + J (z -
  mu) (exact for a linear feedback; an MLP through ``torch.func.jacrev`` batched with
  ``vmap``), and the clip of the action to [-1, 1] is linearized statistically under the
  component's Gaussian: for v ~ N(m, s^2), E[sat v] and E[sat^2 v] in closed form (below)
  and, by Stein's lemma, Cov(sat v, z) = P(|v| < 1) Cov(v, z) exactly; the remaining
  variance Var(sat v) - P(|v| < 1)^2 s^2 enters the held force as independent spread.
  The probability of any exceedance within the horizon combines the instantaneous tail
  masses p(t) of alpha and X (exact Gaussian marginals) with Rice's up-crossing rate of
  each level from the joint Gaussian of (alpha, alpha') and (X, X'), Lambda = int (nu_alpha
  + nu_X) dt:  r = max(max_t p(t), 1 - exp(-Lambda)) (``crossing="rice"``: the peak mass
  is a lower bound of the event's probability, the Poisson form of the crossings its usual
  approximation) or r = max_t p(t) (``crossing="peak"``).

Clip moments, with a = (-1 - m)/s, b = (1 - m)/s and Delta = Phi(b) - Phi(a):
E[sat v] = Phi(a)(-1) + (1 - Phi(b)) + m Delta + s (phi(a) - phi(b)),
E[sat^2 v] = Phi(a) + 1 - Phi(b) + (m^2 + s^2) Delta + 2 m s (phi(a) - phi(b))
+ s^2 (a phi(a) - b phi(b)) (integrate (m + s t)^k phi(t) over [a, b]).

Policies are passed as objects (this package never imports ``agents``): a callable
obs (N, obs_dim) -> actions (N, n_act) for the Monte Carlo truth, and for the LSL an object
with ``linearize(obs) -> (v (N, n_act), J (N, n_act, n_mech))``, the pre-clip action and
its Jacobian with respect to the mechanical part of the observation (user order):
:class:`LinearFeedback` (LQR with feedforward) and :class:`TorchPolicy` (any torch module
giving the pre-clip mean action, e.g. an SB3 actor).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
from scipy.special import ndtr

from analysis.lsl._kernels import chol_psd
from analysis.lsl.moments import cubature_rule
from analysis.lsl.propagate import check_model
from offshore_gym.models import jacobian, pack_params, rhs
from offshore_gym.rng import key_from_seed, normal, path_streams
from offshore_gym.validators import check_choice, check_int, check_real

from .closed_loop_kernels import closed_loop_run, closed_loop_run_parallel
from .observations import check_observations, event_task, observations_to_states
from .sea_filter import SEA_ORDERS, sea_filter

__all__ = ["PARALLEL_WORK", "ClosedLoopLSL", "LinearFeedback", "PolicyOutputError",
           "TorchPolicy", "clip_moments", "closed_loop_monte_carlo", "horizon_steps",
           "policy_observations"]

_INV_SQRT_2PI = 1.0 / math.sqrt(2.0 * math.pi)
#: Observation-intervals per kernel call from which ``ClosedLoopLSL(parallel=None)`` runs the
#: parallel build.  One interval of one observation is ~12 us of work (0.7 ms per state over
#: the 60 intervals of 30 s, AMD EPYC, one thread).  Measured on 2 cores, batches of 256
#: (benchmarks/bench_closed_loop_cost.py): the LQR+ff's one call of 60 intervals took 0.39
#: against 0.73 ms per state on the idle machine and 0.59 against 0.75 ms beside a CPU-bound
#: process; a PPO's 60 calls of one interval (256 observation-intervals, ~3 ms each, torch
#: held at one thread) took 0.90 against 1.01 ms idle but 1.10 against 1.00 ms beside the
#: process on Irregular (LimitedTagline 0.78 / 0.90 and 1.03 / 0.88: each short call waits
#: for the descheduled worker).  So calls under ~12 ms of work stay serial.
PARALLEL_WORK = 1024
#: Domain separator of the clones' starting filter states (``"filtered"`` sea) from the
#: group's noise key, beside :data:`offshore_gym.rng.DOMAIN_NOISE` / ``DOMAIN_PHASES``.
_DOMAIN_SEA_START = np.uint64(0x3C6EF372FE94F82B)


class PolicyOutputError(FloatingPointError):
    """A policy returned a non-finite action (the risk is undefined; nothing is returned)."""


def horizon_steps(task: Any, horizon: float) -> int:
    """n_h = ceil(horizon / T_c) control steps (>= 1); ValueError unless horizon > 0."""
    h = check_real("horizon", horizon, 0.0, low_open=True)
    return max(1, math.ceil(h / task.control_interval - 1e-9))


def policy_observations(task: Any, z: np.ndarray, t: float | np.ndarray) -> np.ndarray:
    """The env's observation (N, obs_dim) of mechanical states z (N, n_mech, kernel order)
    at sea time(s) t: [e in the user order, clipped to the observation box, cos phi, sin phi]."""
    n = task.n_mech
    e = z[:, :n] - task.z_eq
    obs = np.empty((z.shape[0], task.n_obs))
    hi = task.obs_high[:n].astype(np.float64)
    obs[:, :n] = np.clip(e[:, task.obs_index], -hi, hi)
    phase = task.omega * np.asarray(t, dtype=np.float64)
    obs[:, n] = np.cos(phase)
    obs[:, n + 1] = np.sin(phase)
    return obs


def _actions(policy: Callable[[np.ndarray], Any], obs: np.ndarray, n_act: int) -> np.ndarray:
    a = np.asarray(policy(obs), dtype=np.float64).reshape(obs.shape[0], n_act)
    if not np.all(np.isfinite(a)):
        i = int(np.flatnonzero(~np.all(np.isfinite(a), axis=1))[0])
        raise PolicyOutputError(f"policy returned a non-finite action {a[i].tolist()} for "
                                f"observation {obs[i].tolist()}")
    return a


def closed_loop_monte_carlo(env: Any, obs: Any, policy: Callable[[np.ndarray], Any],
                            horizon: float, n_clones: int, seed: int | np.random.Generator,
                            *, batch: int = 16384) -> tuple[np.ndarray, np.ndarray]:
    """Closed-loop risk by Monte Carlo clones (the calibration truth).

    Each observation's state z = z_eq + e at sea time t0 = phi / Omega is cloned
    ``n_clones`` times with fresh noise streams and rolled over the horizon with
    ``policy`` in the loop (batched over all clones of a phase group, actions clipped to
    [-1, 1] and held over each control interval, the env's simulator in between).  A clone
    counts if |X - X_eq| > x_c or |alpha| > alpha_c at one of the next n_h control steps;
    a clone that counts stops being simulated (its outcome is decided).  The sea is not in
    the observation, so each clone draws it afresh: new JONSWAP phases, or (``"filtered"``)
    filter states from their stationary Gaussian N(0, P_s) of
    :meth:`~analysis.risk.sea_filter.SeaFilter.stationary_covariance`: clone i of a phase
    group draws its m standard normals from its own stream (the group's noise key,
    domain-separated, and i: :func:`offshore_gym.rng.normal`), so that, like the noise
    and the JONSWAP phases, they do not depend on ``batch``.

    Parameters
    ----------
    env : offshore env or its Task
    obs : array (N, obs_dim)
    policy : callable obs (B, obs_dim) -> actions (B, n_act)
    horizon : float
        Seconds, > 0.
    n_clones : int
        Clones per observation, M >= 1.
    seed : int or Generator
        Noise keys are drawn from it, one per phase group (groups in increasing phase).
    batch : int
        Largest number of clones simulated together.

    Returns
    -------
    p, se : arrays (N,)
        Exceedance frequencies and their binomial standard errors sqrt(p (1 - p) / M).

    Raises
    ------
    PolicyOutputError
        If the policy returns a non-finite action.
    """
    task = event_task(env)
    n_h = horizon_steps(task, horizon)
    m = check_int("n_clones", n_clones, 1)
    batch = check_int("batch", batch, 1)
    z0, phi = observations_to_states(task, obs)
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(
        check_int("seed", seed, 0))
    rounded = np.round(phi, 6)
    counts = np.zeros(z0.shape[0])
    sea = sea_filter(task.forcing, task.params) if task.forcing.noise == "filtered" else None
    per = max(1, batch // m)
    for ph in np.unique(rounded):
        sel = np.flatnonzero(rounded == ph)
        t0 = float(np.mean(phi[sel])) / task.omega
        key = key_from_seed(rng)
        for j in range(0, sel.size, per):
            part = sel[j:j + per]
            counts[part] = _clone_counts(task, z0[part], t0, n_h, m, policy, key, j * m, sea)
    p = counts / m
    return p, np.sqrt(p * (1.0 - p) / m)


def _clone_counts(task: Any, z0: np.ndarray, t0: float, n_h: int, m: int,
                  policy: Callable[[np.ndarray], Any], key: np.uint64, path0: int,
                  sea: Any = None) -> np.ndarray:
    sim, n = task.sim, task.n_mech
    z = np.zeros((z0.shape[0] * m, sim.n_states))
    z[:, :n] = np.repeat(z0, m, axis=0)
    if sea is not None:  # stationary filter states: normals of each clone's own stream
        xi = normal(key ^ _DOMAIN_SEA_START, range(path0, path0 + z.shape[0]), range(sea.order))
        p_s = sea.stationary_covariance()  # 0 for a sea of zero intensity: the states stay 0
        if np.any(p_s):
            z[:, n:] = xi @ np.linalg.cholesky(p_s).T
    streams = path_streams(key, path0, z.shape[0])
    phases = sim.phases(key, path0, z.shape[0])
    bad = np.zeros(z.shape[0], dtype=np.int64)
    hit = np.zeros(z.shape[0], dtype=bool)
    lim_x, lim_a = task.x_crit, task.alpha_crit if task.spec.is_crane else math.inf
    col_a = task.alpha_col
    for k in range(n_h):
        t = t0 + k * task.substeps * task.dt
        a = np.clip(_actions(policy, policy_observations(task, z, t), task.n_act), -1.0, 1.0)
        u = np.ascontiguousarray(a @ task.B_force.T)
        u[hit] = 0.0
        sim.advance(z, step0=k * task.substeps, n_steps=task.substeps, streams=streams, u=u,
                    phases=phases, bad=bad, t_start=t0)
        e = z[:, :n] - task.z_eq
        now = np.abs(e[:, 0]) > lim_x
        if col_a >= 0:
            now |= np.abs(e[:, col_a]) > lim_a
        hit |= now
        z[hit, :n] = task.z_eq  # decided clones rest at the equilibrium (no blow-up)
        if hit.all():
            break
    return hit.reshape(z0.shape[0], m).sum(axis=1).astype(np.float64)


# --- policy linearizations ---------------------------------------------------------------------
class LinearFeedback:
    """a = clip(-K e - K_w [cos phi, sin phi], -1, 1): an LQR with optional feedforward.

    Parameters
    ----------
    K : array (n_act, n_mech)
        Gain on e in the user order (X - X_eq, X', alpha, alpha'), the observation's order
        (``agents.lqr.LQRController.K``).
    K_w : array (n_act, 2), optional
        Feedforward gain on (cos phi, sin phi) (``LQRController.K_w``); default zeros.
    """

    def __init__(self, K: Any, K_w: Any = None) -> None:  # noqa: N803 (textbook names)
        k = np.array(K, dtype=np.float64)
        if k.ndim != 2 or not np.all(np.isfinite(k)):
            raise ValueError(f"K must be a finite (n_act, n_mech) matrix, got shape {k.shape}")
        kw = np.zeros((k.shape[0], 2)) if K_w is None else np.array(K_w, dtype=np.float64)
        if kw.shape != (k.shape[0], 2) or not np.all(np.isfinite(kw)):
            raise ValueError(f"K_w must be a finite ({k.shape[0]}, 2) matrix, got shape {kw.shape}")
        self.K, self.K_w = k, kw
        self.n_act, self.n_mech = k.shape

    def pre_clip(self, obs: np.ndarray) -> np.ndarray:
        obs = np.atleast_2d(np.asarray(obs, dtype=np.float64))
        n = self.n_mech
        return -obs[:, :n] @ self.K.T - obs[:, n:n + 2] @ self.K_w.T

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        return np.clip(self.pre_clip(obs), -1.0, 1.0)

    def linearize(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(v (N, n_act), J (N, n_act, n_mech)): exact for this policy."""
        v = self.pre_clip(obs)
        return v, np.broadcast_to(-self.K, (v.shape[0], *self.K.shape))

    def __repr__(self) -> str:
        return f"LinearFeedback(n_act={self.n_act}, n_mech={self.n_mech})"


class TorchPolicy:
    """A torch function obs (B, obs_dim) -> pre-clip mean action (B, n_act), linearized by
    ``torch.func.jacrev`` batched with ``torch.func.vmap``; actions are its clip to [-1, 1]
    (the deterministic action of an SB3 Gaussian policy).

    Parameters
    ----------
    mean_action : callable on torch tensors
        E.g. ``lambda o: actor.action_net(actor.mlp_extractor.forward_actor(
        actor.extract_features(o)))`` of an SB3 ``ActorCriticPolicy``.
    n_mech : int
        Mechanical entries at the front of the observation (4 for the crane).
    """

    def __init__(self, mean_action: Callable[[Any], Any], n_mech: int) -> None:
        import torch
        from torch.func import jacrev, vmap

        self._torch = torch
        self._f = mean_action
        self.n_mech = check_int("n_mech", n_mech, 1)

        def single(o: Any) -> Any:
            return mean_action(o[None, :])[0]

        self._jac = vmap(jacrev(single))

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        with self._torch.no_grad():
            o = self._torch.as_tensor(np.atleast_2d(obs), dtype=self._torch.float32)
            return np.clip(self._f(o).double().numpy(), -1.0, 1.0)

    def linearize(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(v (N, n_act), J (N, n_act, n_mech)) at the observations."""
        torch = self._torch
        o = torch.as_tensor(np.atleast_2d(obs), dtype=torch.float32)
        with torch.no_grad():
            v = self._f(o).double().numpy()
        jac = self._jac(o).detach().double().numpy()
        return v, jac[:, :, : self.n_mech]


def clip_moments(m: np.ndarray, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(E[sat v], Var[sat v], P(|v| < 1)) for v ~ N(m, s^2), sat = clip to [-1, 1]
    (elementwise; s = 0 gives the deterministic clip)."""
    m = np.asarray(m, dtype=np.float64)
    s = np.asarray(s, dtype=np.float64)
    safe = np.where(s > 0, s, 1.0)
    a, b = (-1.0 - m) / safe, (1.0 - m) / safe
    pa, pb = ndtr(a), ndtr(b)
    fa, fb = np.exp(-0.5 * a * a) * _INV_SQRT_2PI, np.exp(-0.5 * b * b) * _INV_SQRT_2PI
    delta = pb - pa
    mean = -pa + (1.0 - pb) + m * delta + s * (fa - fb)
    second = pa + (1.0 - pb) + (m * m + s * s) * delta + 2 * m * s * (fa - fb) + s * s * (
        a * fa - b * fb)
    det = s <= 0
    clip = np.clip(m, -1.0, 1.0)
    mean = np.where(det, clip, mean)
    var = np.where(det, 0.0, np.maximum(second - mean * mean, 0.0))
    gain = np.where(det, (np.abs(m) < 1.0).astype(np.float64), delta)
    return mean, var, gain


# --- the closed-loop LSL -----------------------------------------------------------------------
def _positive_part(mu: np.ndarray, s: np.ndarray) -> np.ndarray:
    """E[max(Y, 0)] for Y ~ N(mu, s^2), elementwise."""
    safe = np.where(s > 0, s, 1.0)
    r = mu / safe
    return np.where(s > 0, mu * ndtr(r) + s * np.exp(-0.5 * r * r) * _INV_SQRT_2PI,
                    np.maximum(mu, 0.0))


def _level_terms(m: np.ndarray, var: np.ndarray, mv: np.ndarray, vv: np.ndarray, c: np.ndarray,
                 lim: float) -> tuple[np.ndarray, np.ndarray]:
    """(P(|x| > lim), Rice rate of outcrossings of +-lim) of a Gaussian (x, x') with means
    (m, mv), variances (var, vv) and covariance c."""
    sx = np.sqrt(np.maximum(var, 1e-300))
    tail = ndtr((m - lim) / sx) + ndtr((-lim - m) / sx)
    cond_var = np.maximum(vv - c * c / np.maximum(var, 1e-300), 0.0)
    sv = np.sqrt(cond_var)
    rate = np.zeros_like(m)
    for level, sign in ((lim, 1.0), (-lim, -1.0)):
        dens = np.exp(-0.5 * ((level - m) / sx) ** 2) * _INV_SQRT_2PI / sx
        cond_mean = mv + c / np.maximum(var, 1e-300) * (level - m)
        rate += dens * _positive_part(sign * cond_mean, sv)
    return tail, rate


class ClosedLoopLSL:
    """Closed-loop risk of observations by the local statistical linearization (module
    docstring): batched over observations, one Gaussian per observation.

    Parameters
    ----------
    env : offshore env or its Task
        Any sea: none, white, filtered (exact) or JONSWAP (fitted filter, ``sea_order``).
    policy : object with ``linearize(obs) -> (v, J)``
        :class:`LinearFeedback`, :class:`TorchPolicy`, or any object of that form.
    horizon : float
        Seconds, > 0.
    substeps : int
        RK4 steps of the moment equations per control interval (default 1: 0.5 s at the
        operating point; measured on 96 LimitedTagline states, 1, 2 and 8 give Brier scores
        within 3 %).
    kernel : bool
        Run the control loop in the numba kernel (:func:`~.closed_loop_kernels.
        closed_loop_run`: a :class:`LinearFeedback`'s whole horizon in one call, another
        policy's one control interval per call, linearized in Python, batched); False: the
        NumPy reference (the same equations, batched arrays, per interval).
    parallel : bool, optional
        With the kernel: spread the observations over numba's threads
        (:func:`~.closed_loop_kernels.closed_loop_run_parallel`, the same bits whatever the
        thread count).  Default None: parallel when numba has more than one thread and a
        call holds at least :data:`PARALLEL_WORK` observation-intervals (each ~10 us of
        work on this machine's cores, so the pool's fork-join is a small share); True /
        False force either build.  Threads follow ``numba.set_num_threads`` /
        ``NUMBA_NUM_THREADS``.
    crossing : {"rice", "peak"}
        How the instantaneous masses become the probability of any exceedance.
    sea_order : {2, 4}
        Order of the fitted JONSWAP filter (:func:`~analysis.risk.sea_filter.
        fit_jonswap_filter`; ignored by the other seas).  Default 4, chosen by calibration
        on Irregular (840 held-out states, 256 clones, h = 30 s; README "Closed-loop risk
        calibration"): mean (p - q)^2 on the uncertain states 0.0027 (order 4) against
        0.0083 (order 2) for the shipped PPO s2, 0.0023 against 0.0018 for the tuned
        LQR+ff.  Order 4 fits the force spectrum at the pendulum frequency to +1 %, order 2
        to -10 %.

    Notes
    -----
    One Gaussian per state: where the risk comes from the sea rather than from the state
    (Irregular under the tuned LQR+ff, truth 0.05-0.15 from a state at rest), the saturated
    closed loop has heavier tails than a Gaussian and the forecast is low (measured: mean
    0.032 against 0.076 on those states), though well ranked (AUC 0.88); where the state
    decides (a load swinging out), it agrees with the truth to 0.015.
    The event is checked at the control steps in the Monte Carlo truth; the Rice rate
    counts continuous-time crossings, so sway peaks between two steps 0.5 s apart count
    too (the sampled peak of an 11 s swing is within cos(0.57 x 0.25) = 0.99 of the true).
    """

    def __init__(self, env: Any, policy: Any, horizon: float, *, substeps: int = 1,
                 crossing: str = "rice", kernel: bool = True, sea_order: int = 4,
                 parallel: bool | None = None) -> None:
        task = event_task(env)
        if not hasattr(policy, "linearize"):
            raise TypeError("policy must have linearize(obs) -> (v, J) (LinearFeedback, "
                            f"TorchPolicy), got {type(policy).__name__}")
        self.task, self.policy = task, policy
        f = task.forcing
        self.sea_order = check_choice("sea_order", check_int("sea_order", sea_order, None),
                                      SEA_ORDERS)
        if f.noise in ("none", "white"):
            self.eps = check_model(task.params, f, None)
        else:  # the noise drives the sea's filter, not the mechanics
            self.eps = 0.0
        #: The sea's filter (:class:`~analysis.risk.sea_filter.SeaFilter`), None for white noise.
        self.sea = sea_filter(f, task.params, self.sea_order)
        m = 0 if self.sea is None else self.sea.order
        self._m = m
        self._sea = np.zeros((0, 2)) if self.sea is None else self.sea.packed()
        self._sea_cov = np.zeros((0, 0)) if self.sea is None else self.sea.stationary_covariance()
        self.horizon = check_real("horizon", horizon, 0.0, low_open=True)
        self.n_h = horizon_steps(task, horizon)
        self.substeps = check_int("substeps", substeps, 1)
        self.crossing = check_choice("crossing", crossing, ("rice", "peak"))
        self.kernel = bool(kernel)
        if parallel is not None and not isinstance(parallel, (bool, np.bool_)):
            raise TypeError(f"parallel must be None, True or False, got {parallel!r}")
        self.parallel = None if parallel is None else bool(parallel)
        self._p = pack_params(task.params)
        self._wave = np.array([f.wave_amplitude * f.k_r, f.wave_amplitude * f.k_i, f.omega,
                               f.total_mean_force(task.params)])
        n = task.n_mech
        self._n = n
        # the cubature runs over (z, u) and, with a sea filter, its force C . s
        self._rule = cubature_rule("unscented", n + 2 + (m > 0))
        # coordinates scaled by the reference scales (m, rad, m/s, rad/s), the largest
        # forces (N) and the sea force's standard deviation before the covariance's root
        # (1 N for a filtered sea of zero intensity, whose force stays exactly 0)
        extra = [] if m == 0 else [math.sqrt(self.sea.force_variance()) or 1.0]
        self._scale = np.concatenate([task.reference_scale,
                                      _force_scale(task.B_force), extra])
        self._col_a = task.alpha_col
        # the kernel's constants (closed_loop_run)
        self._obs_high = np.ascontiguousarray(task.obs_high[:n], dtype=np.float64)
        self._z_eq = np.ascontiguousarray(task.z_eq, dtype=np.float64)
        self._bf = np.ascontiguousarray(task.B_force, dtype=np.float64)
        self._limits = np.array([task.x_crit, task.alpha_crit if self._col_a >= 0 else 0.0,
                                 float(self._col_a)])

    def __repr__(self) -> str:
        sea = "white" if self.sea is None else self.sea.kind
        return (f"ClosedLoopLSL(horizon={self.horizon:g}, substeps={self.substeps}, "
                f"crossing={self.crossing!r}, sea={sea!r}, policy={self.policy!r})")

    def __call__(self, obs: Any) -> np.ndarray:
        """Risk (N,) of observations (N, obs_dim)."""
        return self.profile(obs)["risk"]

    def profile(self, obs: Any) -> dict[str, np.ndarray]:
        """The risk with its parts: ``risk``, ``peak`` (max_t p(t)), ``crossings``
        (Lambda), the mean path ``mean`` and standard deviations ``std`` (n_h + 1, N,
        n_mech) of the state at the control steps, and ``sea_force_std`` (n_h + 1, N), the
        standard deviation of the sea filter's force C . s (zeros for a white-noise sea)."""
        task = self.task
        obs = check_observations(task, obs)
        z0, phi = observations_to_states(task, obs)
        if self.kernel:
            return self._profile_kernel(z0, phi)
        big, n, m = obs.shape[0], self._n, self._m
        # the carried state x = (z, s): z known, s ~ N(0, P_s) independent of z
        mu = np.concatenate([z0, np.zeros((big, m))], axis=1)
        cov = np.zeros((big, n + m, n + m))
        cov[:, n:, n:] = self._sea_cov
        t = phi / task.omega
        t_c = task.control_interval
        h = t_c / self.substeps
        peak = self._start_outside(z0)
        lam = np.zeros(big)
        means, stds = [z0.copy()], [np.zeros_like(z0)]
        c_sea = self._sea[:, m + 1]

        def force_std(c: np.ndarray) -> np.ndarray:  # std of the sea force C . s
            return np.sqrt(np.maximum(np.einsum("a,nab,b->n", c_sea, c[:, n:, n:], c_sea), 0.0))

        sea_std = [force_std(cov)]
        _, rate_prev = self._masses(z0, cov[:, :n, :n])
        for _k in range(self.n_h):
            y_mu, y_cov = self._hold(mu, cov, t)
            for _j in range(self.substeps):
                y_mu, y_cov = self._rk4(y_mu, y_cov, t + _j * h, h)
            t = t + t_c
            p, rate = self._masses(y_mu[:, :n], y_cov[:, :n, :n])
            lam += 0.5 * t_c * (rate + rate_prev)
            rate_prev = rate
            keep = np.r_[0:n, n + 2:n + 2 + m]  # drop the held forces
            mu, cov = y_mu[:, keep], y_cov[:, keep][:, :, keep]
            if not (np.all(np.isfinite(mu)) and np.all(np.isfinite(cov))):
                raise FloatingPointError("ClosedLoopLSL: a Gaussian became non-finite")
            np.maximum(peak, p, out=peak)
            means.append(mu[:, :n].copy())
            stds.append(np.sqrt(np.maximum(np.einsum("nii->ni", cov[:, :n, :n]), 0.0)))
            sea_std.append(force_std(cov))
        return self._result(peak, lam, np.stack(means), np.stack(stds), np.stack(sea_std))

    def _result(self, peak: np.ndarray, lam: np.ndarray, means: np.ndarray, stds: np.ndarray,
                sea_std: np.ndarray) -> dict[str, np.ndarray]:
        rice = np.maximum(peak, 1.0 - np.exp(-lam))
        risk = rice if self.crossing == "rice" else peak
        return {"risk": np.clip(risk, 0.0, 1.0), "peak": peak, "crossings": lam,
                "mean": means, "std": stds, "sea_force_std": sea_std}

    def _profile_kernel(self, z0: np.ndarray, phi: np.ndarray) -> dict[str, np.ndarray]:
        """:meth:`profile` by :func:`~.closed_loop_kernels.closed_loop_run`: a linear
        feedback's whole horizon in one call, another policy's one control interval per
        call (linearized here, batched, at the means the kernel carries)."""
        task = self.task
        big, n, m, n_h = z0.shape[0], self._n, self._m, self.n_h
        mu = np.zeros((big, n + m))
        mu[:, :n] = z0
        cov = np.zeros((big, n + m, n + m))
        cov[:, n:, n:] = self._sea_cov
        t = np.array(phi / task.omega, dtype=np.float64)
        peak, lam, rate_prev = np.empty(big), np.empty(big), np.empty(big)
        means, stds = np.empty((n_h + 1, big, n)), np.empty((n_h + 1, big, n))
        sea_std = np.empty((n_h + 1, big))
        n_act = task.n_act
        # exactly linear (LinearFeedback's own linearize): no Python per interval
        if _one_call(self.policy):
            gains = np.ascontiguousarray(np.hstack([self.policy.K, self.policy.K_w]))
            if gains.shape != (n_act, n + 2):  # the kernel reads gains[n_act, n + 2]
                raise ValueError(f"policy: expected K ({n_act}, {n}) and K_w ({n_act}, 2) "
                                 f"for this env, got K {self.policy.K.shape} and K_w "
                                 f"{self.policy.K_w.shape}")
            ranges = [(0, n_h, np.empty((0, n_act)), np.empty((0, n_act, n)))]
        else:
            gains = np.empty((0, n + 2))
            ranges = ((k, k + 1, None, None) for k in range(n_h))
        for k0, k1, v, jac in ranges:
            if v is None:
                v, jac = self._linearized(mu[:, :n], t)
            run = self._kernel_for(big * (k1 - k0))
            bad = run(mu, cov, t, k0, k1, v, jac, gains, task.obs_index, self._obs_high,
                      task.omega, self._z_eq, self._bf, self._limits, task.control_interval,
                      task.control_interval / self.substeps, self.substeps, self._p,
                      self._wave, self.eps, self._sea, self._rule[0], self._rule[1],
                      self._scale, peak, lam, rate_prev, means, stds, sea_std)
            if bad >= 0:
                raise FloatingPointError(f"ClosedLoopLSL: the Gaussian of observation {bad} "
                                         "became non-finite")
        return self._result(peak, lam, means, stds, sea_std)

    def _kernel_for(self, work: int) -> Callable[..., int]:
        """The serial or the parallel build for a call of ``work`` observation-intervals."""
        if self.parallel is None:
            import numba

            par = numba.get_num_threads() > 1 and work >= PARALLEL_WORK
        else:
            par = self.parallel
        return closed_loop_run_parallel if par else closed_loop_run

    def _start_outside(self, z: np.ndarray) -> np.ndarray:
        task = self.task
        e = z - task.z_eq
        out = np.abs(e[:, 0]) > task.x_crit
        if self._col_a >= 0:
            out |= np.abs(e[:, self._col_a]) > task.alpha_crit
        return out.astype(np.float64)

    def _masses(self, mu: np.ndarray, cov: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(P(exceedance now), total Rice rate) of each Gaussian (X and alpha independent
        in the union: p = 1 - (1 - p_X)(1 - p_alpha))."""
        task = self.task
        n = self._n
        half = n // 2  # positions first, then velocities (kernel order)
        p_x, r_x = _level_terms(mu[:, 0] - task.z_eq[0], cov[:, 0, 0], mu[:, half],
                                cov[:, half, half], cov[:, 0, half], task.x_crit)
        if self._col_a < 0:
            return p_x, r_x
        a, av = self._col_a, self._col_a + half
        p_a, r_a = _level_terms(mu[:, a], cov[:, a, a], mu[:, av], cov[:, av, av],
                                cov[:, a, av], task.alpha_crit)
        return 1.0 - (1.0 - p_x) * (1.0 - p_a), r_x + r_a

    def _linearized(self, z: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The policy's (v (N, n_act), J (N, n_act, n_mech)) at the means z (N, n_mech) at
        times t, as C-contiguous float64 (the kernel's arguments)."""
        task = self.task
        v, jac = self.policy.linearize(policy_observations(task, z, t))
        v = np.ascontiguousarray(v, dtype=np.float64)
        jac = np.ascontiguousarray(jac, dtype=np.float64)
        big, n_act, n = z.shape[0], task.n_act, self._n
        if v.size != big * n_act or jac.size != big * n_act * n:
            raise ValueError(f"policy.linearize: expected v ({big}, {n_act}) and J ({big}, "
                             f"{n_act}, {n}) for this env, got v {v.shape} and J {jac.shape}")
        v, jac = v.reshape(big, n_act), jac.reshape(big, n_act, n)
        if not (np.all(np.isfinite(v)) and np.all(np.isfinite(jac))):
            raise PolicyOutputError("policy returned a non-finite action or Jacobian")
        return v, jac

    def _hold(self, mu: np.ndarray, cov: np.ndarray,
              t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The augmented Gaussian (z, u, s) of the carried one (z, s) at a control step: the
        policy linearized at the mean, its clip linearized statistically (module
        docstring); the policy sees z only."""
        task = self.task
        n, m = self._n, self._m
        v, jac_user = self._linearized(mu[:, :n], t)
        jac = np.zeros((mu.shape[0], task.n_act, n + m))  # d v / d (z, s), kernel order
        jac[:, :, task.obs_index] = jac_user
        pj = cov @ np.swapaxes(jac, 1, 2)  # Cov(z, v) (N, n, n_act)
        s2 = np.einsum("nai,nia->na", jac, pj)
        mean_a, var_a, gain = clip_moments(v, np.sqrt(np.maximum(s2, 0.0)))
        bf = task.B_force
        cov_za = pj * gain[:, None, :]  # Stein: Cov(z, sat v) = P(|v| < 1) Cov(z, v)
        g = jac * gain[:, :, None]
        cov_aa = g @ cov @ np.swapaxes(g, 1, 2)
        resid = np.maximum(var_a - np.einsum("naa->na", cov_aa), 0.0)
        cov_aa = cov_aa + resid[:, :, None] * np.eye(task.n_act)
        y_mu = np.concatenate([mu[:, :n], mean_a @ bf.T, mu[:, n:]], axis=1)
        x = np.r_[0:n, n + 2:n + 2 + m]  # (z, s) inside y
        y_cov = np.zeros((mu.shape[0], n + 2 + m, n + 2 + m))
        y_cov[:, x[:, None], x[None, :]] = cov
        cross = cov_za @ bf.T  # Cov((z, s), u)
        y_cov[:, x, n:n + 2] = cross
        y_cov[:, n:n + 2, x] = np.swapaxes(cross, 1, 2)
        y_cov[:, n:n + 2, n:n + 2] = bf @ cov_aa @ bf.T
        return y_mu, y_cov

    def _rates(self, y_mu: np.ndarray, y_cov: np.ndarray,
               t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """d mu/dt, dP/dt of the augmented Gaussians y = (z, u, s) (u' = 0; white noise on
        the surge force, or the sea's filter; the cubature over (z, u, C . s), as the
        kernel's)."""
        task = self.task
        n, m = self._n, self._m
        big, d = y_mu.shape
        nodes, wts = self._rule
        r = nodes.shape[1]
        tmat = np.zeros((r, d))  # (z, u, C . s) = T y
        tmat[:n + 2, :n + 2] = np.eye(n + 2)
        if m:
            f_sea, g_sea, c_sea = self._sea[:, :m], self._sea[:, m], self._sea[:, m + 1]
            tmat[n + 2, n + 2:] = c_sea
        root = _psd_root(tmat @ y_cov @ tmat.T, self._scale)
        pts = (y_mu @ tmat.T)[:, None, :] + nodes @ np.swapaxes(root, 1, 2)  # (N, q, r)
        q = nodes.shape[0]
        flat = pts.reshape(-1, r)
        force = np.repeat(_wave(task, t), q)
        if m:
            force = force + flat[:, n + 2]
        z, u = np.ascontiguousarray(flat[:, :n]), np.ascontiguousarray(flat[:, n:n + 2])
        f = rhs(task.params, z, force, u).reshape(big, -1, n)
        jz, bmat = jacobian(task.params, z, force, u)
        dmu = np.zeros((big, d))
        dmu[:, :n] = wts @ f  # (N, n): the weights contract the cubature axis
        a = np.zeros((big, d, d))
        a[:, :n, :n] = np.tensordot(wts, jz.reshape(big, q, n, n), axes=([0], [1]))
        a[:, :n, n:n + 2] = np.tensordot(wts, bmat[:, :, 1:].reshape(big, q, n, 2),
                                         axes=([0], [1]))
        gvec = bmat[:, :, 0].reshape(big, q, n)
        ggt = np.zeros((big, d, d))
        ggt[:, :n, :n] = self.eps**2 * (np.swapaxes(gvec, 1, 2) * wts) @ gvec
        if m:
            a[:, :n, n + 2:] = (wts @ gvec)[:, :, None] * c_sea[None, None, :]
            a[:, n + 2:, n + 2:] = f_sea
            ggt[:, n + 2:, n + 2:] = np.outer(g_sea, g_sea)
            dmu[:, n + 2:] = y_mu[:, n + 2:] @ f_sea.T
        pa = a @ y_cov
        return dmu, pa + np.swapaxes(pa, 1, 2) + ggt

    def _rk4(self, mu: np.ndarray, cov: np.ndarray, t: np.ndarray,
             h: float) -> tuple[np.ndarray, np.ndarray]:
        k1m, k1p = self._rates(mu, cov, t)
        k2m, k2p = self._rates(mu + 0.5 * h * k1m, cov + 0.5 * h * k1p, t + 0.5 * h)
        k3m, k3p = self._rates(mu + 0.5 * h * k2m, cov + 0.5 * h * k2p, t + 0.5 * h)
        k4m, k4p = self._rates(mu + h * k3m, cov + h * k3p, t + h)
        return (mu + h / 6.0 * (k1m + 2 * k2m + 2 * k3m + k4m),
                cov + h / 6.0 * (k1p + 2 * k2p + 2 * k3p + k4p))


def _one_call(policy: Any) -> bool:
    """Whether the kernel may run the policy's whole horizon from its gains: a
    :class:`LinearFeedback` whose linearization and pre-clip action are the class's own (a
    subclass or an instance overriding either is linearized per control step)."""
    own = vars(policy) if hasattr(policy, "__dict__") else {}
    return (isinstance(policy, LinearFeedback)
            and type(policy).linearize is LinearFeedback.linearize
            and type(policy).pre_clip is LinearFeedback.pre_clip
            and "linearize" not in own and "pre_clip" not in own)


def _psd_root(cov: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """S (N, d, d) with S S^T = cov (N, d, d): the lower Cholesky factor of the symmetrized
    matrix in scaled coordinates, zero columns where it is singular (the held forces make
    it so) -- :func:`analysis.lsl._kernels.chol_psd`, the kernel's rule."""
    inv = 1.0 / scale
    c = cov * inv[:, None] * inv[None, :]
    c = 0.5 * (c + np.swapaxes(c, 1, 2))
    out = np.zeros_like(c)
    for k in range(c.shape[0]):
        chol_psd(np.ascontiguousarray(c[k]), out[k])
    return out * scale[:, None]


def _wave(task: Any, t: np.ndarray) -> np.ndarray:
    """f_e(t) (N,) at the times t (N,): the harmonic force plus every constant force of the
    sea (the regular wave's drift and a JONSWAP sea's, ``total_mean_force``)."""
    f = task.forcing
    return (np.asarray(f.harmonic_force(np.asarray(t)), dtype=np.float64)
            + f.total_mean_force(task.params))


def _force_scale(b_force: np.ndarray) -> np.ndarray:
    """The largest force of each actuator channel (u_T, u_L), N; 1 N for a channel no action
    reaches (the barge's tagline), whose held force stays exactly 0."""
    s = np.max(np.abs(b_force), axis=1)
    return np.where(s > 0.0, s, 1.0)
