r"""The stationary density of an autonomous problem as a Gaussian mixture with fixed components.

Why a separate construction.  Under the local statistical linearization every component
follows its own Gaussian moment equations (:mod:`analysis.lsl.propagate`).  For an
autonomous problem (white noise, no harmonic wave force, constant control) these equations
have one stable fixed point (m*, P*), the Gaussian closure (equivalent linearization), and
every component relaxes to it whatever its start: with the weights fixed between splits
and merges the mixture collapses back to one Gaussian at stationarity, and the split/merge
turnover at the component cap only churns (measured on the Duffing oscillator of
benchmarks/bench_lsl.py --part duffing: after 60 s all 64 components sit within 0.15 of
the origin, their covariances within 3 % of P*).  A mixture can be stationary only if its
components do not move, so the stationary density is built with components at fixed
locations and weights from the stationary Fokker-Planck equation (Terejanu, Singla, Singh
and Scott, J. Guid. Control Dyn. 31(6), 2008: their weight-update problem with
d p / d t = 0):

1. **Locations.**  The fixed point (m*, P*) of the single-Gaussian moment equations (a root
   of d mu/dt = 0, d P/dt = 0 found from the current moments).  The *nonlinear coordinates*
   are those along which the Jacobian df/dz varies (at m* +- sqrt(3) sigma_j, relative to
   its size at m*; for the Duffing oscillator X but not X').  With L the lower Cholesky
   factor of P* in the order (nonlinear coordinates first, then the linear ones) and
   z = m* + L y, the components form a lattice in the first d whitened coordinates
   y_1..y_d: nodes x on [-span, span] per axis (``n = floor(K^(1/d))`` per axis for a budget
   of K components), rescaled so that the Gaussian-weighted lattice has unit variance, and

   .. math::  \mu_k = m^* + L\,[\sqrt\kappa\,x_k;\ 0], \qquad
              P_k = L\,\operatorname{diag}(1-\kappa, \dots, 1-\kappa, 1, \dots, 1)\,L^T,
              \qquad \kappa = 1/(1 + c^2 \Delta^2)

   (Delta the rescaled node spacing, c = ``width``): the component standard deviation is
   c times the spacing of the means, and with Gaussian prior weights the lattice
   reproduces N(m*, P*) exactly in mean and covariance.  Along the linear coordinates the
   components keep the closure's full conditional spread.
2. **Weights.**  Minimise the integral square of the stationary Fokker-Planck residual
   sum_i w_i L_FP N_i (:func:`analysis.lsl.weights.fokker_planck_residual_matrix` with zero
   moment rates) on the simplex, subject to the *stationary moment equations* of the
   mixture as equality constraints: by Stein's lemma the mixture's first two moments
   change at the rates sum_i w_i mu_i' and sum_i w_i (P_i' + mu_i' mu_i^T + mu_i mu_i'^T),
   exactly the Fokker-Planck moment rates of the mixture density, and these are linear in
   w; setting them to zero removes the L2 residual's preference for spread-out densities
   (a wide density has a small residual).  Solved as a non-negative least-squares problem
   with the equality rows heavily weighted (Lawson and Hanson 1974, ch. 20).
3. **Safeguard.**  The result is used only if it satisfies the stationary Fokker-Planck
   equation in weak form better than the Gaussian closure: |E_p[L^* phi]| over the
   monomials phi of degree 3 and 4 of the whitened state (:func:`weak_residual`; the
   closure satisfies degrees 0-2 exactly).  The strong-form L2 residual is no judge here:
   it grows like the inverse square of the component width however well a lattice of
   narrow components approximates the density.

Measured on the hardening Duffing oscillator of benchmarks/bench_lsl.py (exact var X
0.4679; the Gaussian closure -7.20 %, tail P(|X| > b_1e-3) x4.83), with span 3.5 and
c = 1: budgets 4 / 8 / 16 / 32 / 64 give var X -6.44 / -3.44 / -0.02 / -0.00 / +0.00 %,
var X' 0.00 % (all), tail x4.44 / x2.84 / x1.03 / x1.00 / x1.00 (spans 3 and 4, c = 0.5 and
0.7 were worse or not monotone in the budget; benchmarks/bench_lsl.py --part lattice).

Limits.  With two nonlinear coordinates the lattice is a tensor grid (8 x 8 for K = 64)
and less accurate: Duffing plus quadratic drag D = 0.1 (no exact law; a 20 000-path Monte
Carlo run over 30 - 40 s as reference) gives var X 0.338 (Monte Carlo 0.343, one Gaussian
0.316) but var X' +4.5 % (one Gaussian -1.1 %) and P(|X| > 1.6) 3.6e-3 (Monte Carlo
4.9e-4, one Gaussian 4.4e-3).  Problems with a wave have no stationary density (their
long-time law is periodic) and are not handled here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import nnls, root

from analysis.lsl.mixture import GaussianMixture
from analysis.lsl.moments import cubature_rule, moment_rates
from analysis.lsl.weights import fokker_planck_residual_matrix
from offshore_gym.models import jacobian, rhs
from offshore_gym.params import BargeParams
from offshore_gym.validators import check_int, check_real

__all__ = [
    "StationaryMixture",
    "closure_distance",
    "closure_fixed_point",
    "nonlinear_coordinates",
    "relaxation",
    "stationary_mixture",
    "weak_residual",
]

#: Weight of the equality rows (sum of weights, moment equations) of the weight problem.
_EQUALITY_WEIGHT = 1e3
#: A coordinate is nonlinear if the Jacobian changes by more than this (relative) along it.
_NONLINEAR_TOL = 1e-6


@dataclass(frozen=True)
class StationaryMixture:
    """What :func:`stationary_mixture` returns.

    Attributes
    ----------
    mixture : GaussianMixture
        The stationary density (or the Gaussian closure if the safeguard rejected the fit).
    closure_mean, closure_cov : arrays (n,), (n, n)
        The Gaussian-closure fixed point (m*, P*).
    nonlinear : tuple of int
        The lattice coordinates (kernel order).
    kappa : float
        Share of the closure's variance carried by the spread of the means, per lattice axis.
    residual, closure_residual : float
        Norm of the weak-form residual (:func:`weak_residual`) of the fit and of N(m*, P*).
    accepted : bool
        False if the fit did not lower the residual (``mixture`` is then N(m*, P*)).
    """

    mixture: GaussianMixture
    closure_mean: np.ndarray
    closure_cov: np.ndarray
    nonlinear: tuple[int, ...]
    kappa: float
    residual: float
    closure_residual: float
    accepted: bool


def _rates(params, mu, cov, force, eps, expectation, rule, u):
    return moment_rates(params, mu, cov, force, eps, expectation, rule, u)


def relaxation(params: BargeParams, mix: GaussianMixture, dmu: np.ndarray, dcov: np.ndarray,
               force: float = 0.0, u: np.ndarray | None = None) -> float:
    """How far a mixture is from stationarity, relative: ~ the relative deviation left.

    From the components' moment rates (dmu (K, n), dcov (K, n, n)) the mixture's mean and
    covariance change at m' = sum_i w_i mu_i' and
    C' = sum_i w_i (P_i' + mu_i' mu_i^T + mu_i mu_i'^T) - m' m^T - m m'^T (by Stein's lemma
    these are the Fokker-Planck moment rates of the mixture density itself).  Returns
    r = max(|L^-1 m'|, ||L^-1 C' L^-T||_2) / (2 lambda), L the Cholesky factor of C and
    lambda = min(-Re eig(A)) of A = E[df/dz] under N(m, C) (Gauss-Hermite, 3 nodes per
    coordinate), the slowest decay rate: r is the relative change of the moments over the
    slowest relaxation time (for a lightly damped mode the moments oscillate faster than
    they decay, and r overstates the deviation by up to the ratio of the two rates).
    Returns inf without a stable linearization.
    """
    n = mix.dim
    m, c = mix.mean(), mix.covariance()
    w = mix.weights
    dm = w @ dmu
    dsec = np.einsum("k,kij->ij", w, dcov + dmu[:, :, None] * mix.means[:, None, :]
                     + mix.means[:, :, None] * dmu[:, None, :])
    dc = dsec - np.outer(dm, m) - np.outer(m, dm)
    try:
        chol = np.linalg.cholesky(c)
    except np.linalg.LinAlgError:
        return math.inf
    nodes, wts = cubature_rule("gauss_hermite", n, 3)
    jac, _ = jacobian(params, m + nodes @ chol.T, force, u)
    lam = -float(np.linalg.eigvals(np.tensordot(wts, jac, axes=(0, 0))).real.max())
    if not lam > 0:
        return math.inf
    a = np.linalg.solve(chol, dm)
    b = np.linalg.solve(chol, np.linalg.solve(chol, dc).T)
    return float(max(np.linalg.norm(a), np.linalg.norm(b, 2)) / (2.0 * lam))


def closure_distance(mean: np.ndarray, cov: np.ndarray, m_star: np.ndarray,
                     p_star: np.ndarray) -> float:
    """Relative distance of N(mean, cov) from the fixed point N(m*, P*):
    max(|L^-1 (mean - m*)|, ||L^-1 (cov - P*) L^-T||_2), L the Cholesky factor of P*."""
    chol = np.linalg.cholesky(p_star)
    a = np.linalg.solve(chol, mean - m_star)
    b = np.linalg.solve(chol, np.linalg.solve(chol, cov - p_star).T)
    return float(max(np.linalg.norm(a), np.linalg.norm(b, 2)))


def closure_fixed_point(params: BargeParams, mean: np.ndarray, cov: np.ndarray, force: float,
                        eps: float, expectation: str, rule, u: np.ndarray | None = None
                        ) -> tuple[np.ndarray, np.ndarray]:
    """The fixed point (m*, P*) of the single-Gaussian moment equations, from (mean, cov).

    Solves mu' = 0, P' = 0 (n + n(n+1)/2 unknowns: mu and the lower triangle of P) with
    MINPACK's hybrid method; if that fails from (mean, cov), the moment equations are first
    integrated towards the fixed point (RK4, step 0.2 / max |eig A|, until the relative
    rate of :func:`relaxation` is below 1e-3 or for at most 20 000 steps) and the solve is
    repeated.  Raises ValueError if it still does not converge or P* is not positive
    definite.
    """
    n = mean.shape[0]
    il = np.tril_indices(n)

    def unpack(x):
        p = np.zeros((n, n))
        p[il] = x[n:]
        return x[:n], p + np.tril(p, -1).T

    def resid(x):
        m, p = unpack(x)
        dmu, dcov = _rates(params, m[None], p[None], force, eps, expectation, rule, u)
        return np.concatenate([dmu[0], dcov[0][il]])

    sd = np.sqrt(np.maximum(np.diag(cov), 0.0))
    sd = np.where(sd > 0, sd, 1.0)  # a singular start (e.g. P = 0) is scaled by 1
    scale = np.concatenate([sd, sd[il[0]] * sd[il[1]]])
    sol = root(lambda y: resid(y * scale) / scale, np.concatenate([mean, cov[il]]) / scale,
               method="hybr", options={"xtol": 1e-12})
    if not sol.success:  # relax first, then solve again from there
        m0, p0 = _relax(params, mean, cov, force, eps, expectation, rule, u)
        sol = root(lambda y: resid(y * scale) / scale, np.concatenate([m0, p0[il]]) / scale,
                   method="hybr", options={"xtol": 1e-12})
    m, p = unpack(sol.x * scale)
    try:
        np.linalg.cholesky(p)
    except np.linalg.LinAlgError:
        raise ValueError("the Gaussian closure's fixed point is not positive definite") from None
    if not sol.success:
        raise ValueError(f"the Gaussian closure's fixed point was not found: {sol.message}")
    return m, 0.5 * (p + p.T)


def _relax(params, mean, cov, force, eps, expectation, rule, u, max_steps=20_000, tol=1e-3):
    """Integrate one Gaussian's moment equations towards their fixed point (RK4)."""
    m, c = np.asarray(mean, float)[None].copy(), np.asarray(cov, float)[None].copy()
    n = m.shape[1]
    nodes, wts = cubature_rule("gauss_hermite", n, 3)
    h = None
    for k in range(max_steps):
        k1m, k1p = _rates(params, m, c, force, eps, expectation, rule, u)
        if k % 50 == 0:
            try:
                chol = np.linalg.cholesky(c[0] + 1e-300 * np.eye(n))
            except np.linalg.LinAlgError:
                chol = np.diag(np.sqrt(np.maximum(np.diag(c[0]), 0.0)))
            jac, _ = jacobian(params, m[0] + nodes @ chol.T, force, u)
            h = 0.2 / max(float(np.abs(np.linalg.eigvals(np.tensordot(wts, jac, axes=(0, 0))))
                                .max()), 1e-300)
            g = GaussianMixture._trusted(np.ones(1), m, c)
            if k and relaxation(params, g, k1m, k1p, force, u) < tol:
                break
        k2m, k2p = _rates(params, m + 0.5 * h * k1m, c + 0.5 * h * k1p, force, eps, expectation,
                          rule, u)
        k3m, k3p = _rates(params, m + 0.5 * h * k2m, c + 0.5 * h * k2p, force, eps, expectation,
                          rule, u)
        k4m, k4p = _rates(params, m + h * k3m, c + h * k3p, force, eps, expectation, rule, u)
        m = m + h / 6.0 * (k1m + 2.0 * k2m + 2.0 * k3m + k4m)
        c = c + h / 6.0 * (k1p + 2.0 * k2p + 2.0 * k3p + k4p)
        c = 0.5 * (c + np.swapaxes(c, 1, 2))
        if not (np.all(np.isfinite(m)) and np.all(np.isfinite(c))):
            break
    return m[0], c[0]


