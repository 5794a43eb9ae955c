"""lsl_risk(method="mixture"): the tail masses of the propagated Gaussian mixture."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.optimize import brentq
from scipy.special import ndtr

from analysis.lsl.mixture import GaussianMixture
from analysis.lsl.propagate import LSLOptions, propagate
from analysis.lsl.risk import lsl_risk
from offshore_gym import BargeParams, WaveForcing

# the oracle of tests/analysis/lsl/test_lsl.py: hardening Duffing under white noise,
# m X'' + c X' + k X + k3 X^3 = eps xi, m = k = k3 = 1, c = 0.2, eps^2 = 2 c k;
# exact stationary law p(X, V) ~ exp(-(V^2/2 + X^2/2 + X^4/4))
DUFFING = BargeParams(mass=1.0, added_mass=0.0, c1=1.0, c2=0.0, c3=1.0, drag_coefficient=0.0,
                      radiation_damping=0.2)
DUFFING_EPS = math.sqrt(0.4)
WHITE = WaveForcing(wave_amplitude=0.0, wave_period=math.pi)


def _exact_threshold(p: float) -> float:
    """b with P(|X| > b) = p under the exact stationary law (quadrature)."""
    g = lambda x: math.exp(-(0.5 * x * x + 0.25 * x**4))  # noqa: E731
    z = quad(g, -np.inf, np.inf)[0]
    return brentq(lambda b: 2.0 * quad(g, b, np.inf)[0] / z - p, 0.5, 5.0)


def _direct_tails(mix: GaussianMixture, d: int, lim: float, c: float) -> float:
    """sum_i w_i [Phi((-lim - m_i) / s_i) + Phi((m_i - lim) / s_i)], m_i centred at c."""
    m = mix.means[:, d] - c
    s = np.sqrt(mix.covs[:, d, d])
    return float(np.sum(mix.weights * (ndtr((-lim - m) / s) + ndtr((m - lim) / s))))


def test_mixture_tail_at_duffing_stationarity_is_exact_where_the_gaussian_is_not():
    # from a known state (Dirac at 0) over 40 s: the switch to the stationary mixture comes
    # near t = 20 s (test_lsl.py).  Measured at b_1e-3: mixture x1.000, single Gaussian
    # x4.83 (the equivalent linearization's variance is 7.2 % low, yet its tail is heavy
    # because the true law's X^4 term cuts the tail off)
    b3 = _exact_threshold(1e-3)
    kw = dict(eps=DUFFING_EPS, dt=0.1)
    gauss = lsl_risk(DUFFING, WHITE, np.zeros(2), 0.0, 40.0, {0: b3}, reduce="final", **kw)
    mix = lsl_risk(DUFFING, WHITE, np.zeros(2), 0.0, 40.0, {0: b3}, reduce="final",
                   method="mixture", **kw)
    assert gauss[0] / 1e-3 > 3.0
    assert 1 / 1.5 <= mix[0] / 1e-3 <= 1.5
    # the path holds the stationary mixture after the switch: its last row is "final",
    # its start is the Dirac (no mass beyond b), and "max" is the path's maximum
    path = lsl_risk(DUFFING, WHITE, np.zeros(2), 0.0, 40.0, {0: b3}, reduce="path",
                    method="mixture", **kw)
    assert path.shape == (401, 1) and path[0, 0] == 0.0
    assert path[-1, 0] == mix[0] and np.all(path[-100:, 0] == mix[0])
    # a start at the exact law's moments reaches the same held mixture's tail
    var_x = quad(lambda x: x * x * math.exp(-(0.5 * x * x + 0.25 * x**4)), -np.inf, np.inf)[0] \
        / quad(lambda x: math.exp(-(0.5 * x * x + 0.25 * x**4)), -np.inf, np.inf)[0]
    moments = lsl_risk(DUFFING, WHITE, np.zeros(2), 0.0, 40.0, {0: b3}, reduce="final",
                       method="mixture", cov0=np.diag([var_x, 1.0]), **kw)
    assert 1 / 1.5 <= moments[0] / 1e-3 <= 1.5


def test_wave_forced_mixture_risk_is_the_sum_over_propagate_components():
    # the barge in waves from rest for 10 s: splits happen (test_lsl.py), and every row of
    # the path is the weighted sum of the components' exact normal tails
    bp, forcing = BargeParams(), WaveForcing(sigma=0.01)
    z0, std = np.array([0.1, 0.0]), np.array([0.02, 0.01])
    thr = {0: 0.3, 1: (0.1, 0.02)}
    opts = LSLOptions(max_components=8)
    path = lsl_risk(bp, forcing, z0, 1.0, 10.0, thr, cov0=std, reduce="path",
                    method="mixture", options=opts)
    res = propagate(bp, forcing, GaussianMixture.single(z0, np.diag(std**2)), 1.0, 10.0, opts)
    assert res.stats["splits"] > 0 and res.mixtures[-1].n_components > 1
    assert np.all(np.isfinite(path)) and path.shape == (len(res.mixtures), 2)
    assert path[-1].min() > 0.0
    for col, (d, lim, c) in enumerate([(0, 0.3, 0.0), (1, 0.1, 0.02)]):
        direct = np.array([_direct_tails(m, d, lim, c) for m in res.mixtures])
        np.testing.assert_allclose(path[:, col], direct, rtol=1e-12, atol=1e-15)
    top = lsl_risk(bp, forcing, z0, 1.0, 10.0, thr, cov0=std, method="mixture", options=opts)
    np.testing.assert_array_equal(top, path.max(axis=0))
    final = lsl_risk(bp, forcing, z0, 1.0, 10.0, thr, cov0=std, reduce="final",
                     method="mixture", options=opts)
    np.testing.assert_allclose(final, path[-1], rtol=1e-12, atol=1e-15)


def test_method_and_options_are_validated():
    bp, forcing = BargeParams(), WaveForcing(sigma=0.01)
    with pytest.raises(ValueError, match="method"):
        lsl_risk(bp, forcing, np.zeros(2), 0.0, 1.0, {0: 0.1}, method="mixtures")
    with pytest.raises(ValueError, match="options"):
        lsl_risk(bp, forcing, np.zeros(2), 0.0, 1.0, {0: 0.1}, options=LSLOptions())
    with pytest.raises(TypeError, match="options"):
        lsl_risk(bp, forcing, np.zeros(2), 0.0, 1.0, {0: 0.1}, method="mixture",
                 options={"dt": 0.1})
