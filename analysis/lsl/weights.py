r"""Weight update of a Gaussian mixture by the Fokker-Planck residual (Terejanu et al. 2008).

Terejanu, Singla, Singh and Scott, "Uncertainty propagation for nonlinear dynamic systems
using Gaussian mixture models", J. Guid. Control Dyn. 31(6), 2008: each component follows
its own Gaussian moment equations, which leaves the weights free; they are chosen so that
the mixture best satisfies the Fokker-Planck equation

.. math::  \partial_t p = -\nabla\cdot(f p) + \tfrac12 \sum_{jk} \partial_j\partial_k (Q_{jk} p),
           \qquad Q = \varepsilon^2 g g^T,

i.e. they minimise the integral square of the residual e(z) = sum_i w_i e_i(z),
e_i = (partial_t - L_FP) p_i, over the simplex (w >= 0, sum w = 1): a quadratic program
(their continuous-time scheme, weights held constant over the step).  For a Gaussian
p_i = N(mu_i, P_i) with r = P_i^-1 (z - mu_i):

.. math::  \frac{e_i}{p_i} = r^T\dot\mu_i - \tfrac12\operatorname{tr}(P_i^{-1}\dot P_i)
           + \tfrac12 r^T\dot P_i r + \nabla\cdot f - f^T r
           - \tfrac12\,[r^T Q r - \operatorname{tr}(Q P_i^{-1})] .

The last bracket is exact although g depends on the state: for both models g is nonzero
only in the velocity rows and depends only on the positions (the crane's alpha), so
partial_j partial_k (Q_jk p) = Q_jk partial_j partial_k p over the velocity pairs.

The integral over the state space is a cubature: the Gauss-Hermite nodes (``order`` per
coordinate) of every component, each weighted by its node weight / (K q(z)) with q the
equal-weight mixture of the components (importance sampling with q as proposal; exact
for integrands that are polynomials times q).  The quadratic program min ||E w||^2 on the
simplex is solved as a non-negative least-squares problem with the sum constraint as a
heavily weighted extra row (Lawson and Hanson 1974, ch. 20, the weighting method).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import nnls

from analysis.lsl.mixture import GaussianMixture
from analysis.lsl.moments import cubature_rule
from offshore_gym.models import jacobian, rhs
from offshore_gym.params import BargeParams

__all__ = ["fokker_planck_residual_matrix", "fokker_planck_weights", "galerkin_weight_rates"]

#: Weight of the sum-to-one row relative to the largest column norm of the residual matrix.
_SUM_ROW_WEIGHT = 1e3


def fokker_planck_residual_matrix(
    params: BargeParams, mix: GaussianMixture, dmu: np.ndarray, dcov: np.ndarray, force: float,
    eps: float, u: np.ndarray | None = None, order: int = 3,
    points: np.ndarray | None = None, point_weights: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """The matrix E (M, K) with ||E w||^2 the cubature of the integral of e(z)^2.

    Parameters
    ----------
    params : BargeParams or CraneParams
    mix : GaussianMixture
        K components of dimension n (kernel order).
    dmu, dcov : arrays (K, n), (K, n, n)
        The components' moment rates d mu_i/dt, d P_i/dt (:func:`moment_rates`).
    force : float
        The deterministic wave force f_e(t), N.
    eps : float
        White-noise intensity, N s^1/2.
    u : array (2,), optional
        Constant control.
    order : int
        Gauss-Hermite nodes per coordinate of the cubature.
    points, point_weights : arrays (M, n), (M,), optional
        A cubature of the state space of one's own (integral of h ~ sum_m
        point_weights[m] h(points[m])) instead of the components' nodes, e.g. to compare
        two mixtures on the same nodes.

    Returns
    -------
    E, B : arrays (M, K)
        The residuals e_i and the densities p_i at the nodes, both times the square root
        of the node weights.
    """
    k, n = mix.means.shape
    chol = np.linalg.cholesky(mix.covs)
    if points is None:
        nodes, wts = cubature_rule("gauss_hermite", n, order)
        pts = (mix.means[:, None, :] + nodes @ np.swapaxes(chol, 1, 2)).reshape(-1, n)  # (M, n)
        node_w = np.tile(wts, k) / k
    else:
        pts = np.asarray(points, dtype=np.float64)
        node_w = np.asarray(point_weights, dtype=np.float64)
    f = rhs(params, pts, force, u)
    jac, bmat = jacobian(params, pts, force, u)
    div = np.trace(jac, axis1=1, axis2=2)
    g = bmat[:, :, 0]
    inv = np.linalg.inv(mix.covs)
    logdet = 2.0 * np.log(np.diagonal(chol, axis1=1, axis2=2)).sum(axis=1)
    d = pts[None, :, :] - mix.means[:, None, :]  # (K, M, n)
    r = np.einsum("kij,kmj->kmi", inv, d)
    logp = (-0.5 * n * math.log(2.0 * math.pi) - 0.5 * logdet[:, None]
            - 0.5 * np.einsum("kmi,kmi->km", d, r))
    p = np.exp(logp)  # (K, M)
    # node weights / q: the importance weights of the equal-weight mixture q (own nodes)
    q = p.mean(axis=0) if points is None else np.ones(pts.shape[0])
    tr_pdot = np.einsum("kij,kji->k", inv, dcov)
    rg = np.einsum("kmi,mi->km", r, g)
    tr_q = eps**2 * np.einsum("kij,mi,mj->km", inv, g, g)
    ratio = (np.einsum("kmi,ki->km", r, dmu) - 0.5 * tr_pdot[:, None]
             + 0.5 * np.einsum("kmi,kij,kmj->km", r, dcov, r)
             + div[None, :] - np.einsum("mi,kmi->km", f, r)
             - 0.5 * (eps**2 * rg * rg - tr_q))
    scale = np.sqrt(node_w / np.maximum(q, np.finfo(float).tiny))
    return (ratio * p * scale[None, :]).T, (p * scale[None, :]).T


def galerkin_weight_rates(residual: np.ndarray, basis: np.ndarray,
                          weights: np.ndarray) -> np.ndarray:
    """dw/dt minimising ||sum_i (dw_i/dt) p_i + sum_i w_i e_i||^2 with sum dw/dt = 0.

    ``residual`` E (M, K) and ``basis`` B (M, K) hold e_i and p_i at the cubature nodes
    (scaled as in :func:`fokker_planck_residual_matrix`); the normal equations
    (B^T B) wdot = -B^T E w + lambda 1 with 1^T wdot = 0 are solved with a small ridge.
    """
    k = weights.size
    g = basis.T @ basis
    rhs_ = -basis.T @ (residual @ weights)
    g = g + 1e-9 * np.trace(g) / k * np.eye(k)
    a = np.block([[g, np.ones((k, 1))], [np.ones((1, k)), np.zeros((1, 1))]])
    sol = np.linalg.solve(a, np.concatenate([rhs_, [0.0]]))
    return sol[:k]


def fokker_planck_weights(residual: np.ndarray, prior: np.ndarray,
                          basis: np.ndarray | None = None) -> np.ndarray:
    """Weights on the simplex minimising ||E w||^2 (E = ``residual``, (M, K)).

    A small ridge towards the ``prior`` weights makes ties (a rank-deficient E, e.g.
    components at the same fixed point) keep the prior.  If ``basis`` (the densities at
    the nodes, :func:`fokker_planck_residual_matrix`) is given and the residual is below
    1e-9 of it (the components already solve the Fokker-Planck equation: linear dynamics),
    the prior is returned unchanged.
    """
    m, k = residual.shape
    if k == 1:
        return np.ones(1)
    norm = float(np.max(np.linalg.norm(residual, axis=0)))
    if not np.isfinite(norm) or norm == 0.0:
        return prior
    if basis is not None and norm < 1e-9 * float(np.max(np.linalg.norm(basis, axis=0))):
        return prior
    rho = _SUM_ROW_WEIGHT * norm
    # a small ridge towards the prior weights makes the solution unique
    ridge = 1e-3 * norm
    a = np.vstack([residual, rho * np.ones((1, k)), ridge * np.eye(k)])
    b = np.concatenate([np.zeros(m), [rho], ridge * prior])
    w, _ = nnls(a, b, maxiter=50 * k)
    s = w.sum()
    return prior if not (np.isfinite(s) and s > 0) else w / s