def nonlinear_coordinates(params: BargeParams, mean: np.ndarray, cov: np.ndarray,
                          force: float = 0.0, u: np.ndarray | None = None) -> tuple[int, ...]:
    """Coordinates j along which df/dz changes: ||J(m +- sqrt(3) s_j e_j) - J(m)|| above
    1e-6 of ||J(m)|| (s_j the standard deviation of z_j)."""
    n = mean.shape[0]
    sd = np.sqrt(np.diag(cov))
    pts = [mean]
    for j in range(n):
        for sgn in (1.0, -1.0):
            z = mean.copy()
            z[j] += sgn * math.sqrt(3.0) * sd[j]
            pts.append(z)
    jac, _ = jacobian(params, np.array(pts), force, u)
    ref = max(float(np.linalg.norm(jac[0])), np.finfo(float).tiny)
    out = []
    for j in range(n):
        change = max(np.linalg.norm(jac[1 + 2 * j] - jac[0]), np.linalg.norm(jac[2 + 2 * j]
                                                                             - jac[0]))
        if change > _NONLINEAR_TOL * ref:
            out.append(j)
    return tuple(out)


def _lattice(mean, cov, dims, budget, span, width):
    """The lattice of step 1 of the module docstring: (GaussianMixture, kappa)."""
    n = mean.shape[0]
    d = len(dims)
    order = list(dims) + [j for j in range(n) if j not in dims]
    perm = np.array(order)
    chol = np.linalg.cholesky(cov[np.ix_(perm, perm)])
    per_axis = max(1, int(math.floor(budget ** (1.0 / d) + 1e-9)))
    if per_axis < 2:
        return GaussianMixture.single(mean, cov), 0.0
    x = np.linspace(-span, span, per_axis)
    w1 = np.exp(-0.5 * x * x)
    w1 /= w1.sum()
    x = x / math.sqrt(float(w1 @ (x * x)))
    kappa = 1.0 / (1.0 + (width * (x[1] - x[0])) ** 2)
    grids = np.meshgrid(*([x] * d), indexing="ij")
    nodes = np.stack([g.ravel() for g in grids], axis=1)
    prior = np.prod(np.stack(np.meshgrid(*([w1] * d), indexing="ij"), axis=-1).reshape(-1, d),
                    axis=1)
    y = np.zeros((nodes.shape[0], n))
    y[:, :d] = math.sqrt(kappa) * nodes
    s = np.ones(n)
    s[:d] = 1.0 - kappa
    mu_p = y @ chol.T
    cov_p = chol @ np.diag(s) @ chol.T
    inv = np.argsort(perm)  # back to the kernel order
    mu = mean + mu_p[:, inv]
    pk = cov_p[np.ix_(inv, inv)]
    pk = 0.5 * (pk + pk.T)
    return GaussianMixture(prior / prior.sum(), mu, np.repeat(pk[None], mu.shape[0], axis=0)), \
        kappa


