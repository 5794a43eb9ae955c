"""The numba kernel of :class:`analysis.risk.closed_loop.ClosedLoopLSL`: the moment equations
of the state augmented with the held forces and the sea's filter states,
y = (z, u_T, u_L, s), u' = 0, s' = F s + G xi, over one control interval, for a batch of
Gaussians (one per observation).

The surge force at a point is f_e(t) + C . s (:mod:`.sea_filter`; no s for a white-noise or
noise-free sea).  The mechanics see s only through that scalar, so the cubature runs over
the reduced Gaussian of r = (z, u, C . s) (dimension n + 3; n + 2 without a sea filter,
as before): each RK4 stage takes the lower Cholesky factor of its covariance T P T^T in
coordinates scaled by the reference scales (:func:`analysis.lsl._kernels.chol_psd`: zero
columns where singular, as the held forces make it), the cubature points, the core's
``_rhs_batch`` and ``_jac_batch`` at those points, and forms d mu/dt = E[f],
dP/dt = A P + (A P)^T + Q (A P over A's nonzero blocks) with

    A = [[E df/dz, E df/du, E[df/df_e] C^T], [0, 0, 0], [0, 0, F]],
    Q = blockdiag(eps^2 E[g g^T], 0, G G^T)

(g = df/df_e; eps the white-noise intensity, 0 with a sea filter).  The NumPy reference is
``ClosedLoopLSL._rates``, compared in the tests.  ``sea`` packs [F | G | C] as (m, m + 2),
(0, 2) without a filter: one signature for every sea.
"""

from __future__ import annotations

import math

import numpy as np

from analysis.lsl import _kernels as lsl_kernels
from analysis.lsl._kernels import chol_psd
from offshore_gym import models
from offshore_gym.models import _jac_batch, _rhs_batch
from offshore_gym.parallel import keyed_njit

__all__ = ["advance_interval"]

# What the kernels inline (the models' equations, the LSL Cholesky factor): their sources key
# numba's cache (offshore_gym.parallel.keyed_njit), so an edit of either recompiles.
_SOURCES = (models.__file__, lsl_kernels.__file__, __file__)


@keyed_njit(_SOURCES, cache=True)
def _stage(key):
    def _stage(mu, cov, t, p, wave, eps, sea, nodes, wts, scale, work, sc, chol, pts, zq, uq,
               fvec, f, jac, bmat, dmu, dcov, amat, ap):
        _cache_tag = key  # noqa: F841  (a closure cell: part of numba's cache key)
        d = mu.shape[0]
        m = sea.shape[0]
        n = d - 2 - m
        r = nodes.shape[1]  # n + 2, or n + 3 with the sea's force C . s
        q = nodes.shape[0]
        # the reduced mean and covariance of (z, u, C . s), in scaled coordinates
        for i in range(n + 2):
            for j in range(n + 2):
                sc[i, j] = 0.5 * (cov[i, j] + cov[j, i]) / (scale[i] * scale[j])
        fmean = 0.0
        if m > 0:
            for a in range(m):
                fmean += sea[a, m + 1] * mu[n + 2 + a]
            for i in range(n + 2):
                s = 0.0
                for a in range(m):
                    s += sea[a, m + 1] * 0.5 * (cov[n + 2 + a, i] + cov[i, n + 2 + a])
                sc[n + 2, i] = s / (scale[n + 2] * scale[i])
                sc[i, n + 2] = sc[n + 2, i]
            s = 0.0
            for a in range(m):
                for b in range(m):
                    s += sea[a, m + 1] * cov[n + 2 + a, n + 2 + b] * sea[b, m + 1]
            sc[n + 2, n + 2] = s / (scale[n + 2] * scale[n + 2])
        chol_psd(sc, chol)
        force = wave[0] * math.cos(wave[2] * t) + wave[1] * math.sin(wave[2] * t) + wave[3]
        for k in range(q):
            for i in range(r):
                s = 0.0
                for j in range(i + 1):
                    s += chol[i, j] * nodes[k, j]
                pts[k, i] = (mu[i] if i < n + 2 else fmean) + scale[i] * s
            for i in range(n):
                zq[k, i] = pts[k, i]
            uq[k, 0] = pts[k, n]
            uq[k, 1] = pts[k, n + 1]
            fvec[k] = force + (pts[k, n + 2] if m > 0 else 0.0)
        _rhs_batch(zq, fvec, uq, p, f)
        _jac_batch(zq, fvec, uq, p, jac, bmat)
        dmu[:] = 0.0
        amat[:, :] = 0.0
        work[:, :] = 0.0  # Q
        e2 = eps * eps
        for k in range(q):
            w = wts[k]
            for i in range(n):
                dmu[i] += w * f[k, i]
                gi = w * e2 * bmat[k, i, 0]
                for j in range(n):
                    amat[i, j] += w * jac[k, i, j]
                    work[i, j] += gi * bmat[k, j, 0]
                amat[i, n] += w * bmat[k, i, 1]
                amat[i, n + 1] += w * bmat[k, i, 2]
                for a in range(m):
                    amat[i, n + 2 + a] += w * bmat[k, i, 0] * sea[a, m + 1]
        for a in range(m):
            for b in range(m):
                amat[n + 2 + a, n + 2 + b] = sea[a, b]
                work[n + 2 + a, n + 2 + b] = sea[a, m] * sea[b, m]
            s = 0.0
            for b in range(m):
                s += sea[a, b] * mu[n + 2 + b]
            dmu[n + 2 + a] = s
        # dP/dt = Q + A P + (A P)^T, A P over A's nonzero blocks only: the held forces' rows
        # are zero, the sea rows see the sea columns only (as the reference's pa + pa^T)
        for i in range(d):
            k0 = 0 if i < n else n + 2
            for j in range(d):
                s = 0.0
                if i < n or i >= n + 2:
                    for k in range(k0, d):
                        s += amat[i, k] * cov[k, j]
                ap[i, j] = s
        for i in range(d):
            for j in range(d):
                dcov[i, j] = work[i, j] + ap[i, j] + ap[j, i]
    return _stage


