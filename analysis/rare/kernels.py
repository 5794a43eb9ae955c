"""Given-noise integrators: a path as a function of its standard normals.

Subset simulation moves through the space of the discretized noise, so it needs the
model evaluated from a given array of standard normals instead of from a random stream.
:func:`advance_given` is the project's step (the same RK4 / Heun / Euler-Maruyama with
the white-noise force held constant over a step as in :mod:`offshore_gym.integrators`,
the same equations through :func:`offshore_gym.models.barge_accel` and
:func:`~offshore_gym.models.crane_accel`, the same order of floating-point operations):
with the normals ``offshore_gym.rng.normal(key, paths, steps)`` it reproduces
``Simulator.run`` with that key bitwise (``tests/analysis/rare/test_kernels.py``).
:func:`draw_normals` turns counter-based streams into those arrays.

:func:`oscillator_advance` is the Au & Beck (2001) benchmark oscillator
x'' + 2 zeta omega x' + omega^2 x = W'(t), integrated by the same RK4 with the force
``scale * normal`` constant over each step (``scale = sqrt(2 pi S / dt)`` for white noise
of two-sided spectral intensity S).

Kernels validate nothing (the callers do) and write into their arguments.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from offshore_gym import integrators, models, rng
from offshore_gym.integrators import (
    EM,
    HEUN,
    NOISE_FILTERED,
    NOISE_JONSWAP,
    W_A,
    W_EPS,
    W_FK,
    W_FL,
    W_FW,
    W_KI,
    W_KR,
    W_MEAN,
    W_NOISE,
    W_OMEGA,
    jonswap_force,
)
from offshore_gym.models import barge_accel, crane_accel
from offshore_gym.parallel import keyed_njit
from offshore_gym.rng import normal_draw

__all__ = ["advance_given", "draw_normals", "oscillator_advance"]

# What the kernels inline (the ziggurat, the models' equations, the integrators' constants):
# their sources key numba's cache (offshore_gym.parallel.keyed_njit), so an edit recompiles.
_SOURCES = (rng.__file__, models.__file__, integrators.__file__, __file__)


@keyed_njit(_SOURCES, cache=True)
def draw_normals(key):
    def draw_normals(streams, k0, n_steps, out):
        """out[i, n] = normal draw k0 + n of stream ``streams[i]`` (what the simulator draws)."""
        _cache_tag = key  # noqa: F841  (a closure cell: part of numba's cache key)
        for i in range(streams.shape[0]):
            for n in range(n_steps):
                out[i, n] = normal_draw(streams[i], k0 + n)
    return draw_normals


@keyed_njit(_SOURCES, cache=True)
def _tables(key):
    def _tables(t_start, k0, dt, n_steps, w, jfreq, jons):
        # harmonic force and the JONSWAP basis at the half steps, from the global step index
        # (the formulas of offshore_gym.integrators, so the times and values are bitwise equal)
        _cache_tag = key  # noqa: F841  (a closure cell: part of numba's cache key)
        n_half = 2 * n_steps + 1
        nh = jfreq.shape[0] if jons else 0
        table = np.empty(n_half)
        cs = np.empty((n_half, nh))
        sn = np.empty((n_half, nh))
        for j in range(n_half):
            tj = t_start + (k0 + 0.5 * j) * dt
            table[j] = (
                w[W_A] * (w[W_KR] * np.cos(w[W_OMEGA] * tj) + w[W_KI] * np.sin(w[W_OMEGA] * tj))
                + w[W_MEAN]
            )
            for k in range(nh):
                cs[j, k] = np.cos(jfreq[k] * tj)
                sn[j, k] = np.sin(jfreq[k] * tj)
        return table, cs, sn
    return _tables


@njit(cache=True, inline="always")
def _force(table, cs, sn, ca, cb, j, jons):
    # the JONSWAP sum of the simulator's kernels (grouped fused multiply-adds): the same
    # routine, so the forces are bitwise theirs; ca, cb (K, 1) hold the path's coefficients
    if not jons:
        return table[j]
    return jonswap_force(table[j], cs, sn, j, ca, cb, 0)


@njit(cache=True, inline="always")
def _rates(y, fw, s, ut, ul, p, w, filt, crane, out):
    # rates of the internal state y = (X, [alpha,] X', [alpha',] [w1, w2])
    nm = 4 if crane else 2
    if filt:
        w1, w2 = y[nm], y[nm + 1]
        wf = w[W_FW]
        out[nm], out[nm + 1] = w2, -wf * wf * w1 - 2.0 * w[W_FL] * wf * w2 + s
        fr = w[W_FK] * w2
    else:
        fr = s
    if crane:
        out[0], out[1] = y[2], y[3]
        out[2], out[3] = crane_accel(y[0], y[1], y[2], y[3], fw + fr + ut, ul, p)
    else:
        out[0] = y[1]
        out[1] = barge_accel(y[0], y[1], fw + fr + ut, p)


@keyed_njit(_SOURCES, cache=True)
def advance_given(key):
    def advance_given(z, t_start, k0, n_steps, dt, p, w, scheme, crane, normals, u, jfreq, jamp,
                      phases):
        """Advance every path of ``z`` (N, n_states) in place by ``n_steps`` steps.

        As :func:`offshore_gym.integrators.advance_barge` / ``advance_crane`` except that the
        standard normal of path i at step k0 + n is ``normals[i, n]`` (N, n_steps).  ``crane``
        selects Model B; ``u`` is (N or 1, 2); ``phases`` (N, n_harmonics) for the JONSWAP sea.
        """
        _cache_tag = key  # noqa: F841  (a closure cell: part of numba's cache key)
        kind = int(w[W_NOISE])
        filt = kind == NOISE_FILTERED
        jons = kind == NOISE_JONSWAP
        scale = w[W_EPS] / np.sqrt(dt)
        stoch = w[W_EPS] > 0.0
        ny = z.shape[1]
        table, cs, sn = _tables(t_start, k0, dt, n_steps, w, jfreq, jons)
        nh = jfreq.shape[0] if jons else 0
        ca, cb = np.empty((nh, 1)), np.empty((nh, 1))
        y, tmp = np.empty(ny), np.empty(ny)
        k1, k2, k3, k4 = np.empty(ny), np.empty(ny), np.empty(ny), np.empty(ny)
        h, hh = dt, 0.5 * dt
        for i in range(z.shape[0]):
            for j in range(ny):
                y[j] = z[i, j]
            iu = i if u.shape[0] > 1 else 0
            ut, ul = u[iu, 0], u[iu, 1]
            for k in range(nh):
                ca[k, 0] = jamp[k] * np.cos(phases[i, k])
                cb[k, 0] = jamp[k] * np.sin(phases[i, k])
            for n in range(n_steps):
                s = scale * normals[i, n] if stoch else 0.0
                f0 = _force(table, cs, sn, ca, cb, 2 * n, jons)
                _rates(y, f0, s, ut, ul, p, w, filt, crane, k1)
                if scheme == EM:
                    for j in range(ny):
                        y[j] = y[j] + h * k1[j]
                    continue
                f2 = _force(table, cs, sn, ca, cb, 2 * n + 2, jons)
                if scheme == HEUN:
                    for j in range(ny):
                        tmp[j] = y[j] + h * k1[j]
                    _rates(tmp, f2, s, ut, ul, p, w, filt, crane, k2)
                    for j in range(ny):
                        y[j] += hh * (k1[j] + k2[j])
                    continue
                f1 = _force(table, cs, sn, ca, cb, 2 * n + 1, jons)
                for j in range(ny):
                    tmp[j] = y[j] + hh * k1[j]
                _rates(tmp, f1, s, ut, ul, p, w, filt, crane, k2)
                for j in range(ny):
                    tmp[j] = y[j] + hh * k2[j]
                _rates(tmp, f1, s, ut, ul, p, w, filt, crane, k3)
                for j in range(ny):
                    tmp[j] = y[j] + h * k3[j]
                _rates(tmp, f2, s, ut, ul, p, w, filt, crane, k4)
                for j in range(ny):
                    y[j] += h / 6.0 * (k1[j] + 2.0 * (k2[j] + k3[j]) + k4[j])
            for j in range(ny):
                z[i, j] = y[j]
    return advance_given


@njit(cache=True)
def oscillator_advance(z, normals, omega, zeta, scale, dt, max_abs):
    """RK4 steps of x'' + 2 zeta omega x' + omega^2 x = scale * normals[i, n].

    ``z`` (N, 2) holds (x, x') and is advanced in place by ``normals.shape[1]`` steps;
    ``max_abs`` (N,) receives the running max of |x| after each step.
    """
    c, k = 2.0 * zeta * omega, omega * omega
    h, hh = dt, 0.5 * dt
    for i in range(z.shape[0]):
        x, v, m = z[i, 0], z[i, 1], max_abs[i]
        for n in range(normals.shape[1]):
            s = scale * normals[i, n]
            a1 = s - c * v - k * x
            x2, v2 = x + hh * v, v + hh * a1
            a2 = s - c * v2 - k * x2
            x3, v3 = x + hh * v2, v + hh * a2
            a3 = s - c * v3 - k * x3
            x4, v4 = x + h * v3, v + h * a3
            a4 = s - c * v4 - k * x4
            x += h / 6.0 * (v + 2.0 * (v2 + v3) + v4)
            v += h / 6.0 * (a1 + 2.0 * (a2 + a3) + a4)
            m = max(m, abs(x))
        z[i, 0], z[i, 1], max_abs[i] = x, v, m
