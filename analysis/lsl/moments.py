"""The Gaussian moment equations of one instant: d mu/dt and dP/dt of every component.

Each component N(mu_i, P_i) of the mixture follows (see :mod:`analysis.lsl.propagate`)
mu_i' = E_i[f], P_i' = A_i P_i + P_i A_i^T + eps^2 E_i[g g^T], A_i = E_i[df/dz]; f
contains the wave force f_e(t) = A (k_r cos Omega t + k_i sin Omega t) + A^2 p_d
(:meth:`~offshore_gym.WaveForcing.harmonic_force` plus
:attr:`~offshore_gym.WaveForcing.mean_force`).

Expectations (:attr:`analysis.lsl.propagate.LSLOptions.expectation`):

* ``"closed_form"`` (barge only): with X ~ N(m, s^2), r = m/s,
  E[X^3] = m^3 + 3 m s^2, E[X|X|] = (m^2 + s^2)(2 Phi(r) - 1) + 2 m s phi(r),
  E[|X|] = m (2 Phi(r) - 1) + 2 s phi(r); the same for |X'|X' and |X'|;
* ``"gauss_hermite"``: tensor Gauss-Hermite cubature of order q per coordinate
  (q^n points, exact for polynomials of degree 2q - 1 in each coordinate);
* ``"unscented"``: the 2n + 1 sigma points mu, mu +- sqrt(3) S e_j (weights 1 - n/3 and
  1/6), exact to degree 3 and for the fourth moments along the axes.

The cubature points are mu + S xi with S the lower Cholesky factor of P (zero columns for a
singular P).

All cubature points of all components go through one batched call of the core's
:func:`~offshore_gym.models.rhs` and :func:`~offshore_gym.models.jacobian`.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.polynomial.hermite_e import hermegauss
from scipy.special import ndtr

from analysis.lsl._kernels import chol_psd
from offshore_gym.forcing import WaveForcing
from offshore_gym.models import jacobian, rhs
from offshore_gym.params import BargeParams
from offshore_gym.spec import spec_of

__all__ = ["cubature_rule", "gaussian_expectations", "moment_rates", "wave_force"]

_SQRT_2PI = math.sqrt(2.0 * math.pi)


def gaussian_expectations(m: np.ndarray, s: np.ndarray) -> dict[str, np.ndarray]:
    """E[X^2], E[X^3], E[X|X|], E[|X|] for X ~ N(m, s^2) (s > 0), elementwise.

    With r = m / s: E[X|X|] = (m^2 + s^2)(2 Phi(r) - 1) + 2 m s phi(r) and
    E[|X|] = m (2 Phi(r) - 1) + 2 s phi(r) (integrate x|x| and |x| against the normal
    density on either side of 0; s -> 0 gives m|m| and |m|).
    """
    m = np.asarray(m, dtype=np.float64)
    s = np.asarray(s, dtype=np.float64)
    # s = 0 (a Dirac, e.g. a deterministic start P = 0) or |m/s| overflowing: the limits
    # 2 Phi(r) - 1 -> sign(m), phi(r) -> 0.  The limit is taken on m, not on r = +-inf:
    # for m = 0 = s, sign(m) * inf is NaN (what made propagate non-finite from P = 0 with a
    # zero mean coordinate, issue 14); sign(0) = 0 gives E[X|X|] = E[|X|] = 0, exact.
    degenerate = ~(s > 0)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        r = np.where(degenerate, 0.0, m / np.where(degenerate, 1.0, s))
    limit = degenerate | np.isinf(r)
    sgn = np.where(limit, np.sign(m), 2.0 * ndtr(r) - 1.0)
    phi = np.where(limit, 0.0, np.exp(-0.5 * np.where(limit, 0.0, r) ** 2) / _SQRT_2PI)
    return {
        "x2": m * m + s * s,
        "x3": m**3 + 3.0 * m * s * s,
        "x_abs_x": (m * m + s * s) * sgn + 2.0 * m * s * phi,
        "abs_x": m * sgn + 2.0 * s * phi,
    }


def cubature_rule(kind: str, n: int, order: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """Standard-normal cubature nodes (q, n) and weights (q,) summing to 1."""
    if kind == "gauss_hermite":
        x, w = hermegauss(order)
        w = w / w.sum()
        grids = np.meshgrid(*([x] * n), indexing="ij")
        wg = np.meshgrid(*([w] * n), indexing="ij")
        nodes = np.stack([g.ravel() for g in grids], axis=1)
        return nodes, np.prod(np.stack([g.ravel() for g in wg], axis=1), axis=1)
    if kind == "unscented":
        a = math.sqrt(3.0)
        nodes = np.concatenate([np.zeros((1, n)), a * np.eye(n), -a * np.eye(n)])
        return nodes, np.concatenate([[1.0 - n / 3.0], np.full(2 * n, 1.0 / 6.0)])
    raise ValueError(f"cubature kind must be 'gauss_hermite' or 'unscented', got {kind!r}")


def wave_force(forcing: WaveForcing, t: float) -> float:
    """f_e(t): the harmonic force plus the regular wave's drift A^2 p_d, N."""
    return forcing.harmonic_force(t) + forcing.mean_force