@keyed_njit(_SOURCES, cache=True)
def advance_interval(key):
    def advance_interval(y_mu, y_cov, t, h, n_sub, p, wave, eps, sea, nodes, wts, scale):
        """RK4 over ``n_sub`` steps of ``h`` seconds of every augmented Gaussian (in place):
        ``y_mu`` (N, d), ``y_cov`` (N, d, d), start times ``t`` (N,); ``sea`` (m, m + 2)
        the filter [F | G | C].  Returns the first row that became non-finite, or -1."""
        _cache_tag = key  # noqa: F841  (a closure cell: part of numba's cache key)
        big, d = y_mu.shape
        m = sea.shape[0]
        n = d - 2 - m
        q, r = nodes.shape
        work = np.empty((d, d))
        sc = np.empty((r, r))
        chol = np.zeros((r, r))
        pts = np.empty((q, r))
        zq = np.empty((q, n))
        uq = np.empty((q, 2))
        fvec = np.empty(q)
        f = np.empty((q, n))
        jac = np.empty((q, n, n))
        bmat = np.empty((q, n, 3))
        amat = np.zeros((d, d))
        ap = np.empty((d, d))
        km = np.empty((4, d))
        kp = np.empty((4, d, d))
        mu_s = np.empty(d)
        cov_s = np.empty((d, d))
        for row in range(big):
            tt = t[row]
            for _s in range(n_sub):
                for stage in range(4):
                    c = 0.0 if stage == 0 else (h if stage == 3 else 0.5 * h)
                    for i in range(d):
                        mu_s[i] = y_mu[row, i] + (c * km[stage - 1, i] if stage else 0.0)
                        for j in range(d):
                            cov_s[i, j] = y_cov[row, i, j] + (c * kp[stage - 1, i, j] if stage
                                                              else 0.0)
                    _stage(mu_s, cov_s, tt + c, p, wave, eps, sea, nodes, wts, scale, work, sc,
                           chol, pts, zq, uq, fvec, f, jac, bmat, km[stage], kp[stage], amat,
                           ap)
                for i in range(d):
                    y_mu[row, i] += h / 6.0 * (km[0, i] + 2.0 * km[1, i] + 2.0 * km[2, i]
                                               + km[3, i])
                    for j in range(d):
                        y_cov[row, i, j] += h / 6.0 * (kp[0, i, j] + 2.0 * kp[1, i, j]
                                                       + 2.0 * kp[2, i, j] + kp[3, i, j])
                tt += h
            for i in range(d):
                if not math.isfinite(y_mu[row, i]):
                    return row
        return -1
    return advance_interval
