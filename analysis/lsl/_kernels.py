"""Numba kernels of the local statistical linearization (see :mod:`analysis.lsl.propagate`).

:func:`propagate_single` is the single-Gaussian fast path behind
:func:`analysis.lsl.risk.lsl_risk`: the same moment equations and RK4 step as
:func:`analysis.lsl.propagate.propagate` (tests compare the two), compiled into one call.  The
equations of motion are the core's batched kernels ``_rhs_batch`` and ``_jac_batch``
(:mod:`offshore_gym.models`), evaluated at the cubature points.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from offshore_gym import models
from offshore_gym.models import P_BX, P_C1, P_C2, P_C3, P_D, P_M, _jac_batch, _rhs_batch
from offshore_gym.parallel import keyed_njit

__all__ = ["chol_psd", "propagate_single"]

# What the kernels inline (the models' equations and parameter layout): its source keys
# numba's cache (offshore_gym.parallel.keyed_njit), so an edit of models.py recompiles.
_SOURCES = (models.__file__, __file__)

_INV_SQRT_2PI = 1.0 / math.sqrt(2.0 * math.pi)
_INV_SQRT2 = 1.0 / math.sqrt(2.0)


@njit(cache=True)
def chol_psd(a, out):
    """Lower Cholesky factor of a symmetric positive semi-definite matrix into ``out``.

    A pivot below 1e-14 times its diagonal entry (or exactly zero) gives a zero column, so
    a singular covariance (e.g. zero at the start) factors as well.  Returns the number of
    clamped pivots that were negative beyond rounding (0 for a PSD input).
    """
    n = a.shape[0]
    neg = 0
    for j in range(n):
        d = a[j, j]
        for k in range(j):
            d -= out[j, k] * out[j, k]
        if d <= 1e-14 * abs(a[j, j]) or d <= 0.0:
            if d < -1e-10 * abs(a[j, j]):
                neg += 1
            for i in range(n):
                out[i, j] = 0.0
            continue
        ljj = math.sqrt(d)
        out[j, j] = ljj
        for i in range(j):
            out[i, j] = 0.0
        for i in range(j + 1, n):
            s = a[i, j]
            for k in range(j):
                s -= out[i, k] * out[j, k]
            lij = s / ljj
            # an indefinite input (the RK4 stages from a nearly singular P, e.g. the first
            # steps from P = 0, lose definiteness at rounding level) can give |l_ij| far
            # above the row's remaining variance r = a_ii - sum_k<j l_ik^2, i.e. cubature
            # points ~ r / sqrt(pivot) away (issue 14); clamp l_ij^2 <= r (the factor of a
            # nearby PSD matrix).  Inactive whenever every pivot stays positive (a PD input).
            r = a[i, i]
            for k in range(j):
                r -= out[i, k] * out[i, k]
            if lij * lij > r:
                lij = math.copysign(math.sqrt(max(r, 0.0)), lij)
            out[i, j] = lij
    return neg


@njit(cache=True, inline="always")
def lyapunov_rate(amat, cov, ggt, d, dcov):
    """dP/dt = G G^T + A P + P A^T over the leading d x d block (``ggt`` holds G G^T), in
    the summation order both moment kernels use."""
    for i in range(d):
        for j in range(d):
            s = ggt[i, j]
            for k in range(d):
                s += amat[i, k] * cov[k, j] + cov[i, k] * amat[j, k]
            dcov[i, j] = s


@njit(cache=True, inline="always")
def _norm_moments(m, s):
    # E[X^2], E[X^3], E[X|X|], E[|X|] of X ~ N(m, s^2)
    if s > 0.0:
        r = m / s
        sgn = math.erf(r * _INV_SQRT2)
        phi = math.exp(-0.5 * r * r) * _INV_SQRT_2PI
    else:
        sgn = 1.0 if m > 0 else (-1.0 if m < 0 else 0.0)
        phi = 0.0
    x2 = m * m + s * s
    return x2, m * m * m + 3.0 * m * s * s, x2 * sgn + 2.0 * m * s * phi, m * sgn + 2.0 * s * phi


@keyed_njit(_SOURCES, cache=True)
def _rates(key):
    def _rates(mu, cov, force, eps, p, nodes, wts, closed_form, amat, ggt, chol, pts, fvec, uq, f,
               jac, bmat, dmu, dcov):
        _cache_tag = key  # noqa: F841  (a closure cell: part of numba's cache key)
        n = mu.shape[0]
        if closed_form:
            m = p[P_M]
            x2, x3, xax, ax = _norm_moments(mu[0], math.sqrt(max(cov[0, 0], 0.0)))
            _, _, vav, av = _norm_moments(mu[1], math.sqrt(max(cov[1, 1], 0.0)))
            dmu[0] = mu[1]
            dmu[1] = (-p[P_C1] * mu[0] - p[P_C2] * xax - p[P_C3] * x3 - p[P_D] * vav
                      - p[P_BX] * mu[1] + force + uq[0, 0]) / m
            amat[0, 0], amat[0, 1] = 0.0, 1.0
            amat[1, 0] = (-p[P_C1] - 2.0 * p[P_C2] * ax - 3.0 * p[P_C3] * x2) / m
            amat[1, 1] = (-2.0 * p[P_D] * av - p[P_BX]) / m
            ggt[:, :] = 0.0
            ggt[1, 1] = (eps / m) ** 2
        else:
            q = nodes.shape[0]
            chol_psd(cov, chol)
            for k in range(q):
                for i in range(n):
                    s = mu[i]
                    for j in range(i + 1):
                        s += chol[i, j] * nodes[k, j]
                    pts[k, i] = s
                fvec[k] = force
            _rhs_batch(pts, fvec, uq, p, f)
            _jac_batch(pts, fvec, uq, p, jac, bmat)
            dmu[:] = 0.0
            amat[:, :] = 0.0
            ggt[:, :] = 0.0
            e2 = eps * eps
            for k in range(q):
                w = wts[k]
                for i in range(n):
                    dmu[i] += w * f[k, i]
                    gi = w * e2 * bmat[k, i, 0]
                    for j in range(n):
                        amat[i, j] += w * jac[k, i, j]
                        ggt[i, j] += gi * bmat[k, j, 0]
        lyapunov_rate(amat, cov, ggt, n, dcov)
    return _rates


@keyed_njit(_SOURCES, cache=True)
def propagate_single(key):
    def propagate_single(mu, cov, t0, dt, n_steps, p, wave, eps, u, nodes, wts, closed_form,
                         coords, limits, centers, out):
        """RK4 of one Gaussian's moment equations; tail masses at every step into ``out``.

        ``mu`` (n,) and ``cov`` (n, n) are advanced in place.  ``wave`` = (A k_r, A k_i, Omega,
        A^2 p_d); ``u`` (2,) the constant control; ``nodes`` (q, n), ``wts`` (q,) the standard
        normal cubature (ignored when ``closed_form``, the barge's closed-form expectations).
        ``out[s, j]`` = P(|z_coords[j] - centers[j]| > limits[j]) after s steps.  Returns 0, or
        1 + the step at which the state stopped being finite.
        """
        _cache_tag = key  # noqa: F841  (a closure cell: part of numba's cache key)
        n = mu.shape[0]
        q = nodes.shape[0]
        amat = np.zeros((n, n))
        ggt = np.zeros((n, n))
        chol = np.zeros((n, n))
        pts = np.zeros((q, n))
        fvec = np.zeros(q)
        uq = np.empty((q, 2))
        for k in range(q):
            uq[k, 0], uq[k, 1] = u[0], u[1]
        f = np.zeros((q, n))
        jac = np.zeros((q, n, n))
        bmat = np.zeros((q, n, 3))
        km = np.zeros((4, n))
        kp = np.zeros((4, n, n))
        ms = np.zeros(n)
        ps = np.zeros((n, n))
        _tails(mu, cov, coords, limits, centers, out, 0)
        for step in range(n_steps):
            t = t0 + step * dt
            for stage in range(4):
                if stage == 0:
                    c, ts = 0.0, t
                elif stage < 3:
                    c, ts = 0.5 * dt, t + 0.5 * dt
                else:
                    c, ts = dt, t + dt
                for i in range(n):
                    ms[i] = mu[i] + (c * km[stage - 1, i] if stage > 0 else 0.0)
                    for j in range(n):
                        ps[i, j] = cov[i, j] + (c * kp[stage - 1, i, j] if stage > 0 else 0.0)
                force = (wave[0] * math.cos(wave[2] * ts) + wave[1] * math.sin(wave[2] * ts)
                         + wave[3])
                _rates(ms, ps, force, eps, p, nodes, wts, closed_form, amat, ggt, chol, pts, fvec,
                       uq, f, jac, bmat, km[stage], kp[stage])
            finite = True
            for i in range(n):
                mu[i] += dt / 6.0 * (km[0, i] + 2.0 * km[1, i] + 2.0 * km[2, i] + km[3, i])
                for j in range(n):
                    ps[i, j] = cov[i, j] + dt / 6.0 * (kp[0, i, j] + 2.0 * kp[1, i, j]
                                                        + 2.0 * kp[2, i, j] + kp[3, i, j])
                finite = finite and math.isfinite(mu[i])
            for i in range(n):
                for j in range(n):
                    cov[i, j] = 0.5 * (ps[i, j] + ps[j, i])
                    finite = finite and math.isfinite(cov[i, j])
            if not finite:
                return step + 1
            _tails(mu, cov, coords, limits, centers, out, step + 1)
        return 0
    return propagate_single


@njit(cache=True)
def _tails(mu, cov, coords, limits, centers, out, row):
    for j in range(coords.shape[0]):
        d = coords[j]
        s = math.sqrt(max(cov[d, d], 0.0))
        m = mu[d] - centers[j]
        if s > 0.0:
            out[row, j] = 0.5 * (math.erfc((limits[j] + m) / s * _INV_SQRT2)
                                 + math.erfc((limits[j] - m) / s * _INV_SQRT2))
        else:
            out[row, j] = 1.0 if abs(m) > limits[j] else 0.0