def _monomials(n: int, degrees: tuple[int, ...]) -> np.ndarray:
    """Exponent vectors (M, n) of the monomials of the given total degrees."""
    import itertools

    out = [a for a in itertools.product(range(max(degrees) + 1), repeat=n) if sum(a) in degrees]
    return np.array(out, dtype=np.int64)


def weak_residual(params: BargeParams, mix: GaussianMixture, mean: np.ndarray,
                  cov: np.ndarray, force: float, eps: float, u: np.ndarray | None = None,
                  degrees: tuple[int, ...] = (3, 4), order: int = 4) -> np.ndarray:
    r"""E_p[L^* phi] of a mixture p for the monomials phi of the whitened state.

    The stationary Fokker-Planck equation in weak form: E_p[L^* phi] = 0 for every test
    function phi, L^* phi = f . grad phi + 1/2 tr(Q grad^2 phi) the generator, Q = eps^2 g g^T.
    The test functions are the monomials y^a of y = L^-1 (z - mean) (L the Cholesky factor
    of ``cov``) of total degree in ``degrees``; the Gaussian closure satisfies the degrees
    0-2 exactly, so degrees 3 and 4 measure what it misses.  Each component's expectation
    is a Gauss-Hermite cubature with ``order`` nodes per coordinate (exact for the barge's
    polynomial terms up to degree 2 order - 1).  Returns the vector over the monomials.
    """
    k, n = mix.means.shape
    chol = np.linalg.cholesky(cov)
    nodes, wts = cubature_rule("gauss_hermite", n, order)
    pts = (mix.means[:, None, :] + nodes @ np.swapaxes(np.linalg.cholesky(mix.covs), 1, 2))
    flat = pts.reshape(-1, n)
    f = rhs(params, flat, force, u)
    _, bmat = jacobian(params, flat, force, u)
    y = np.linalg.solve(chol, (flat - mean).T).T  # (P, n)
    fy = np.linalg.solve(chol, f.T).T
    gy = np.linalg.solve(chol, bmat[:, :, 0].T).T  # L^-1 g: Q_y = eps^2 gy gy^T
    node_w = (mix.weights[:, None] * wts[None, :]).ravel()
    out = []
    for a in _monomials(n, degrees):
        def mono(e):
            return np.prod(np.where(e >= 0, y ** np.maximum(e, 0), 0.0), axis=1)

        val = np.zeros(flat.shape[0])
        for j in range(n):
            if a[j] == 0:
                continue
            ej = a.copy()
            ej[j] -= 1
            val += a[j] * mono(ej) * fy[:, j]
            for i in range(n):
                eij = ej.copy()
                eij[i] -= 1
                if eij[i] < 0:
                    continue
                c = a[j] * (a[i] - (1 if i == j else 0))
                if c:
                    val += 0.5 * eps**2 * c * mono(eij) * gy[:, i] * gy[:, j]
        out.append(node_w @ val)
    return np.array(out)


