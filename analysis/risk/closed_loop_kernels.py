"""The numba kernels of :class:`analysis.risk.closed_loop.ClosedLoopLSL`: the moment equations
of the state augmented with the held forces and the sea's filter states,
y = (z, u_T, u_L, s), u' = 0, s' = F s + G xi, over one control interval, for a batch of
Gaussians (one per observation), and the whole control loop around them.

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

:func:`closed_loop_run` is the rest of ``ClosedLoopLSL.profile`` per observation: at each
control step the hold (the policy's linearization v + J (z - mu), the clip's statistical
linearization ``clip_moments`` with the Stein gain, the augmented mean and covariance), the
interval's RK4 (:func:`_advance_row`), the exceedance masses and Rice rates at its end
(``_level_terms``), and the bookkeeping (peak, crossings, the stds).  A linear feedback
(v = -K e - K_w (cos phi, sin phi)) runs the whole horizon in one call; any other policy
is linearized by the caller, batched, and passed in for one interval per call.  Its NumPy
reference is ``ClosedLoopLSL(kernel=False)`` (``_hold``, ``_rk4``, ``_masses``); the
normal CDF follows the branches of ``scipy.special.ndtr`` with libm's erf / erfc, so the
two agree to float rounding (tests/analysis/risk/test_closed_loop_kernels.py).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from analysis.lsl import _kernels as lsl_kernels
from analysis.lsl._kernels import chol_psd
from offshore_gym import models
from offshore_gym.models import _jac_batch, _rhs_batch
from offshore_gym.parallel import keyed_njit

__all__ = ["closed_loop_run", "closed_loop_run_parallel"]

# What the kernels inline (the models' equations, the LSL Cholesky factor): their sources key
# numba's cache (offshore_gym.parallel.keyed_njit), so an edit of either recompiles.
_SOURCES = (models.__file__, lsl_kernels.__file__, __file__)
_INV_SQRT_2PI = 1.0 / math.sqrt(2.0 * math.pi)
_SQRT1_2 = math.sqrt(0.5)


@keyed_njit(_SOURCES, cache=True)
def _stage(key):
    def _stage(mu, cov, t, p, wave, eps, sea, nodes, wts, scale, work, sc, chol, pts, zq, uq,
               fvec, f, jac, bmat, dmu, dcov, amat, ap, acc, cols):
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
        for k in range(q):  # the nodes' zero entries skipped (the unscented rule's most)
            for i in range(r):
                acc[i] = 0.0
            for j in range(r):
                nk = nodes[k, j]
                if nk != 0.0:
                    for i in range(j, r):
                        acc[i] += chol[i, j] * nk
            for i in range(r):
                pts[k, i] = (mu[i] if i < n + 2 else fmean) + scale[i] * acc[i]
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
        for i in range(n):
            acc[i] = 0.0  # E[df_i / df_e]
        for k in range(q):
            w = wts[k]
            for i in range(n):
                dmu[i] += w * f[k, i]
                for j in range(n):
                    amat[i, j] += w * jac[k, i, j]
                if e2 != 0.0:  # white noise on the surge force (0 with a sea filter)
                    gi = w * e2 * bmat[k, i, 0]
                    for j in range(n):
                        work[i, j] += gi * bmat[k, j, 0]
                amat[i, n] += w * bmat[k, i, 1]
                amat[i, n + 1] += w * bmat[k, i, 2]
                acc[i] += w * bmat[k, i, 0]
        for i in range(n):
            for a in range(m):
                amat[i, n + 2 + a] = acc[i] * sea[a, m + 1]
        for a in range(m):
            for b in range(m):
                amat[n + 2 + a, n + 2 + b] = sea[a, b]
                work[n + 2 + a, n + 2 + b] = sea[a, m] * sea[b, m]
            s = 0.0
            for b in range(m):
                s += sea[a, b] * mu[n + 2 + b]
            dmu[n + 2 + a] = s
        # dP/dt = Q + A P + (A P)^T, A P over A's nonzero entries only (in increasing
        # column order, as the dense sum): the held forces' rows are zero, the sea rows see
        # the sea columns only, the kinematic rows one velocity each
        for i in range(d):
            nc = 0
            for k in range(d):
                if amat[i, k] != 0.0:
                    cols[nc] = k
                    nc += 1
            for j in range(d):
                ap[i, j] = 0.0
            for c in range(nc):
                k = cols[c]
                a_ik = amat[i, k]
                for j in range(d):
                    ap[i, j] += a_ik * cov[k, j]
        for i in range(d):
            for j in range(d):
                dcov[i, j] = work[i, j] + ap[i, j] + ap[j, i]
    return _stage


@keyed_njit(_SOURCES, cache=True)
def _workspace(key):
    def _workspace(d, r, q, n):
        """Scratch arrays of :func:`_advance_row` for augmented Gaussians of dimension d,
        cubature dimension r with q nodes and n mechanical states."""
        _cache_tag = key  # noqa: F841  (a closure cell: part of numba's cache key)
        return (np.empty((d, d)), np.empty((r, r)), np.zeros((r, r)), np.empty((q, r)),
                np.empty((q, n)), np.empty((q, 2)), np.empty(q), np.empty((q, n)),
                np.empty((q, n, n)), np.empty((q, n, 3)), np.zeros((d, d)), np.empty((d, d)),
                np.empty((4, d)), np.empty((4, d, d)), np.empty(d), np.empty((d, d)),
                np.empty(max(d, r)), np.empty(d, dtype=np.int64))
    return _workspace


@keyed_njit(_SOURCES, cache=True)
def _advance_row(key):
    def _advance_row(y_mu, y_cov, tt, h, n_sub, p, wave, eps, sea, nodes, wts, scale, ws):
        """RK4 over ``n_sub`` steps of ``h`` seconds of one augmented Gaussian (in place):
        ``y_mu`` (d,), ``y_cov`` (d, d) from time ``tt``; ``ws`` of :func:`_workspace`."""
        _cache_tag = key  # noqa: F841  (a closure cell: part of numba's cache key)
        (work, sc, chol, pts, zq, uq, fvec, f, jac, bmat, amat, ap, km, kp, mu_s, cov_s, acc,
         cols) = ws
        d = y_mu.shape[0]
        for _s in range(n_sub):
            for stage in range(4):
                c = 0.0 if stage == 0 else (h if stage == 3 else 0.5 * h)
                for i in range(d):
                    mu_s[i] = y_mu[i] + (c * km[stage - 1, i] if stage else 0.0)
                    for j in range(d):
                        cov_s[i, j] = y_cov[i, j] + (c * kp[stage - 1, i, j] if stage
                                                     else 0.0)
                _stage(mu_s, cov_s, tt + c, p, wave, eps, sea, nodes, wts, scale, work, sc,
                       chol, pts, zq, uq, fvec, f, jac, bmat, km[stage], kp[stage], amat, ap,
                       acc, cols)
            for i in range(d):
                y_mu[i] += h / 6.0 * (km[0, i] + 2.0 * km[1, i] + 2.0 * km[2, i] + km[3, i])
                for j in range(d):
                    y_cov[i, j] += h / 6.0 * (kp[0, i, j] + 2.0 * kp[1, i, j]
                                              + 2.0 * kp[2, i, j] + kp[3, i, j])
            tt += h
    return _advance_row


# --- the control step (hold) and the exceedance terms, for closed_loop_run ----------------------
@njit(cache=True, inline="always")
def _ndtr(x):
    """The standard normal CDF, in the branches of scipy.special.ndtr (cephes)."""
    z = x * _SQRT1_2
    a = abs(z)
    if a < _SQRT1_2:
        return 0.5 + 0.5 * math.erf(z)
    y = 0.5 * math.erfc(a)
    return 1.0 - y if z > 0.0 else y


@njit(cache=True, inline="always")
def _clip_moments(m, s):
    """(E[sat v], Var[sat v], P(|v| < 1)) of v ~ N(m, s^2): ``closed_loop.clip_moments``."""
    if s <= 0.0:
        return min(max(m, -1.0), 1.0), 0.0, 1.0 if abs(m) < 1.0 else 0.0
    a, b = (-1.0 - m) / s, (1.0 - m) / s
    pa, pb = _ndtr(a), _ndtr(b)
    fa, fb = math.exp(-0.5 * a * a) * _INV_SQRT_2PI, math.exp(-0.5 * b * b) * _INV_SQRT_2PI
    delta = pb - pa
    mean = -pa + (1.0 - pb) + m * delta + s * (fa - fb)
    second = (pa + (1.0 - pb) + (m * m + s * s) * delta + 2.0 * m * s * (fa - fb)
              + s * s * (a * fa - b * fb))
    return mean, max(second - mean * mean, 0.0), delta


@njit(cache=True, inline="always")
def _positive_part(mu, s):
    """E[max(Y, 0)] of Y ~ N(mu, s^2): ``closed_loop._positive_part``."""
    if s > 0.0:
        r = mu / s
        return mu * _ndtr(r) + s * math.exp(-0.5 * r * r) * _INV_SQRT_2PI
    return max(mu, 0.0)


@njit(cache=True, inline="always")
def _level_terms(m, var, mv, vv, c, lim):
    """(P(|x| > lim), Rice rate of outcrossings of +-lim) of a Gaussian (x, x'):
    ``closed_loop._level_terms``."""
    vpos = max(var, 1e-300)
    sx = math.sqrt(vpos)
    tail = _ndtr((m - lim) / sx) + _ndtr((-lim - m) / sx)
    sv = math.sqrt(max(vv - c * c / vpos, 0.0))
    rate = 0.0
    for sign in (1.0, -1.0):
        level = sign * lim
        u = (level - m) / sx
        dens = math.exp(-0.5 * u * u) * _INV_SQRT_2PI / sx
        rate += dens * _positive_part(sign * (mv + c / vpos * (level - m)), sv)
    return tail, rate


@njit(cache=True, inline="always")
def _masses(mu, cov, z_eq, x_crit, alpha_crit, col_a):
    """(P(exceedance now), total Rice rate) of the Gaussian of z: ``ClosedLoopLSL._masses``."""
    half = z_eq.shape[0] // 2
    p_x, r_x = _level_terms(mu[0] - z_eq[0], cov[0, 0], mu[half], cov[half, half],
                            cov[0, half], x_crit)
    if col_a < 0:
        return p_x, r_x
    av = col_a + half
    p_a, r_a = _level_terms(mu[col_a], cov[col_a, col_a], mu[av], cov[av, av], cov[col_a, av],
                            alpha_crit)
    return 1.0 - (1.0 - p_x) * (1.0 - p_a), r_x + r_a


@njit(cache=True, inline="always")
def _hold(mu, cov, v, ju, obs_index, bf, y_mu, y_cov, jac, pj, gc, caa, mom):
    """The augmented Gaussian (y_mu, y_cov) of (z, u, s) from the carried (mu, cov) of (z, s)
    and the policy's (v (n_act,), ju (n_act, n)) at its mean: ``ClosedLoopLSL._hold``.
    Scratch: jac, gc (n_act, n + m), pj (n + m, n_act), caa (n_act, n_act), mom (3, n_act)."""
    nm = mu.shape[0]
    n_act, n = ju.shape
    jac[:, :] = 0.0  # d v / d (z, s), kernel order
    for a in range(n_act):
        for j in range(n):
            jac[a, obs_index[j]] = ju[a, j]
    for i in range(nm):  # Cov(x, v)
        for a in range(n_act):
            s = 0.0
            for k in range(nm):
                s += cov[i, k] * jac[a, k]
            pj[i, a] = s
    for a in range(n_act):
        s2 = 0.0
        for i in range(nm):
            s2 += jac[a, i] * pj[i, a]
        mom[0, a], mom[1, a], mom[2, a] = _clip_moments(v[a], math.sqrt(max(s2, 0.0)))
    for a in range(n_act):  # G cov with G = gain J (Stein)
        for k in range(nm):
            s = 0.0
            for j in range(nm):
                s += mom[2, a] * jac[a, j] * cov[j, k]
            gc[a, k] = s
    for a in range(n_act):
        for b in range(n_act):
            s = 0.0
            for k in range(nm):
                s += gc[a, k] * (mom[2, b] * jac[b, k])
            caa[a, b] = s
    for a in range(n_act):  # the clip's remaining variance, independent
        caa[a, a] += max(mom[1, a] - caa[a, a], 0.0)
    for i in range(nm):
        yi = i if i < n else i + 2
        y_mu[yi] = mu[i]
        for j in range(nm):
            y_cov[yi, j if j < n else j + 2] = cov[i, j]
        for c in range(2):  # Cov(x, u) = Cov(x, sat v) B^T
            s = 0.0
            for a in range(n_act):
                s += pj[i, a] * mom[2, a] * bf[c, a]
            y_cov[yi, n + c] = s
            y_cov[n + c, yi] = s
    for c in range(2):
        s = 0.0
        for a in range(n_act):
            s += mom[0, a] * bf[c, a]
        y_mu[n + c] = s
        for e in range(2):
            s = 0.0
            for a in range(n_act):
                for b in range(n_act):
                    s += bf[c, a] * caa[a, b] * bf[e, b]
            y_cov[n + c, n + e] = s


@keyed_njit(_SOURCES, cache=True)
def _row_scratch(key):
    def _row_scratch(d, r, q, n, nm, n_act):
        """Scratch arrays of :func:`_run_row` (those of :func:`_advance_row` first)."""
        _cache_tag = key  # noqa: F841  (a closure cell: part of numba's cache key)
        return (_workspace(d, r, q, n), np.empty(d), np.empty((d, d)), np.empty((n_act, nm)),
                np.empty((nm, n_act)), np.empty((n_act, nm)), np.empty((n_act, n_act)),
                np.empty((3, n_act)), np.empty(n_act), np.empty((n_act, n)))
    return _row_scratch


@keyed_njit(_SOURCES, cache=True)
def _run_row(key):
    def _run_row(row, scratch, mu, cov, t, k0, k1, v, ju, gains, obs_index, obs_high, omega,
                 z_eq, bf, limits, t_c, h, n_sub, p, wave, eps, sea, nodes, wts, scale, peak,
                 lam, rate_prev, means, stds, sea_std):
        """Control intervals k0 .. k1 - 1 of observation ``row`` (:func:`closed_loop_run`);
        False if its Gaussian became non-finite (``t[row]`` then holds the time reached)."""
        _cache_tag = key  # noqa: F841  (a closure cell: part of numba's cache key)
        ws, y_mu, y_cov, jac, pj, gc, caa, mom, vr, jr = scratch
        n = z_eq.shape[0]
        m = sea.shape[0]
        n_act = bf.shape[1]
        nm = mu.shape[1]
        x_crit, alpha_crit, col_a = limits[0], limits[1], int(limits[2])
        linear = gains.shape[0] > 0
        x, c = mu[row], cov[row]
        if k0 == 0:  # the start: a known z, the sea's stationary law
            e_x = abs(x[0] - z_eq[0]) > x_crit
            if col_a >= 0:
                e_x = e_x or abs(x[col_a] - z_eq[col_a]) > alpha_crit
            peak[row] = 1.0 if e_x else 0.0
            lam[row] = 0.0
            rate_prev[row] = _masses(x, c, z_eq, x_crit, alpha_crit, col_a)[1]
            for i in range(n):
                means[0, row, i] = x[i]
                stds[0, row, i] = 0.0
            s = 0.0
            for a in range(m):
                for b in range(m):
                    s += sea[a, m + 1] * c[n + a, n + b] * sea[b, m + 1]
            sea_std[0, row] = math.sqrt(max(s, 0.0))
        tt = t[row]
        for k in range(k0, k1):
            if linear:  # v = -K obs - K_w (cos, sin) at the mean, J = -K
                cph, sph = math.cos(omega * tt), math.sin(omega * tt)
                for a in range(n_act):
                    s = 0.0
                    for j in range(n):
                        o = x[obs_index[j]] - z_eq[obs_index[j]]
                        o = min(obs_high[j], max(-obs_high[j], o))
                        s += o * gains[a, j]
                        jr[a, j] = -gains[a, j]
                    vr[a] = -s - (cph * gains[a, n] + sph * gains[a, n + 1])
                _hold(x, c, vr, jr, obs_index, bf, y_mu, y_cov, jac, pj, gc, caa, mom)
            else:
                _hold(x, c, v[row], ju[row], obs_index, bf, y_mu, y_cov, jac, pj, gc, caa,
                      mom)
            _advance_row(y_mu, y_cov, tt, h, n_sub, p, wave, eps, sea, nodes, wts, scale,
                         ws)
            tt += t_c
            pk, rate = _masses(y_mu, y_cov, z_eq, x_crit, alpha_crit, col_a)
            lam[row] += 0.5 * t_c * (rate + rate_prev[row])
            rate_prev[row] = rate
            ok = True
            for i in range(nm):  # drop the held forces
                yi = i if i < n else i + 2
                x[i] = y_mu[yi]
                ok = ok and math.isfinite(x[i])
                for j in range(nm):
                    c[i, j] = y_cov[yi, j if j < n else j + 2]
                    ok = ok and math.isfinite(c[i, j])
            if not ok:
                t[row] = tt
                return False
            peak[row] = max(peak[row], pk)
            for i in range(n):
                means[k + 1, row, i] = x[i]
                stds[k + 1, row, i] = math.sqrt(max(c[i, i], 0.0))
            s = 0.0
            for a in range(m):
                for b in range(m):
                    s += sea[a, m + 1] * c[n + a, n + b] * sea[b, m + 1]
            sea_std[k + 1, row] = math.sqrt(max(s, 0.0))
        t[row] = tt
        return True
    return _run_row


@keyed_njit(_SOURCES, cache=True)
def closed_loop_run(key):
    def closed_loop_run(mu, cov, t, k0, k1, v, ju, gains, obs_index, obs_high, omega, z_eq,
                        bf, limits, t_c, h, n_sub, p, wave, eps, sea, nodes, wts, scale,
                        peak, lam, rate_prev, means, stds, sea_std):
        """Control intervals k0 .. k1 - 1 of the closed-loop LSL for every observation's
        Gaussian: at each control step the hold (the policy's linearization, the clip's
        statistical linearization), the RK4 moment equations over the interval
        (:func:`_advance_row`), the exceedance masses and Rice rates at its end, and the
        bookkeeping of ``ClosedLoopLSL.profile`` (the reference, in NumPy).

        ``mu`` (N, n + m), ``cov`` (N, n + m, n + m): the carried Gaussians of (z, s), and
        ``t`` (N,) their times, advanced in place.  The policy: ``gains`` (n_act, n + 2) =
        [K | K_w] of v = -K e_user - K_w (cos phi, sin phi), the whole range k0 .. k1 in
        this call (the observation formed here as ``policy_observations``); or, with
        ``gains`` of no rows, the given v (N, n_act) and J (N, n_act, n) at the current
        means (one interval, k1 = k0 + 1).  ``limits`` = (x_crit, alpha_crit, alpha
        column or -1).  Outputs: ``peak``, ``lam``, ``rate_prev`` (N,), ``means``,
        ``stds`` (n_h + 1, N, n) and ``sea_std`` (n_h + 1, N) at rows k + 1 (with k0 = 0
        also the start, row 0).  Returns the first observation whose Gaussian became
        non-finite, or -1."""
        _cache_tag = key  # noqa: F841  (a closure cell: part of numba's cache key)
        big, nm = mu.shape
        n = z_eq.shape[0]
        q, r = nodes.shape
        scratch = _row_scratch(nm + 2, r, q, n, nm, bf.shape[1])
        for row in range(big):
            if not _run_row(row, scratch, mu, cov, t, k0, k1, v, ju, gains, obs_index,
                            obs_high, omega, z_eq, bf, limits, t_c, h, n_sub, p, wave, eps,
                            sea, nodes, wts, scale, peak, lam, rate_prev, means, stds,
                            sea_std):
                return row
        return -1
    return closed_loop_run


@keyed_njit(_SOURCES, cache=True, parallel=True)
def closed_loop_run_parallel(key):
    def closed_loop_run_parallel(mu, cov, t, k0, k1, v, ju, gains, obs_index, obs_high, omega, z_eq,
                        bf, limits, t_c, h, n_sub, p, wave, eps, sea, nodes, wts, scale,
                        peak, lam, rate_prev, means, stds, sea_std):
        """:func:`closed_loop_run` with the observations spread over numba's threads
        (``prange``, scratch arrays per observation).  Every observation's Gaussian is
        advanced on its own, so the results are bit for bit those of the serial kernel
        whatever the number of threads; the return is the first non-finite observation,
        or -1 (here every observation is advanced, the serial kernel stops at it)."""
        _cache_tag = key  # noqa: F841  (a closure cell: part of numba's cache key)
        big, nm = mu.shape
        n = z_eq.shape[0]
        q, r = nodes.shape
        ok = np.ones(big, dtype=np.bool_)
        for row in prange(big):
            scratch = _row_scratch(nm + 2, r, q, n, nm, bf.shape[1])
            ok[row] = _run_row(row, scratch, mu, cov, t, k0, k1, v, ju, gains, obs_index,
                               obs_high, omega, z_eq, bf, limits, t_c, h, n_sub, p, wave, eps,
                               sea, nodes, wts, scale, peak, lam, rate_prev, means, stds,
                               sea_std)
        for row in range(big):
            if not ok[row]:
                return row
        return -1
    return closed_loop_run_parallel
