"""Local statistical linearization: Gaussian-mixture propagation of the state density.

The density of the state z (barge: [X, X'], crane: [X, alpha, X', alpha']) is a mixture
p(z, t) = sum_i w_i N(z; mu_i, P_i) (:class:`analysis.lsl.mixture.GaussianMixture`).  Each
component follows the Gaussian moment equations of dz = f(z, t) dt + g(z) eps dW
(``../shared/MODEL.md`` sections 3 and 6):

.. math::

    \\dot\\mu_i = E_i[f], \\qquad
    \\dot P_i = A_i P_i + P_i A_i^T + \\varepsilon^2 E_i[g g^T], \\qquad
    A_i = E_i[\\partial f/\\partial z]

with E_i the expectation over N(mu_i, P_i), g = df/df_e (the first column of the core's
:func:`offshore_gym.models.jacobian` B: constant [0, 1/m] for the barge, a function of alpha
for the crane) and the project's convention E[xi(t) xi(t + tau)] = delta(tau): the force
noise is eps dW.  f contains the harmonic wave force
f_e(t) = A (k_r cos Omega t + k_i sin Omega t) + A^2 p_d.  By Stein's lemma
E_i[f (z - mu_i)^T] = A_i P_i, so these are the exact moment equations of the component
under the Gaussian closure; for a linear system they are exact.

Expectations (:attr:`LSLOptions.expectation`): see :mod:`analysis.lsl.moments`.

Time stepping: classical RK4 on (mu_i, P_i) with the fixed step :attr:`LSLOptions.dt`
(default T_w / 64, the simulator's step).  After every step each P_i is symmetrized; if it is
not positive definite (a failed Cholesky factorization) its eigenvalues are clipped at
``spd_floor`` times the largest, and the repair is counted in :attr:`LSLResult.stats`.
Accuracy: at the crane's operating point (swing up to 0.5 rad) halving the default step
changes the means after three wave periods by < 1e-5 and the variances by < 3e-4 relative
(measured 2.4e-6 and 9e-5; tests/test_lsl.py checks the bounds).  For RK4 the error of the
coarse step is 16/15 of that change, so a tolerance tol is met by the largest dt at which
a halving changes the results by less than tol (each halving divides the error by 16).
The single-Gaussian kernel of :func:`analysis.lsl.risk.lsl_risk` has no
positive-definiteness repair (its factorization tolerates a singular P; over short
horizons none is needed).
A deterministic start (P = 0, a Dirac) is supported: the covariance grows from zero under
the noise; the first RK4 stages are then singular or indefinite at rounding level, which
the closed-form expectations (sign(0) = 0 limits) and the cubature's factorization
(:func:`analysis.lsl._kernels.chol_psd`, entries clamped to the row's variance) handle; for
the crane the first step typically counts one repair (an eigenvalue ~ -1e-9 of the largest
floored).  Tests: the linear barge from P = 0 matches the exact Lyapunov transient, and
the nonlinear models from P = 0 are the limit of N(mu, delta I) as delta -> 0.

Adaptation after every step: a component whose spread s = largest eigenvalue of
D^-1 P_i D^-1 (D = diag of the per-coordinate scales, :func:`default_scales`) exceeds
``split_limit`` is split along that principal axis (:func:`analysis.lsl.mixture.split_component`);
then the cheapest pair is merged while its cost is below ``merge_tol`` and the merged
component would not split again at once; at the cap (``max_components``) one more split is
allowed and the cheapest pairs are then merged until the count is back within the cap
(further over-wide components wait, counted as ``refused_splits``); finally weights below
``prune_weight`` are dropped (renormalizing).  Weights stay fixed between these operations.

Weight updates (:attr:`LSLOptions.weight_update`, :mod:`analysis.lsl.weights`): after
each adaptation the weights can be re-chosen to minimise the Fokker-Planck residual
(Terejanu et al. 2008) or moved by its Galerkin projection; off by default.

Stationarity (:attr:`LSLOptions.stationary`, on by default).  Every component of an
autonomous white-noise problem tends to the same Gaussian-closure fixed point whatever
the weights, so the propagated mixture collapses back to one Gaussian and the split/merge
turnover at the cap only churns: measured on the hardening Duffing oscillator of
benchmarks/bench_lsl.py --part duffing (exact var X; single Gaussian -7.20 %, tail
P(|X| > b_1e-3) x4.83), with the switch off the error of var X is -1.8 / -3.3 / -4.5 / -5.2
/ -6.85 % at caps 4 / 8 / 16 / 32 / 64 (it grows with the budget; after 60 s all 64
components sit within 0.15 of the origin with covariances within 3 % of P*), and neither weight
update cures it.  For an autonomous nonlinear problem the propagation therefore watches a
single Gaussian propagated alongside from the initial moments; once it is within
``stationary_tol`` of the closure's fixed point, the mixture is replaced by the stationary
mixture of :func:`analysis.lsl.stationary.stationary_mixture` (fixed components on a lattice
along the nonlinear coordinates, weights from the stationary Fokker-Planck equation with
the stationary moment equations as constraints) and held: it does not move, being
stationary.  Measured with the default options (cap 64): var X +0.00 %, var X' -0.00 %,
tail x1.00 at b_1e-3 and b_1e-4; caps 4 / 8 / 16 / 32 give -6.4 / -3.4 / -0.02 / -0.00 %
(benchmarks/bench_lsl.py --part duffing).  Problems with a wave (harmonic forcing) are not
affected; there, at the cap, the turnover also limits transient accuracy (see
benchmarks/bench_lsl.py).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from analysis.lsl.mixture import (
    GaussianMixture,
    merge_costs,
    merge_pair,
    nearest_spd,
    prune,
    split_component,
)
from analysis.lsl.moments import cubature_rule, moment_rates, wave_force
from analysis.lsl.stationary import (
    closure_distance,
    closure_fixed_point,
    nonlinear_coordinates,
    relaxation,
    stationary_mixture,
)
from analysis.lsl.weights import (
    fokker_planck_residual_matrix,
    fokker_planck_weights,
    galerkin_weight_rates,
)
from offshore_gym.forcing import WaveForcing
from offshore_gym.params import BargeParams
from offshore_gym.spec import spec_of
from offshore_gym.validators import check_choice, check_int, check_real, is_real

__all__ = [
    "EXPECTATIONS",
    "LSLOptions",
    "LSLResult",
    "default_scales",
    "propagate",
]

EXPECTATIONS = ("auto", "closed_form", "gauss_hermite", "unscented")


@dataclass(frozen=True)
class LSLOptions:
    """Options of :func:`propagate`.

    Parameters
    ----------
    dt : float or None
        RK4 step, s; None gives T_w / 64 (the horizon is covered by whole steps: dt is
        shortened to horizon / ceil(horizon / dt)).
    expectation : {"auto", "closed_form", "gauss_hermite", "unscented"}
        How E_i[.] is computed; "auto" is closed form for the barge and Gauss-Hermite for
        the crane.
    gh_order : int
        Gauss-Hermite points per coordinate (>= 2).
    split_limit : float
        Split a component when the largest eigenvalue of D^-1 P D^-1 exceeds it, D the
        per-coordinate scales: the default 0.01 keeps every component within
        sigma = 0.1 scale along its widest axis, so that f is nearly linear over +-3 sigma.
        ``math.inf`` disables splitting.
    split_scales : tuple of float or None
        The scales D (one per state coordinate, in its units); None gives
        :func:`default_scales`.
    split_rule : {"moment", "demars"}
        :data:`analysis.lsl.mixture.SPLIT_RULES`.
    merge : {"runnalls", "mahalanobis"} or None
        Merge criterion (None: never merge).
    merge_tol : float
        Merge the cheapest pair while its cost (Runnalls cost, or squared Mahalanobis
        distance between the means) is below this.
    prune_weight : float
        Drop components lighter than this (then renormalize).
    max_components : int
        Cap of the component count.
    spd_floor : float
        Eigenvalue floor (relative to the largest) of the positive-definiteness repair.
    weight_update : {None, "fokker_planck", "galerkin"}
        After every adaptation, re-choose the weights (:mod:`analysis.lsl.weights`):
        ``"fokker_planck"`` minimises the integral square of the Fokker-Planck residual on
        the simplex (Terejanu et al. 2008, a quadratic program); ``"galerkin"`` integrates
        dw/dt, the least-squares projection of the Fokker-Planck equation on the
        components (the dt -> 0 limit of their integral-square-error update).  None (the
        default) keeps the weights fixed between splits and merges.  Measured on the
        stationary Duffing oscillator (benchmarks/bench_lsl.py --duffing) neither scheme
        beats fixed weights at equal budget, hence the default.
    weight_every : int
        Update the weights every this many steps.
    weight_order : int
        Gauss-Hermite nodes per coordinate of the residual's cubature.
    stationary : bool
        For an autonomous nonlinear problem (white noise with eps > 0, no wave:
        ``forcing.wave_amplitude == 0``, constant control), once the mixture has relaxed
        (:func:`analysis.lsl.stationary.relaxation` below ``stationary_tol``), replace it by
        the stationary mixture of :func:`analysis.lsl.stationary.stationary_mixture`
        (``max_components`` components at most) and hold it for the rest of the horizon.
        Under the local statistical linearization every component relaxes to the same
        Gaussian-closure fixed point, so without this the stationary mixture is one
        Gaussian again (module docstring).  Linear problems are never switched (the
        propagation is exact for them).
    stationary_tol : float
        Relative deviation from stationarity at which the switch happens.
    stationary_span, stationary_width : float
        Lattice of the stationary mixture: half-width in whitened units, and component
        standard deviation per node spacing (chosen by measurement, see
        :mod:`analysis.lsl.stationary`).
    """

    dt: float | None = None
    expectation: str = "auto"
    gh_order: int = 3
    split_limit: float = 0.01
    split_scales: tuple[float, ...] | None = None
    split_rule: str = "moment"
    merge: str | None = "runnalls"
    merge_tol: float = 1e-4
    prune_weight: float = 1e-6
    max_components: int = 64
    spd_floor: float = 1e-12
    weight_update: str | None = None
    weight_every: int = 1
    weight_order: int = 3
    stationary: bool = True
    stationary_tol: float = 0.01
    stationary_span: float = 3.5
    stationary_width: float = 1.0

    def __post_init__(self) -> None:
        if self.dt is not None:
            check_real("LSLOptions.dt", self.dt, 0.0, low_open=True)
        check_choice("LSLOptions.expectation", self.expectation, EXPECTATIONS)
        object.__setattr__(self, "gh_order", check_int("LSLOptions.gh_order", self.gh_order, 2))
        if not (is_real(self.split_limit) and self.split_limit > 0):  # inf: never split
            raise ValueError(f"LSLOptions.split_limit must be positive, got {self.split_limit!r}")
        if self.split_scales is not None:
            sc = tuple(float(s) for s in self.split_scales)
            for v in sc:
                check_real("LSLOptions.split_scales", v, 0.0, low_open=True)
            object.__setattr__(self, "split_scales", sc)
        check_choice("LSLOptions.split_rule", self.split_rule, ("moment", "demars"))
        check_choice("LSLOptions.merge", self.merge, (None, "runnalls", "mahalanobis"))
        for name in ("merge_tol", "prune_weight", "spd_floor"):
            check_real(f"LSLOptions.{name}", getattr(self, name), 0.0)
        object.__setattr__(self, "max_components",
                           check_int("LSLOptions.max_components", self.max_components))
        check_choice("LSLOptions.weight_update", self.weight_update,
                     (None, "fokker_planck", "galerkin"))
        object.__setattr__(self, "weight_every",
                           check_int("LSLOptions.weight_every", self.weight_every))
        object.__setattr__(self, "weight_order",
                           check_int("LSLOptions.weight_order", self.weight_order, 2))
        if not isinstance(self.stationary, bool):
            raise TypeError(f"LSLOptions.stationary must be a bool, got {self.stationary!r}")
        check_real("LSLOptions.stationary_tol", self.stationary_tol, 0.0, low_open=True)
        check_real("LSLOptions.stationary_span", self.stationary_span, 0.0, low_open=True)
        check_real("LSLOptions.stationary_width", self.stationary_width, 0.0, low_open=True)


def default_scales(params: BargeParams) -> np.ndarray:
    """Per-coordinate lengths over which f departs from linear (the split scales D).

    X: the smaller of sqrt(c1 / (3 c3)) (where the cubic stiffness equals the linear one)
    and c1 / (2 |c2|); X': the smaller of omega_0 times the X scale and b_x / (2 D) (where
    the drag's slope equals the radiation damping); crane: alpha 1 rad (sin alpha departs
    from alpha by 17 % there) and alpha' sqrt(g / l) rad/s.  A coordinate with no
    nonlinearity gets 1000 m (or omega_0 times it).
    """
    lx = 1000.0
    if params.c3 > 0:
        lx = min(lx, math.sqrt(params.c1 / (3.0 * params.c3)))
    if params.c2 != 0:
        lx = min(lx, params.c1 / (2.0 * abs(params.c2)))
    lv = params.natural_frequency * lx
    if params.drag_factor > 0 and params.radiation_damping > 0:
        lv = min(lv, params.radiation_damping / (2.0 * params.drag_factor))
    if spec_of(params).is_crane:
        return np.array([lx, 1.0, lv, math.sqrt(params.gravity / params.rope_length)])
    return np.array([lx, lv])


# --- the result -------------------------------------------------------------------------------
@dataclass
class LSLResult:
    """What :func:`propagate` returns.

    Attributes
    ----------
    times : array (n_rec,)
        Recording times, s.
    mixtures : list of GaussianMixture
        The density at each recording time.
    stats : dict
        Counts ``splits``, ``refused_splits`` (cap reached), ``merges``, ``pruned``,
        ``repairs`` (positive-definiteness repairs), ``weight_updates``, and ``dt``,
        ``n_steps``; ``stationary_time`` (s, NaN if the mixture was not switched to the
        stationary mixture, :attr:`LSLOptions.stationary`), ``stationary_components`` and
        ``stationary_accepted`` (False: the fit was rejected and the Gaussian closure held).
    completed : bool
        False if interrupted (KeyboardInterrupt): the lists hold what was reached.
    """

    times: np.ndarray
    mixtures: list[GaussianMixture]
    stats: dict[str, float] = field(default_factory=dict)
    completed: bool = True

    def density(self, i: int, dims: Sequence[int], grids: Sequence[np.ndarray]) -> np.ndarray:
        """Marginal density of ``dims`` on the grid ``grids`` at recording index i."""
        return self.mixtures[i].pdf_grid(dims, grids)

    def average_density(self, dims: Sequence[int], grids: Sequence[np.ndarray],
                        t_lo: float | None = None, t_hi: float | None = None) -> np.ndarray:
        """Time average of the marginal density over the recordings with t_lo <= t <= t_hi
        (the paper's "mean distribution averaged over three periods", Figs. 7-8)."""
        lo = self.times[0] if t_lo is None else t_lo
        hi = self.times[-1] if t_hi is None else t_hi
        sel = np.nonzero((self.times >= lo - 1e-9) & (self.times <= hi + 1e-9))[0]
        if sel.size == 0:
            raise ValueError(f"no recording time in [{lo}, {hi}] (times {self.times[0]}.."
                             f"{self.times[-1]})")
        return sum(self.density(int(i), dims, grids) for i in sel) / sel.size

    def density_max_path(self, dims: Sequence[int]) -> np.ndarray:
        """Location of the maximum of the marginal density of ``dims`` at every recording
        time, (n_rec, len(dims)) (the paper's Fig. 9)."""
        from analysis.lsl.mixture import mode

        return np.array([mode(m.marginal(dims)) for m in self.mixtures])

    def tail_mass(self, dim: int, threshold: float, center: float = 0.0) -> np.ndarray:
        """P(|z_dim(t) - center| > threshold) at every recording time (exact per component)."""
        return np.array([m.tail_mass(dim, threshold, center) for m in self.mixtures])

    def means(self) -> np.ndarray:
        """Mixture mean at every recording time, (n_rec, n)."""
        return np.array([m.mean() for m in self.mixtures])

    def covariances(self) -> np.ndarray:
        """Mixture covariance at every recording time, (n_rec, n, n)."""
        return np.array([m.covariance() for m in self.mixtures])


# --- propagation -------------------------------------------------------------------------------
def check_model(params: BargeParams, forcing: WaveForcing, eps: float | None) -> float:
    """Validate params and forcing (noise 'none' or 'white'); the noise intensity eps."""
    spec_of(params)  # TypeError unless BargeParams or CraneParams
    if not isinstance(forcing, WaveForcing):
        raise TypeError(f"forcing must be a WaveForcing, got {type(forcing).__name__}")
    if forcing.noise not in ("none", "white"):
        raise ValueError(f"LSL handles forcing.noise 'none' or 'white', got {forcing.noise!r} "
                         "(the filtered and JONSWAP seas are not white noise)")
    if eps is None:
        return forcing.epsilon  # the simulator's intensity, whatever defines it
    return check_real("eps", eps, 0.0)


def control_vector(u: object) -> np.ndarray:
    """A constant control (u_T, u_L) as a finite (2,) array."""
    arr = np.asarray(u, dtype=np.float64)
    if arr.shape != (2,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"u must be a finite (u_T, u_L) pair of shape (2,), got {arr.shape}")
    return arr


def _resolve_expectation(params: BargeParams, expectation: str) -> str:
    if expectation == "auto":
        return "gauss_hermite" if spec_of(params).is_crane else "closed_form"
    return expectation


def n_rk4_steps(forcing: WaveForcing, horizon: float, dt: float | None) -> tuple[int, float]:
    """(number of steps, step) covering ``horizon`` with steps <= dt (default T_w / 64)."""
    horizon = check_real("horizon", horizon, 0.0, low_open=True)
    h = forcing.wave_period / 64.0 if dt is None else dt
    n = max(1, math.ceil(horizon / h - 1e-9))
    return n, horizon / n


def propagate(params: BargeParams, forcing: WaveForcing, initial: GaussianMixture, t0: float,
              horizon: float, options: LSLOptions | None = None, *, eps: float | None = None,
              u: np.ndarray | None = None, record_every: int = 1) -> LSLResult:
    """Propagate a Gaussian mixture density from t0 to t0 + horizon.

    Parameters
    ----------
    params : BargeParams or CraneParams
    forcing : WaveForcing
        noise "none" or "white"; the harmonic part and the drift enter f.
    initial : GaussianMixture
        Density at t0 (dimension 2 for the barge, 4 for the crane).
    t0, horizon : float
        Start time and duration, s.
    options : LSLOptions, optional
    eps : float, optional
        White-noise intensity (N s^1/2) overriding ``forcing.epsilon`` (which is tied to
        the harmonic amplitude): e.g. pure white noise with wave_amplitude = 0.
    u : array (2,), optional
        Constant control (u_T, u_L), N.
    record_every : int
        Record the mixture every this many steps (and at the end).

    Returns
    -------
    LSLResult
    """
    opt = LSLOptions() if options is None else options
    if not isinstance(opt, LSLOptions):
        raise TypeError(f"options must be LSLOptions, got {type(opt).__name__}")
    eps = check_model(params, forcing, eps)
    n_state = spec_of(params).n_state
    if not isinstance(initial, GaussianMixture) or initial.dim != n_state:
        raise ValueError(f"initial must be a GaussianMixture of dimension {n_state}")
    record_every = check_int("record_every", record_every)
    expectation = _resolve_expectation(params, opt.expectation)
    rule = None if expectation == "closed_form" else cubature_rule(expectation, n_state,
                                                                   opt.gh_order)
    if expectation == "closed_form" and spec_of(params).is_crane:
        raise ValueError("expectation='closed_form' is for the barge (BargeParams) only")
    scales = default_scales(params) if opt.split_scales is None else np.array(opt.split_scales)
    if scales.shape != (n_state,):
        raise ValueError(f"split_scales must have {n_state} entries, got {scales.shape[0]}")
    uu = None if u is None else control_vector(u)
    n_steps, dt = n_rk4_steps(forcing, horizon, opt.dt)
    stats = {"splits": 0, "refused_splits": 0, "merges": 0, "pruned": 0, "repairs": 0,
             "weight_updates": 0, "dt": dt, "n_steps": n_steps}
    mix = _adapt(initial, scales, opt, stats)
    times, mixtures = [t0], [mix]

    def rates(mu, cov, t):
        return moment_rates(params, mu, cov, wave_force(forcing, t), eps, expectation, rule, uu)

    # the switch to the stationary mixture (LSLOptions.stationary): autonomous nonlinear
    # problems only; a single Gaussian from the initial moments (the Gaussian closure) is
    # propagated alongside, and the switch comes when it is within stationary_tol of its
    # fixed point, or at once if the initial mixture's moments do not move (relaxation
    # below stationary_tol^2: a restart from a stationary mixture, whose moment rates are
    # zero by construction -- measured <= 1.2e-6 for the Duffing oscillator)
    stats.update(stationary_time=math.nan, stationary_components=0, stationary_accepted=False)
    tracker = _closure_tracker(params, mix, eps, expectation, rule, uu, opt, forcing)
    held = False
    completed = True
    try:
        for step in range(n_steps):
            t = t0 + step * dt
            mu, cov = mix.means, mix.covs
            if held:
                if (step + 1) % record_every == 0 or step + 1 == n_steps:
                    times.append(t0 + (step + 1) * dt)
                    mixtures.append(mix)
                continue
            k1m, k1p = rates(mu, cov, t)
            if tracker is not None and (
                    (step == 0 and relaxation(params, mix, k1m, k1p, 0.0, uu)
                     < opt.stationary_tol**2)
                    or closure_distance(*tracker) < opt.stationary_tol):
                held, mix = _switch_to_stationary(params, mix, eps, expectation, rule, uu, opt,
                                                  stats, t)
                tracker = None
                if held:
                    if (step + 1) % record_every == 0 or step + 1 == n_steps:
                        times.append(t0 + (step + 1) * dt)
                        mixtures.append(mix)
                    continue
            if tracker is not None:
                tracker = _step_tracker(tracker, rates, t, dt)
            k2m, k2p = rates(mu + 0.5 * dt * k1m, cov + 0.5 * dt * k1p, t + 0.5 * dt)
            k3m, k3p = rates(mu + 0.5 * dt * k2m, cov + 0.5 * dt * k2p, t + 0.5 * dt)
            k4m, k4p = rates(mu + dt * k3m, cov + dt * k3p, t + dt)
            mu = mu + dt / 6.0 * (k1m + 2.0 * k2m + 2.0 * k3m + k4m)
            cov = cov + dt / 6.0 * (k1p + 2.0 * k2p + 2.0 * k3p + k4p)
            cov = _ensure_spd(cov, opt.spd_floor, stats)
            if not (np.all(np.isfinite(mu)) and np.all(np.isfinite(cov))):
                raise FloatingPointError(f"the mixture became non-finite at t={t + dt:.6g} s")
            mix = _adapt(GaussianMixture._trusted(mix.weights, mu, cov), scales, opt, stats)
            if (opt.weight_update is not None and mix.n_components > 1
                    and (step + 1) % opt.weight_every == 0):
                mix = _update_weights(params, mix, rates, wave_force(forcing, t + dt), t + dt,
                                      dt * opt.weight_every, eps, uu, opt, stats)
            if (step + 1) % record_every == 0 or step + 1 == n_steps:
                times.append(t0 + (step + 1) * dt)
                mixtures.append(mix)
    except KeyboardInterrupt:
        completed = False
    return LSLResult(np.array(times), mixtures, stats, completed)


def _closure_tracker(params, mix, eps, expectation, rule, u, opt, forcing):
    """(mean, cov, m*, P*) of the single Gaussian watched for the switch to the stationary
    mixture, or None if there is no switch (option off, not autonomous, linear, no fixed
    point)."""
    if not (opt.stationary and forcing.wave_amplitude == 0.0 and eps > 0.0):
        return None
    m, c = mix.mean(), mix.covariance()
    try:
        m_star, p_star = closure_fixed_point(params, m, c + 1e-12 * np.trace(c) * np.eye(m.size),
                                             0.0, eps, expectation, rule, u)
    except ValueError:
        return None
    if not nonlinear_coordinates(params, m_star, p_star, 0.0, u):
        return None  # linear: the propagation is exact, nothing to replace
    return m, c, m_star, p_star


def _step_tracker(tracker, rates, t, dt):
    """One RK4 step of the watched Gaussian's moment equations."""
    m, c, m_star, p_star = tracker
    mu, cov = m[None], c[None]
    k1m, k1p = rates(mu, cov, t)
    k2m, k2p = rates(mu + 0.5 * dt * k1m, cov + 0.5 * dt * k1p, t + 0.5 * dt)
    k3m, k3p = rates(mu + 0.5 * dt * k2m, cov + 0.5 * dt * k2p, t + 0.5 * dt)
    k4m, k4p = rates(mu + dt * k3m, cov + dt * k3p, t + dt)
    mu = mu + dt / 6.0 * (k1m + 2.0 * k2m + 2.0 * k3m + k4m)
    cov = cov + dt / 6.0 * (k1p + 2.0 * k2p + 2.0 * k3p + k4p)
    return mu[0], 0.5 * (cov[0] + cov[0].T), m_star, p_star


def _switch_to_stationary(params, mix, eps, expectation, rule, u, opt, stats, t
                          ) -> tuple[bool, GaussianMixture]:
    """(held, mixture): the stationary mixture (:mod:`analysis.lsl.stationary`), or the
    mixture unchanged if the closure's fixed point is not found."""
    try:
        st = stationary_mixture(params, mix.mean(), mix.covariance(), eps,
                                budget=opt.max_components, expectation=expectation, rule=rule,
                                u=u, span=opt.stationary_span, width=opt.stationary_width)
    except ValueError:
        return False, mix
    stats.update(stationary_time=t, stationary_components=st.mixture.n_components,
                 stationary_accepted=st.accepted)
    return True, st.mixture


def _update_weights(params, mix, rates, force, t, h, eps, u, opt, stats) -> GaussianMixture:
    """Fokker-Planck weight update (:mod:`analysis.lsl.weights`), then pruning."""
    dmu, dcov = rates(mix.means, mix.covs, t)
    e, basis = fokker_planck_residual_matrix(params, mix, dmu, dcov, force, eps, u,
                                             opt.weight_order)
    if opt.weight_update == "fokker_planck":
        w = fokker_planck_weights(e, mix.weights, basis)
    else:  # "galerkin": w += h dw/dt, h the time since the last update
        w = mix.weights + h * galerkin_weight_rates(e, basis, mix.weights)
        w = np.maximum(w, 0.0)
        w = w / w.sum()
    stats["weight_updates"] += 1
    mix = GaussianMixture._trusted(w, mix.means, mix.covs)
    if opt.prune_weight > 0:
        mix, n_drop = prune(mix, opt.prune_weight)
        stats["pruned"] += n_drop
    return mix


def _ensure_spd(cov: np.ndarray, floor: float, stats: dict) -> np.ndarray:
    """Symmetrize; clip the eigenvalues of a matrix that fails Cholesky at ``floor`` times
    the largest.  Only matrices with an eigenvalue below -1e-9 times the largest (lost
    definiteness, not the rounding of a nearly singular P such as the first steps from
    P = 0) count as repairs."""
    cov = 0.5 * (cov + np.swapaxes(cov, 1, 2))
    try:
        np.linalg.cholesky(cov)
        return cov
    except np.linalg.LinAlgError:
        lam = np.linalg.eigvalsh(cov)
        stats["repairs"] += int(np.count_nonzero(lam[:, 0] < -1e-9 * lam[:, -1]))
        return nearest_spd(cov, floor)[0]


def _adapt(mix: GaussianMixture, scales: np.ndarray, opt: LSLOptions,
           stats: dict) -> GaussianMixture:
    """Split the over-wide components, merge close pairs, prune tiny weights.

    Splits may take the count up to ``max_components + 2``; merging then (i) merges the
    cheapest pair while its cost is below ``merge_tol`` and the merged component would not
    be split again at once, and (ii) merges the cheapest pairs (preferring those that would
    not split again) until the count is back within ``max_components``.
    """
    if math.isfinite(opt.split_limit):
        while True:
            lam, _ = mix.scaled_spread(scales)
            over = np.nonzero(lam > opt.split_limit)[0]
            if over.size == 0:
                break
            if mix.n_components > opt.max_components:
                stats["refused_splits"] += int(over.size)
                break
            mix = split_component(mix, int(over[np.argmax(lam[over])]), scales, opt.split_rule)
            stats["splits"] += 1
    criterion = opt.merge or "runnalls"
    inv_s = 1.0 / scales
    while mix.n_components > 1:
        over_cap = mix.n_components > opt.max_components
        pairs, cost, merged_cov = merge_costs(mix, criterion, return_covs=True)
        order = np.argsort(cost)
        if not over_cap and (opt.merge is None or cost[order[0]] >= opt.merge_tol):
            break
        pick = -1
        for idx in order[:64]:  # cheapest first; skip merges that would split again at once
            if not over_cap and cost[idx] >= opt.merge_tol:
                break
            spread = np.linalg.eigvalsh(merged_cov[idx] * inv_s[:, None] * inv_s[None, :])[-1]
            if spread <= opt.split_limit:
                pick = int(idx)
                break
        if pick < 0:
            if not over_cap:
                break
            pick = int(order[0])
        mix = merge_pair(mix, int(pairs[pick, 0]), int(pairs[pick, 1]))
        stats["merges"] += 1
    if opt.prune_weight > 0:
        mix, n_drop = prune(mix, opt.prune_weight)
        stats["pruned"] += n_drop
    return mix