def stationary_mixture(params: BargeParams, mean: np.ndarray, cov: np.ndarray, eps: float, *,
                       budget: int, expectation: str, rule=None, force: float = 0.0,
                       u: np.ndarray | None = None, span: float = 3.5, width: float = 1.0,
                       order: int = 3) -> StationaryMixture:
    """The stationary density of the autonomous problem as a Gaussian mixture.

    Parameters
    ----------
    params : BargeParams or CraneParams
    mean, cov : arrays (n,), (n, n)
        Start of the search for the Gaussian-closure fixed point (e.g. the moments of the
        relaxed mixture), kernel order.
    eps : float
        White-noise intensity, N s^1/2 (> 0).
    budget : int
        Component budget K (the lattice has floor(K^(1/d))^d components, d the number of
        nonlinear coordinates).
    expectation, rule
        How the moment equations' expectations are computed (:func:`moment_rates`).
    force : float
        The constant deterministic force, N.
    u : array (2,), optional
        Constant control.
    span, width : float
        Lattice half-width in whitened units, and component standard deviation per node
        spacing (the module docstring; defaults chosen by measurement).
    order : int
        Gauss-Hermite nodes per coordinate of the Fokker-Planck residual's cubature.

    Returns
    -------
    StationaryMixture
    """
    eps = check_real("eps", eps, 0.0, low_open=True)
    budget = check_int("budget", budget, 1)
    span = check_real("span", span, 0.0, low_open=True)
    width = check_real("width", width, 0.0, low_open=True)
    m_star, p_star = closure_fixed_point(params, np.asarray(mean, float), np.asarray(cov, float),
                                         force, eps, expectation, rule, u)
    closure = GaussianMixture.single(m_star, p_star)
    dims = nonlinear_coordinates(params, m_star, p_star, force, u)
    def check(mix):
        return float(np.linalg.norm(weak_residual(params, mix, m_star, p_star, force, eps, u)))

    r_closure = check(closure)
    if not dims or budget < 2:
        return StationaryMixture(closure, m_star, p_star, dims, 0.0, r_closure, r_closure, False)
    lattice, kappa = _lattice(m_star, p_star, dims, budget, span, width)
    k, n = lattice.means.shape
    if k == 1:
        return StationaryMixture(closure, m_star, p_star, dims, 0.0, r_closure, r_closure, False)
    e, _ = fokker_planck_residual_matrix(params, lattice, np.zeros((k, n)), np.zeros((k, n, n)),
                                         force, eps, u, order)
    dmu, dcov = _rates(params, lattice.means, lattice.covs, force, eps, expectation, rule, u)
    dsec = (dcov + dmu[:, :, None] * lattice.means[:, None, :]
            + lattice.means[:, :, None] * dmu[:, None, :])
    # the rates in the whitened coordinates of P*, all rows on one scale (a row that is
    # zero by symmetry stays zero rather than being blown up to rounding noise)
    chol = np.linalg.cholesky(p_star)
    dmu_y = np.linalg.solve(chol, dmu.T)  # (n, K)
    dsec_y = np.linalg.solve(chol, np.linalg.solve(chol, dsec).transpose(0, 2, 1))
    iu = np.triu_indices(n)
    moments = np.concatenate([dmu_y, dsec_y[:, iu[0], iu[1]].T])  # (n + n(n+1)/2, K)
    moments = moments / max(float(np.abs(moments).max()), 1e-300)
    e = e / max(float(np.linalg.norm(e, axis=0).max()), 1e-300)
    a = np.vstack([e, _EQUALITY_WEIGHT * moments, _EQUALITY_WEIGHT * np.ones((1, k))])
    b = np.concatenate([np.zeros(e.shape[0] + moments.shape[0]), [_EQUALITY_WEIGHT]])
    w, _ = nnls(a, b, maxiter=100 * k)
    if not (np.all(np.isfinite(w)) and w.sum() > 0):
        return StationaryMixture(closure, m_star, p_star, dims, kappa, r_closure, r_closure,
                                 False)
    keep = w > 0.0  # the active set of the non-negative least squares
    fitted = GaussianMixture(w[keep] / w[keep].sum(), lattice.means[keep], lattice.covs[keep])
    r_fit = check(fitted)
    if not r_fit < r_closure:
        return StationaryMixture(closure, m_star, p_star, dims, kappa, r_fit, r_closure, False)
    return StationaryMixture(fitted, m_star, p_star, dims, kappa, r_fit, r_closure, True)