def _chol_psd(cov: np.ndarray) -> np.ndarray:
    # lower Cholesky factors; a singular (PSD) matrix, e.g. P = 0 at t0, gets zero columns
    # (chol_psd, the same rule as the kernel's)
    try:
        return np.linalg.cholesky(cov)
    except np.linalg.LinAlgError:
        out = np.zeros_like(cov)
        for k in range(cov.shape[0]):
            chol_psd(np.ascontiguousarray(cov[k]), out[k])
        return out


def moment_rates(params: BargeParams, mu: np.ndarray, cov: np.ndarray, force: float, eps: float,
                 expectation: str, rule: tuple[np.ndarray, np.ndarray] | None = None,
                 u: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(d mu/dt (K, n), d P/dt (K, n, n)) of every component at one instant.

    ``force`` is the deterministic wave force f_e(t), N; ``rule`` the cubature of
    :func:`cubature_rule` (needed unless ``expectation == "closed_form"``).
    """
    k, n = mu.shape
    if expectation == "closed_form":
        if spec_of(params).is_crane:
            raise ValueError("expectation='closed_form' is for the barge (BargeParams) only")
        m = params.surge_mass
        ex = gaussian_expectations(mu[:, 0], np.sqrt(np.maximum(cov[:, 0, 0], 0.0)))
        ev = gaussian_expectations(mu[:, 1], np.sqrt(np.maximum(cov[:, 1, 1], 0.0)))
        u_t = 0.0 if u is None else float(u[0])
        dmu = np.empty((k, 2))
        dmu[:, 0] = mu[:, 1]
        dmu[:, 1] = (-params.c1 * mu[:, 0] - params.c2 * ex["x_abs_x"] - params.c3 * ex["x3"]
                     - params.drag_factor * ev["x_abs_x"] - params.radiation_damping * mu[:, 1]
                     + force + u_t) / m
        a = np.zeros((k, 2, 2))
        a[:, 0, 1] = 1.0
        a[:, 1, 0] = (-params.c1 - 2.0 * params.c2 * ex["abs_x"] - 3.0 * params.c3 * ex["x2"]) / m
        a[:, 1, 1] = (-2.0 * params.drag_factor * ev["abs_x"] - params.radiation_damping) / m
        ggt = np.zeros((k, 2, 2))
        ggt[:, 1, 1] = (eps / m) ** 2
    else:
        nodes, wts = rule
        pts = mu[:, None, :] + nodes @ np.swapaxes(_chol_psd(cov), 1, 2)
        flat = pts.reshape(-1, n)
        f = rhs(params, flat, force, u).reshape(k, -1, n)
        jac, bmat = jacobian(params, flat, force, u)
        dmu = wts @ f
        a = np.tensordot(wts, jac.reshape(k, -1, n, n), axes=([0], [1]))
        g = bmat[:, :, 0].reshape(k, -1, n)
        ggt = eps**2 * (np.swapaxes(g, 1, 2) * wts) @ g
    pa = a @ cov
    return dmu, pa + np.swapaxes(pa, 1, 2) + ggt
