"""Tests of the Gaussian-mixture propagation (analysis.lsl: mixture, moments, propagate, risk)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.linalg import expm, solve_continuous_lyapunov
from scipy.optimize import brentq

from analysis.lsl.mixture import (
    DEMARS_VARIANCE_RATIO,
    GaussianMixture,
    merge_costs,
    merge_pair,
    mode,
    nearest_spd,
    prune,
    split_component,
)
from analysis.lsl.moments import cubature_rule, gaussian_expectations, moment_rates
from analysis.lsl.propagate import LSLOptions, propagate
from analysis.lsl.risk import lsl_risk
from analysis.lsl.stationary import (
    _lattice,
    closure_fixed_point,
    relaxation,
    stationary_mixture,
    weak_residual,
)
from analysis.lsl.weights import (
    fokker_planck_residual_matrix,
    fokker_planck_weights,
    galerkin_weight_rates,
)
from offshore_gym import BargeParams, CraneParams, WaveForcing
from offshore_gym.models import equilibrium, jacobian

NO_SPLIT = LSLOptions(split_limit=math.inf, merge=None)


def _random_mixture(rng, k=4, n=4):
    w = rng.random(k) + 0.1
    mu = rng.normal(size=(k, n))
    a = rng.normal(size=(k, n, n))
    cov = a @ a.transpose(0, 2, 1) + 0.1 * np.eye(n)
    return GaussianMixture(w / w.sum(), mu, cov)


# --- closed-form expectations ------------------------------------------------------------------
@pytest.mark.parametrize("m,s", [(0.0, 1.0), (0.7, 0.3), (-1.3, 2.0), (3.0, 0.5), (-0.2, 1e-3)])
def test_closed_form_expectations_match_quadrature(m, s):
    ex = gaussian_expectations(np.array([m]), np.array([s]))
    pdf = lambda x: math.exp(-0.5 * ((x - m) / s) ** 2) / (s * math.sqrt(2 * math.pi))  # noqa: E731
    pts = [0.0, m]
    for key, g in [("x2", lambda x: x * x), ("x3", lambda x: x**3),
                   ("x_abs_x", lambda x: x * abs(x)), ("abs_x", abs)]:
        lo, hi = m - 12 * s, m + 12 * s
        val = quad(lambda x, g=g: g(x) * pdf(x), lo, hi, points=[p for p in pts if lo < p < hi],
                   epsabs=1e-13, epsrel=1e-12, limit=200)[0]
        assert ex[key][0] == pytest.approx(val, rel=1e-9, abs=1e-12), key


def test_closed_form_rates_match_high_order_cubature():
    # barge with every nonlinearity on (c2 != 0, drag): closed form vs Gauss-Hermite order 24.
    # The means sit > 6 standard deviations from the kinks of X|X| and |X'|X' at 0, where
    # the integrands are smooth and Gauss-Hermite converges fast (across a kink it would
    # converge only algebraically); the closed form near 0 is tested against quad above.
    bp = dataclasses.replace(BargeParams(), c2=2.0e5, drag_coefficient=0.8)
    mu = np.array([[2.0, -1.5], [-2.5, 1.8]])
    cov = np.array([[[0.08, 0.02], [0.02, 0.05]], [[0.1, -0.01], [-0.01, 0.06]]])
    a = moment_rates(bp, mu, cov, 1.0e5, 1.0e5, "closed_form")
    rule = cubature_rule("gauss_hermite", 2, 24)
    b = moment_rates(bp, mu, cov, 1.0e5, 1.0e5, "gauss_hermite", rule)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_allclose(x, y, rtol=1e-6, atol=1e-9 * np.abs(y).max())


def test_cubature_rules_integrate_gaussian_moments():
    for kind in ("gauss_hermite", "unscented"):
        x, w = cubature_rule(kind, 4, 3)
        assert w.sum() == pytest.approx(1.0)
        np.testing.assert_allclose(w @ x, 0.0, atol=1e-14)
        np.testing.assert_allclose(np.einsum("q,qi,qj->ij", w, x, x), np.eye(4), atol=1e-13)
        np.testing.assert_allclose(w @ x**4, 3.0, rtol=1e-13)


# --- linear system: exact Gaussian ---------------------------------------------------------------
def _linear_barge():
    base = BargeParams()
    zeta = 0.2  # heavier damping than the operating point so that t = 200 s is stationary
    b_x = 2 * zeta * base.surge_mass * base.natural_frequency
    return dataclasses.replace(base, c2=0.0, c3=0.0, drag_coefficient=0.0, radiation_damping=b_x)


def _linear_exact(bp, forcing, eps, z0, p0, t0, t):
    m = bp.surge_mass
    a = np.array([[0.0, 1.0], [-bp.c1 / m, -bp.radiation_damping / m]])
    om, amp = forcing.omega, forcing.wave_amplitude
    # augmented state [X, X', cos(Omega t), sin(Omega t), 1]: the mean is exactly expm(M t) y0
    big = np.zeros((5, 5))
    big[:2, :2] = a
    big[1, 2:] = [amp * forcing.k_r / m, amp * forcing.k_i / m, forcing.mean_force / m]
    big[2, 3], big[3, 2] = -om, om
    y = expm(big * (t - t0)) @ np.r_[z0, math.cos(om * t0), math.sin(om * t0), 1.0]
    q = np.array([[0.0, 0.0], [0.0, (eps / m) ** 2]])
    p_inf = solve_continuous_lyapunov(a, -q)
    e = expm(a * (t - t0))
    return y[:2], p_inf + e @ (p0 - p_inf) @ e.T, p_inf


def test_linear_system_matches_exact_transient_and_lyapunov():
    bp = _linear_barge()
    forcing = WaveForcing(sigma=0.01)
    eps = forcing.epsilon
    z0, p0 = np.array([0.3, -0.1]), np.diag([0.04, 0.01])
    t0 = 1.3
    res = propagate(bp, forcing, GaussianMixture.single(z0, p0), t0, 16.0, LSLOptions(), eps=None)
    assert res.stats["splits"] == 0 and res.mixtures[-1].n_components == 1
    mu_x, p_x, _ = _linear_exact(bp, forcing, eps, z0, p0, t0, t0 + 16.0)
    np.testing.assert_allclose(res.means()[-1], mu_x, rtol=1e-6, atol=1e-6 * np.abs(mu_x).max())
    np.testing.assert_allclose(res.covariances()[-1], p_x, rtol=1e-6, atol=1e-6 * np.abs(p_x).max())
    # stationary covariance: the continuous Lyapunov equation, and the closed forms of MODEL 6
    res = propagate(bp, forcing, GaussianMixture.single(z0, p0), t0, 200.0, NO_SPLIT,
                    record_every=10**6)
    _, _, p_inf = _linear_exact(bp, forcing, eps, z0, p0, t0, t0 + 200.0)
    np.testing.assert_allclose(res.covariances()[-1], p_inf, rtol=1e-6, atol=1e-6 * p_inf.max())
    c, m = bp.radiation_damping, bp.surge_mass
    assert p_inf[0, 0] == pytest.approx(eps**2 / (2 * c * bp.c1), rel=1e-12)
    assert p_inf[1, 1] == pytest.approx(eps**2 / (2 * c * m), rel=1e-12)


def test_linear_system_with_splitting_and_merging_keeps_exact_moments():
    # moment-preserving splits and merges commute with linear dynamics: the mixture's mean
    # and covariance stay the exact ones however many components it has
    bp = _linear_barge()
    forcing = WaveForcing(sigma=0.01)
    z0, p0 = np.array([0.3, -0.1]), np.diag([0.04, 0.01])
    opts = LSLOptions(split_limit=0.05, split_scales=(1.0, 0.2), max_components=12,
                      merge_tol=1e-3, prune_weight=0.0)
    res = propagate(bp, forcing, GaussianMixture.single(z0, p0), 0.0, 16.0, opts)
    assert res.stats["splits"] > 5 and res.stats["merges"] > 0
    assert res.mixtures[-1].n_components > 1
    mu_x, p_x, _ = _linear_exact(bp, forcing, forcing.epsilon, z0, p0, 0.0, 16.0)
    np.testing.assert_allclose(res.means()[-1], mu_x, rtol=1e-6, atol=1e-6 * np.abs(mu_x).max())
    np.testing.assert_allclose(res.covariances()[-1], p_x, rtol=1e-6, atol=1e-6 * np.abs(p_x).max())


def test_result_density_tools_on_a_single_gaussian():
    bp = _linear_barge()
    forcing = WaveForcing(sigma=0.01)
    res = propagate(bp, forcing, GaussianMixture.single([0.3, -0.1], np.diag([0.04, 0.01])), 0.0,
                    8.0, NO_SPLIT, record_every=8)
    # the maximum of a Gaussian density is its mean
    np.testing.assert_allclose(res.density_max_path([0, 1]), res.means(), atol=1e-9)
    mu, sd = res.means(), np.sqrt(np.diagonal(res.covariances(), axis1=1, axis2=2))
    x, v = (np.linspace((mu - 7 * sd)[:, j].min(), (mu + 7 * sd)[:, j].max(), 401) for j in (0, 1))
    avg = res.average_density([0, 1], [x, v], 0.0, 8.0)
    assert np.trapezoid(np.trapezoid(avg, v, axis=1), x) == pytest.approx(1.0, abs=1e-4)
    manual = sum(m.pdf_grid([0, 1], [x, v]) for m in res.mixtures) / len(res.mixtures)
    np.testing.assert_allclose(avg, manual, rtol=1e-12)
    s = np.sqrt(res.covariances()[:, 0, 0])
    m = res.means()[:, 0]
    r2 = math.sqrt(2.0)
    tail = 0.5 * np.array([math.erfc((0.5 + a) / b / r2) + math.erfc((0.5 - a) / b / r2)
                           for a, b in zip(m, s, strict=True)])
    np.testing.assert_allclose(res.tail_mass(0, 0.5), tail, rtol=1e-10)


def _crane_small_noise():
    """The crane at rest under small white noise (eps = 1e4 N s^1/2, no wave): params,
    forcing, eps, equilibrium, the Jacobian A and the linearization's stationary
    covariance P_inf."""
    cp = CraneParams()
    forcing = WaveForcing(wave_amplitude=0.0)
    eps = 1.0e4
    z_eq = equilibrium(cp, 0.0)
    a, b = jacobian(cp, z_eq)
    p_inf = solve_continuous_lyapunov(a, -eps**2 * np.outer(b[:, 0], b[:, 0]))
    return cp, forcing, eps, z_eq, a, p_inf


def test_crane_small_noise_stationary_covariance_is_the_linear_lyapunov_solution():
    # small noise, no wave: the crane's moment equations at the linearization's P_inf are
    # stationary up to the nonlinearity, relative O(sigma_X^2 / L^2) with L = sqrt(c1 / 3 c3)
    # the length where the cubic stiffness equals the linear one (measured 6.4e-4 at
    # sigma_X = 0.052 m, L = 2.1 m: (sigma_X / L)^2 = 6.1e-4)
    cp, forcing, eps, z_eq, a, p_inf = _crane_small_noise()
    for kind in ("gauss_hermite", "unscented"):
        dmu, dp = moment_rates(cp, z_eq[None], p_inf[None], 0.0, eps, kind, cubature_rule(kind, 4))
        assert np.abs(dmu).max() < 1e-12
        nl = p_inf[0, 0] * 3.0 * cp.c3 / cp.c1
        assert np.abs(dp[0]).max() < 1.5 * nl * np.abs(a @ p_inf).max()
    res = propagate(cp, forcing, GaussianMixture.single(z_eq, p_inf), 0.0, 16.0, NO_SPLIT, eps=eps)
    d = np.diag(res.covariances()[-1]) / np.diag(p_inf) - 1.0
    assert np.all(np.abs(d) < 3.0 * nl), d


def test_step_halving_changes_crane_moments_by_less_than_stated_tolerance():
    # the documented accuracy of the default step T_w / 64 over three wave periods
    cp, forcing = CraneParams(), WaveForcing(sigma=0.0005)
    init = GaussianMixture.single([0.5, 0.0, 0.0, 0.0], np.diag([0.1, 0.01, 0.02, 0.005]) ** 2)
    a = propagate(cp, forcing, init, 0.0, 24.0, NO_SPLIT, record_every=10**6)
    b = propagate(cp, forcing, init, 0.0, 24.0, dataclasses.replace(NO_SPLIT, dt=8.0 / 128),
                  record_every=10**6)
    ma, mb = a.means()[-1], b.means()[-1]
    pa, pb = a.covariances()[-1], b.covariances()[-1]
    assert np.max(np.abs(ma - mb) / np.abs(mb)) < 1e-5
    assert np.max(np.abs(np.diag(pa) - np.diag(pb)) / np.diag(pb)) < 3e-4


# --- split / merge / prune ------------------------------------------------------------------------
def test_moment_preserving_split_keeps_mean_and_covariance():
    rng = np.random.default_rng(3)
    mix = _random_mixture(rng)
    scales = np.array([1.0, 0.1, 2.0, 0.5])
    for k in range(mix.n_components):
        s = split_component(mix, k, scales, "moment")
        assert s.n_components == mix.n_components + 2
        assert s.weights.sum() == pytest.approx(1.0, abs=1e-14)
        np.testing.assert_allclose(s.mean(), mix.mean(), atol=1e-12)
        np.testing.assert_allclose(s.covariance(), mix.covariance(), atol=1e-11)
        assert np.all(np.linalg.eigvalsh(s.covs) > 0)
        # the children are narrower along the split axis: their spread is half the parent's
        lam_parent = mix.scaled_spread(scales)[0][k]
        assert s.scaled_spread(scales)[0][-3:].min() < lam_parent


def test_demars_split_keeps_mean_and_loses_the_documented_variance():
    rng = np.random.default_rng(4)
    mix = GaussianMixture.single(rng.normal(size=3), np.diag([4.0, 1.0, 0.25]))
    s = split_component(mix, 0, None, "demars")
    np.testing.assert_allclose(s.mean(), mix.mean(), atol=1e-12)
    expected = mix.covariance().copy()
    expected[0, 0] *= DEMARS_VARIANCE_RATIO  # lambda = 4 along e_0
    np.testing.assert_allclose(s.covariance(), expected, atol=1e-9)
    assert DEMARS_VARIANCE_RATIO == pytest.approx(0.954756, abs=1e-6)
    assert s.weights.sum() == pytest.approx(1.0, abs=1e-9)


def test_merge_preserves_pair_moments_and_costs_are_consistent():
    rng = np.random.default_rng(5)
    mix = _random_mixture(rng, k=5)
    merged = merge_pair(mix, 1, 3)
    assert merged.n_components == 4
    np.testing.assert_allclose(merged.mean(), mix.mean(), atol=1e-12)
    np.testing.assert_allclose(merged.covariance(), mix.covariance(), atol=1e-11)
    pairs, cost = merge_costs(mix, "runnalls")
    assert pairs.shape == (10, 2) and np.all(cost >= 0)
    # merging the three children of a moment split gives back the parent exactly, with cost
    # 1/2 w [ln|P| - ...] of the two outer children
    single = GaussianMixture.single(np.zeros(2), np.diag([2.0, 1.0]))
    s = split_component(single, 0)
    back = merge_pair(merge_pair(s, 0, 1), 0, 1)
    np.testing.assert_allclose(back.covs[0], single.covs[0], atol=1e-12)
    np.testing.assert_allclose(back.means[0], 0.0, atol=1e-12)
    # identical components cost nothing under both criteria
    twin = GaussianMixture(np.array([0.5, 0.5]), np.zeros((2, 2)), np.stack([np.eye(2)] * 2))
    assert merge_costs(twin, "runnalls")[1][0] == pytest.approx(0.0, abs=1e-14)
    assert merge_costs(twin, "mahalanobis")[1][0] == pytest.approx(0.0, abs=1e-14)


def test_prune_renormalizes_and_nearest_spd_repairs():
    mix = GaussianMixture(np.array([0.5, 0.5 - 1e-9, 1e-9]), np.zeros((3, 1)), np.ones((3, 1, 1)))
    p, n = prune(mix, 1e-6)
    assert n == 1 and p.n_components == 2 and p.weights.sum() == pytest.approx(1.0, abs=1e-15)
    bad = np.array([[[1.0, 2.0], [2.0, 1.0]], [[2.0, 0.0], [0.0, 1.0]]])
    rep, mask = nearest_spd(bad, 1e-8)
    assert mask.tolist() == [True, False]
    assert np.all(np.linalg.eigvalsh(rep) > 0)
    np.testing.assert_array_equal(rep[1], bad[1])


# --- densities ------------------------------------------------------------------------------------
def test_density_marginal_tail_mass_and_mode():
    mix = GaussianMixture(np.array([0.3, 0.7]), np.array([[-1.0, 0.5], [1.5, -0.2]]),
                          np.array([[[0.3, 0.1], [0.1, 0.2]], [[0.5, -0.2], [-0.2, 0.4]]]))
    x = np.linspace(-6, 7, 521)
    v = np.linspace(-5, 5, 401)
    p2 = mix.pdf_grid([0, 1], [x, v])
    assert np.trapezoid(np.trapezoid(p2, v, axis=1), x) == pytest.approx(1.0, abs=1e-6)
    # the marginal is the integral of the joint density over the other coordinate
    np.testing.assert_allclose(np.trapezoid(p2, v, axis=1), mix.pdf_grid([0], [x]), atol=1e-7)
    # tail mass: exact normal tails vs quadrature of the marginal density
    px = mix.marginal([0])
    num = (quad(lambda t: px.pdf(np.array([t])), -np.inf, 0.3 - 1.2)[0]
           + quad(lambda t: px.pdf(np.array([t])), 0.3 + 1.2, np.inf)[0])
    assert mix.tail_mass(0, 1.2, center=0.3) == pytest.approx(num, rel=1e-9)
    # mode: the grid maximum, refined
    m = mode(mix)
    i, j = np.unravel_index(np.argmax(p2), p2.shape)
    assert abs(m[0] - x[i]) < 0.03 and abs(m[1] - v[j]) < 0.03
    assert mix.pdf(m) >= p2.max()


# --- nonlinear oracle: hardening Duffing under white noise ---------------------------------------
# m X'' + c X' + k X + k3 X^3 = eps xi, m = k = 1, c = 0.2, eps^2 = 2 c k (sigma_0 = 1),
# k3 sigma_0^2 / k = 1.  Exact: p(X, V) ~ exp(-(2c/eps^2) (V^2/2 + X^2/2 + k3 X^4/4)).
DUFFING = BargeParams(mass=1.0, added_mass=0.0, c1=1.0, c2=0.0, c3=1.0, drag_coefficient=0.0,
                      radiation_damping=0.2)
DUFFING_EPS = math.sqrt(0.4)


def _duffing_exact():
    """(var X, b with P(|X| > b) = 1e-3) of the exact stationary law, by quadrature."""
    g = lambda x: math.exp(-(0.5 * x * x + 0.25 * x**4))  # noqa: E731
    z = quad(g, -np.inf, np.inf)[0]
    var_x = quad(lambda x: x * x * g(x), -np.inf, np.inf)[0] / z
    b3 = brentq(lambda b: 2.0 * quad(g, b, np.inf)[0] / z - 1e-3, 0.5, 5.0)
    return var_x, b3


def test_stationary_lattice_reproduces_the_closure_and_weak_residual_is_exact():
    # with its Gaussian prior weights the lattice has exactly the closure's mean and
    # covariance (the module docstring's construction), in any dimension and order
    rng = np.random.default_rng(3)
    a = rng.normal(size=(4, 4))
    p_star = a @ a.T + 0.5 * np.eye(4)
    m_star = rng.normal(size=4)
    lat, kappa = _lattice(m_star, p_star, (2, 0), 30, 3.5, 1.0)
    assert lat.n_components == 25 and 0.0 < kappa < 1.0
    np.testing.assert_allclose(lat.mean(), m_star, atol=1e-12)
    np.testing.assert_allclose(lat.covariance(), p_star, rtol=1e-12, atol=1e-12)
    # weak form E_p[L* phi] = 0: the exact Duffing law (a fine lattice of thin slices in X,
    # each N(0, 1) in V) satisfies it for degrees 3-4; the Gaussian closure satisfies it
    # for degrees 1-2 (its defining equations) but not for degree 4 (E[X^3 V'] terms)
    rule = cubature_rule("gauss_hermite", 2, 3)
    m_star, p_star = closure_fixed_point(DUFFING, np.zeros(2), np.eye(2), 0.0, DUFFING_EPS,
                                         "closed_form", rule)
    np.testing.assert_allclose(p_star, np.diag([(math.sqrt(13.0) - 1.0) / 6.0, 1.0]),
                               atol=1e-12)
    # from N(0, 0.01 I) the direct solve stalls (measured); relaxing first finds it
    _, p_far = closure_fixed_point(DUFFING, np.zeros(2), 0.01 * np.eye(2), 0.0, DUFFING_EPS,
                                   "closed_form", rule)
    np.testing.assert_allclose(p_far, p_star, atol=1e-10)
    x = np.linspace(-4.0, 4.0, 801)
    px = np.exp(-(0.5 * x * x + 0.25 * x**4))
    exact = GaussianMixture(px / px.sum(), np.stack([x, 0 * x], axis=1),
                            np.repeat(np.diag([1e-4, 1.0])[None], x.size, axis=0))
    closure = GaussianMixture.single(m_star, p_star)
    r_exact = weak_residual(DUFFING, exact, m_star, p_star, 0.0, DUFFING_EPS)
    r_closure = weak_residual(DUFFING, closure, m_star, p_star, 0.0, DUFFING_EPS)
    low = weak_residual(DUFFING, closure, m_star, p_star, 0.0, DUFFING_EPS, degrees=(1, 2))
    assert np.abs(low).max() < 1e-12
    assert np.linalg.norm(r_closure) > 1.0 and np.linalg.norm(r_exact) < 1e-2


def test_duffing_stationary_mixture_converges_with_the_budget():
    # the stationary mixture alone (benchmarks/bench_lsl.py --part lattice): measured
    # var X error -6.44 / -3.44 / -0.02 % at budgets 4 / 8 / 16 (single Gaussian -7.20 %),
    # var V exact, tail P(|X| > b_1e-3) x1.03 at 16
    var_x, b3 = _duffing_exact()
    errs = []
    for budget in (4, 8, 16):
        st = stationary_mixture(DUFFING, np.zeros(2), np.eye(2), DUFFING_EPS, budget=budget,
                                expectation="closed_form")
        assert st.accepted and st.nonlinear == (0,) and st.residual < st.closure_residual
        c = st.mixture.covariance()
        errs.append(abs(c[0, 0] / var_x - 1.0))
        assert abs(c[1, 1] - 1.0) < 1e-3
        # the constraints: the mixture's own moment rates vanish (it is stationary)
        dmu, dcov = moment_rates(DUFFING, st.mixture.means, st.mixture.covs, 0.0, DUFFING_EPS,
                                 "closed_form")
        assert relaxation(DUFFING, st.mixture, dmu, dcov) < 1e-4
    assert errs[0] > errs[1] > errs[2] and errs[2] < 0.002, errs
    assert st.mixture.tail_mass(0, b3) / 1e-3 == pytest.approx(1.0, abs=0.1)


@pytest.mark.slow
def test_duffing_default_options_reach_the_fokker_planck_law():
    # the target with DEFAULT options: |err var X| <= 0.5 x the single Gaussian's,
    # |err var V| <= 1 %, tail at b_1e-3 within x1.5.  Measured (bench_lsl.py --part
    # duffing): +0.00 %, -0.00 %, x1.00 after the switch at t = 19.8 s
    var_x, b3 = _duffing_exact()
    init = GaussianMixture.single([0.0, 0.0], np.diag([0.01, 0.01]))
    single = propagate(DUFFING, WaveForcing(wave_amplitude=0.0, wave_period=math.pi), init, 0.0,
                       70.0, dataclasses.replace(NO_SPLIT, dt=0.1, stationary=False),
                       eps=DUFFING_EPS, record_every=10**6)
    var_single = single.covariances()[-1][0, 0]
    # equivalent linearization: sigma^2 = (sqrt(1 + 12 kappa) - 1) / (6 kappa)
    assert var_single == pytest.approx((math.sqrt(13.0) - 1.0) / 6.0, rel=1e-5)
    err_single = abs(var_single - var_x) / var_x
    assert err_single == pytest.approx(0.072, abs=0.002)
    forcing = WaveForcing(wave_amplitude=0.0, wave_period=math.pi)
    res = propagate(DUFFING, forcing, init, 0.0, 40.0, LSLOptions(dt=0.1), eps=DUFFING_EPS,
                    record_every=10)
    t_switch = res.stats["stationary_time"]
    assert 10.0 < t_switch < 30.0 and res.stats["stationary_accepted"]
    sel = [m for t, m in zip(res.times, res.mixtures, strict=True) if t > t_switch]
    assert all(m is sel[0] for m in sel)  # held: the stationary mixture does not move
    c = sel[0].covariance()
    assert abs(c[0, 0] - var_x) / var_x <= 0.5 * err_single
    assert abs(c[1, 1] - 1.0) <= 0.01
    assert 1 / 1.5 <= sel[0].tail_mass(0, b3) / 1e-3 <= 1.5
    # a restart from the held mixture holds it at once (its moments do not move)
    again = propagate(DUFFING, forcing, sel[0], 40.0, 5.0, LSLOptions(dt=0.1), eps=DUFFING_EPS)
    assert again.stats["stationary_time"] == 40.0
    np.testing.assert_allclose(again.mixtures[-1].covariance(), c, rtol=1e-9, atol=1e-12)
    # switched off: the plain propagation relaxes every component to the closure
    off = propagate(DUFFING, forcing, init, 0.0, 40.0, LSLOptions(dt=0.1, stationary=False),
                    eps=DUFFING_EPS, record_every=10**6)
    assert math.isnan(off.stats["stationary_time"]) and off.mixtures[-1].n_components > 1


def test_linear_autonomous_problem_is_never_switched():
    # linear dynamics: the propagation is exact, the switch must not replace it
    bp = _linear_barge()
    forcing = WaveForcing(wave_amplitude=0.0)
    p0 = np.diag([0.04, 0.01])
    res = propagate(bp, forcing, GaussianMixture.single([0.3, -0.1], p0), 0.0, 200.0,
                    LSLOptions(), eps=1.0e5, record_every=10**6)
    assert math.isnan(res.stats["stationary_time"])
    a, b = jacobian(bp, np.zeros(2))
    p_inf = solve_continuous_lyapunov(a, -(1.0e5) ** 2 * np.outer(b[:, 0], b[:, 0]))
    np.testing.assert_allclose(res.covariances()[-1], p_inf, rtol=1e-6, atol=1e-6 * p_inf.max())


# --- the risk kernel ------------------------------------------------------------------------
@pytest.mark.parametrize("model", ["barge", "crane"])
def test_lsl_risk_kernel_matches_numpy_propagation(model):
    if model == "barge":
        params = dataclasses.replace(BargeParams(), c2=1e5, drag_coefficient=0.5)
        z0, std, kind, thr = np.array([0.5, 0.1]), np.array([0.2, 0.05]), "closed_form", {0: 1.5}
    else:
        params = CraneParams()
        z0, std = np.array([0.5, 0.02, 0.0, 0.0]), np.array([0.1, 0.01, 0.02, 0.005])
        kind = "unscented"
        thr = {1: 0.05, 0: (1.0, 0.5)}
    forcing = WaveForcing(sigma=0.01)
    u = np.array([2.0e5, 3.0e4])  # thruster and tagline forces, N
    path = lsl_risk(params, forcing, z0, 2.0, 8.0, thr, cov0=std, expectation=kind, u=u,
                    reduce="path")
    res = propagate(params, forcing, GaussianMixture.single(z0, np.diag(std**2)), 2.0, 8.0,
                    dataclasses.replace(NO_SPLIT, expectation=kind), u=u)
    for col, (d, val) in enumerate(thr.items()):
        lim, c = (val, 0.0) if isinstance(val, float) else val
        np.testing.assert_allclose(path[:, col], res.tail_mass(d, lim, c), rtol=1e-9, atol=1e-14)
    assert lsl_risk(params, forcing, z0, 2.0, 8.0, thr, cov0=std, expectation=kind, u=u)[0] == \
        pytest.approx(path[:, 0].max())


def test_lsl_risk_linear_gaussian_tail_is_exact():
    bp = _linear_barge()
    forcing = WaveForcing(sigma=0.01)
    z0 = np.array([0.2, 0.0])
    out = lsl_risk(bp, forcing, z0, 0.0, 16.0, {0: 0.25}, reduce="final")
    mu, p, _ = _linear_exact(bp, forcing, forcing.epsilon, z0, np.zeros((2, 2)), 0.0, 16.0)
    s = math.sqrt(p[0, 0])
    expected = 0.5 * (math.erfc((0.25 + mu[0]) / s / math.sqrt(2))
                      + math.erfc((0.25 - mu[0]) / s / math.sqrt(2)))
    assert out[0] == pytest.approx(expected, rel=1e-5)


# --- bad input ------------------------------------------------------------------------------
def test_bad_input_raises_typed_errors():
    with pytest.raises(ValueError, match="split_limit"):
        LSLOptions(split_limit=-1.0)
    with pytest.raises(ValueError, match="expectation"):
        LSLOptions(expectation="magic")
    with pytest.raises(ValueError, match="max_components"):
        LSLOptions(max_components=0)
    with pytest.raises(TypeError, match="stationary"):
        LSLOptions(stationary="yes")
    with pytest.raises(ValueError, match="stationary_tol"):
        LSLOptions(stationary_tol=0.0)
    with pytest.raises(ValueError, match="budget"):
        stationary_mixture(DUFFING, np.zeros(2), np.eye(2), DUFFING_EPS, budget=0,
                           expectation="closed_form")
    with pytest.raises(ValueError, match="weights"):
        GaussianMixture(np.array([0.5, 0.6]), np.zeros((2, 1)), np.ones((2, 1, 1)))
    init = GaussianMixture.single([0.0, 0.0], np.eye(2))
    with pytest.raises(ValueError, match="noise"):
        propagate(BargeParams(), WaveForcing(noise="filtered", sigma=0.01), init, 0.0, 1.0)
    with pytest.raises(ValueError, match="eps"):
        propagate(BargeParams(), WaveForcing(), init, 0.0, 1.0, eps=-1.0)
    with pytest.raises(ValueError, match="horizon"):
        propagate(BargeParams(), WaveForcing(), init, 0.0, 0.0)
    with pytest.raises(ValueError, match="dimension"):
        propagate(CraneParams(), WaveForcing(), init, 0.0, 1.0)
    with pytest.raises(TypeError, match="options"):
        propagate(BargeParams(), WaveForcing(), init, 0.0, 1.0, options={"dt": 1.0})
    with pytest.raises(ValueError, match="closed_form"):
        propagate(CraneParams(), WaveForcing(), GaussianMixture.single(np.zeros(4), np.eye(4)),
                  0.0, 1.0, LSLOptions(expectation="closed_form"))
    with pytest.raises(ValueError, match="coordinate"):
        lsl_risk(BargeParams(), WaveForcing(), np.zeros(2), 0.0, 1.0, {5: 1.0})
    with pytest.raises(ValueError, match="z0"):
        lsl_risk(BargeParams(), WaveForcing(), np.zeros(3), 0.0, 1.0, {0: 1.0})
    with pytest.raises(ValueError, match="u must"):
        lsl_risk(BargeParams(), WaveForcing(), np.zeros(2), 0.0, 1.0, {0: 1.0}, u=[1.0])
    with pytest.raises(ValueError, match="reduce"):
        lsl_risk(BargeParams(), WaveForcing(), np.zeros(2), 0.0, 1.0, {0: 1.0}, reduce="mean")


# --- weight updates (analysis.lsl.weights) ------------------------------------------------------
def _two_component_mixture():
    return GaussianMixture(np.array([0.4, 0.6]), np.array([[0.3, -0.2], [-0.5, 0.4]]),
                           np.array([np.diag([0.1, 0.2]), [[0.3, 0.05], [0.05, 0.2]]]))


def test_fokker_planck_residual_vanishes_for_linear_dynamics():
    # for linear f and constant g each Gaussian under its moment equations solves the
    # Fokker-Planck equation exactly: e_i = (d/dt - L_FP) p_i = 0 everywhere; with the rates
    # set to zero the residual is -L_FP p_i, which is not zero
    bp = dataclasses.replace(_linear_barge(), c1=1.0, mass=1.0, added_mass=0.0,
                             radiation_damping=0.2)
    mix, eps = _two_component_mixture(), math.sqrt(0.4)
    dmu, dcov = moment_rates(bp, mix.means, mix.covs, 0.3, eps, "closed_form")
    e, basis = fokker_planck_residual_matrix(bp, mix, dmu, dcov, 0.3, eps)
    assert np.abs(e).max() < 1e-12 * np.abs(basis).max()
    e0, _ = fokker_planck_residual_matrix(bp, mix, 0 * dmu, 0 * dcov, 0.3, eps)
    assert np.abs(e0).max() > 0.1 * np.abs(basis).max()
    # so both updates leave the weights alone
    assert np.allclose(galerkin_weight_rates(e, basis, mix.weights), 0.0, atol=1e-10)


def test_fokker_planck_residual_matches_finite_differences_for_duffing():
    # e_i = dp_i/dt + div(f p_i) - (1/2) d^2/dv^2 (q p_i) by central differences
    bp = BargeParams(mass=1.0, added_mass=0.0, c1=1.0, c2=0.0, c3=1.0, drag_coefficient=0.0,
                     radiation_damping=0.2)
    eps = math.sqrt(0.4)
    mix = GaussianMixture.single([0.3, -0.2], np.array([[0.2, 0.05], [0.05, 0.3]]))
    dmu, dcov = np.array([[0.1, -0.3]]), np.array([[[0.02, 0.01], [0.01, -0.05]]])
    e, basis = fokker_planck_residual_matrix(bp, mix, dmu, dcov, 0.0, eps, order=2)
    nodes, wts = cubature_rule("gauss_hermite", 2, 2)
    pts = mix.means[0] + nodes @ np.linalg.cholesky(mix.covs[0]).T
    scale = basis[:, 0] / mix.pdf(pts)
    h = 1e-4

    def p_at(z, t=0.0):
        return GaussianMixture.single(mix.means[0] + t * dmu[0],
                                      mix.covs[0] + t * dcov[0]).pdf(z)

    def flux(z):
        f = np.array([z[1], -z[0] - z[0] ** 3 - 0.2 * z[1]])
        return f * p_at(z)

    for z, got in zip(pts, e[:, 0] / scale, strict=True):
        dpdt = (p_at(z, h) - p_at(z, -h)) / (2 * h)
        div = sum((flux(z + h * ej)[j] - flux(z - h * ej)[j]) / (2 * h)
                  for j, ej in enumerate(np.eye(2)))
        d2v = (p_at(z + [0, h]) - 2 * p_at(z) + p_at(z - [0, h])) / h**2
        assert got == pytest.approx(dpdt + div - 0.5 * eps**2 * d2v, rel=1e-4, abs=1e-8)


def test_fokker_planck_weights_solve_the_simplex_quadratic_program():
    from scipy.optimize import minimize

    rng = np.random.default_rng(5)
    e = rng.normal(size=(40, 5)) + 0.5 * rng.normal(size=5)
    w = fokker_planck_weights(e, np.full(5, 0.2))
    assert np.all(w >= 0) and w.sum() == pytest.approx(1.0, abs=1e-12)
    ref = minimize(lambda x: np.sum((e @ x) ** 2), np.full(5, 0.2), method="SLSQP",
                   bounds=[(0, 1)] * 5, constraints=[{"type": "eq", "fun": lambda x: x.sum() - 1}],
                   options={"ftol": 1e-14})
    assert np.sum((e @ w) ** 2) <= ref.fun * (1 + 1e-3) + 1e-12


def test_galerkin_weight_rates_are_the_least_squares_projection():
    rng = np.random.default_rng(6)
    e, basis = rng.normal(size=(60, 4)), rng.normal(size=(60, 4))
    w = np.array([0.1, 0.2, 0.3, 0.4])
    wdot = galerkin_weight_rates(e, basis, w)
    assert wdot.sum() == pytest.approx(0.0, abs=1e-12)
    best = np.sum((basis @ wdot + e @ w) ** 2)
    for _ in range(20):  # any other rate with zero sum leaves a larger residual
        d = rng.normal(size=4)
        d -= d.mean()
        assert np.sum((basis @ (wdot + 1e-2 * d) + e @ w) ** 2) > best


@pytest.mark.parametrize("scheme", ["fokker_planck", "galerkin"])
def test_linear_system_with_weight_updates_keeps_exact_moments(scheme):
    bp = _linear_barge()
    forcing = WaveForcing(sigma=0.01)
    z0, p0 = np.array([0.3, -0.1]), np.diag([0.04, 0.01])
    opts = LSLOptions(split_limit=0.05, split_scales=(1.0, 0.2), max_components=6,
                      merge_tol=1e-3, prune_weight=0.0, weight_update=scheme)
    res = propagate(bp, forcing, GaussianMixture.single(z0, p0), 0.0, 8.0, opts)
    assert res.stats["weight_updates"] > 0 and res.mixtures[-1].n_components > 1
    mu_x, p_x, _ = _linear_exact(bp, forcing, forcing.epsilon, z0, p0, 0.0, 8.0)
    tol = 1e-6
    np.testing.assert_allclose(res.means()[-1], mu_x, rtol=tol, atol=tol * np.abs(mu_x).max())
    np.testing.assert_allclose(res.covariances()[-1], p_x, rtol=tol,
                               atol=tol * np.abs(p_x).max())


# --- a deterministic start: P(t0) = 0 (issue 14) ----------------------------------------------
def _dirac(z0):
    z0 = np.asarray(z0, dtype=np.float64)
    return GaussianMixture.single(z0, np.zeros((z0.size, z0.size)))


@pytest.mark.parametrize("stationary", [True, False])
def test_dirac_start_linear_barge_matches_the_exact_lyapunov_transient(stationary):
    # from P = 0 the covariance grows under the noise, P(t) = P_inf - e^{At} P_inf e^{A^T t};
    # a zero mean coordinate used to give sign(0) * inf = NaN in the closed-form E[V|V|]
    # and propagate raised FloatingPointError at t = dt.  Measured relative errors of the
    # default RK4 step T_w / 64 at t = 1, 2 s: covariance 9.6e-7, 2.3e-7, mean 5.6e-7
    bp = _linear_barge()
    opts = LSLOptions(stationary=stationary)
    for forcing, eps in ((WaveForcing(sigma=0.01), None), (WaveForcing(wave_amplitude=0.0), 1e5)):
        eps_used = forcing.epsilon if eps is None else eps
        for z0 in ([0.0, 0.0], [0.3, 0.0]):
            res = propagate(bp, forcing, _dirac(z0), 0.0, 2.0, opts, eps=eps)
            assert res.stats["repairs"] == 0 and res.stats["splits"] == 0
            for t in (1.0, 2.0):
                i = int(np.argmin(np.abs(res.times - t)))
                assert res.times[i] == pytest.approx(t, abs=1e-12)
                mu_x, p_x, _ = _linear_exact(bp, forcing, eps_used, np.array(z0),
                                             np.zeros((2, 2)), 0.0, t)
                np.testing.assert_allclose(res.covariances()[i], p_x, rtol=3e-6,
                                           atol=3e-6 * np.abs(p_x).max())
                scale = max(np.abs(mu_x).max(), math.sqrt(p_x.max()))
                np.testing.assert_allclose(res.means()[i], mu_x, rtol=3e-6, atol=3e-6 * scale)


def test_dirac_start_crane_matches_the_linearized_lyapunov_transient():
    # small noise at the equilibrium: the transient of the linearization, up to the
    # nonlinearity's relative O(3 c3 var X / c1) (as in the stationary test above) and the
    # RK4 error (measured 5.6e-6 / 1.4e-5 on the diagonal at t = 1 / 2 s)
    cp, forcing, eps, z_eq, a, p_inf = _crane_small_noise()
    res = propagate(cp, forcing, _dirac(z_eq), 0.0, 2.0, LSLOptions(), eps=eps)
    assert res.stats["splits"] == 0
    for t in (1.0, 2.0):
        i = int(np.argmin(np.abs(res.times - t)))
        e = expm(a * t)
        p_t = p_inf - e @ p_inf @ e.T
        cov = res.covariances()[i]
        nl = 3.0 * cp.c3 * p_t[0, 0] / cp.c1
        np.testing.assert_allclose(res.means()[i], z_eq, atol=1e-12)
        d = np.abs(np.diag(cov) / np.diag(p_t) - 1.0)
        assert np.all(d < 3.0 * nl + 3e-5), (d, nl)


@pytest.mark.parametrize("model,horizon", [("barge", 10.0), ("crane", 2.0), ("crane", 10.0)])
def test_dirac_start_nonlinear_is_the_limit_of_a_tiny_covariance(model, horizon):
    # the wave-forced nonlinear models from rest: the Dirac start and N(0, 1e-12 I) must give
    # the same mixture moments to first order in the 1e-12: whitened by the final P (whose
    # smallest variance, alpha's, is ~1e-6 rad^2 at 2 s), that is ~1e-6 (measured: barge
    # 8e-10, crane 2.0e-6 at 2 s, 7e-8 at 10 s); the bound 1e-5 fails for the factorization
    # of the indefinite RK4 stages before the fix (6.3e-5 at 2 s, growing as 1e-12^-1/2)
    if model == "barge":
        params, n = BargeParams(), 2
    else:
        params, n = CraneParams(), 4
    forcing = WaveForcing(sigma=0.01)
    runs = [propagate(params, forcing, GaussianMixture.single(np.zeros(n), p0), 0.0, horizon,
                      LSLOptions(), record_every=10**6)
            for p0 in (np.zeros((n, n)), 1e-12 * np.eye(n))]
    (m0, c0), (m1, c1) = [(r.means()[-1], r.covariances()[-1]) for r in runs]
    assert np.all(np.isfinite(m0)) and np.all(np.isfinite(c0))
    assert runs[0].stats["splits"] == runs[1].stats["splits"]
    if horizon >= 10.0:
        assert runs[0].stats["splits"] > 0
    sd = np.sqrt(np.diag(c1))
    assert np.abs((m0 - m1) / sd).max() < 1e-5
    assert np.abs((c0 - c1) / np.outer(sd, sd)).max() < 1e-5


def test_dirac_start_duffing_switches_to_the_same_stationary_mixture():
    # with the stationary switch on, the tracker starts from P = 0 (its Cholesky-based
    # relaxation test returns inf there) and switches at the same time as from 1e-12 I
    forcing = WaveForcing(wave_amplitude=0.0, wave_period=math.pi)
    runs = [propagate(DUFFING, forcing, GaussianMixture.single(np.zeros(2), p0), 0.0, 22.0,
                      LSLOptions(dt=0.1, max_components=16), eps=DUFFING_EPS,
                      record_every=10**6) for p0 in (np.zeros((2, 2)), 1e-12 * np.eye(2))]
    assert runs[0].stats["stationary_accepted"]
    assert runs[0].stats["stationary_time"] == runs[1].stats["stationary_time"]
    np.testing.assert_allclose(runs[0].covariances()[-1], runs[1].covariances()[-1], rtol=1e-8,
                               atol=1e-12)
    var_x, _ = _duffing_exact()
    assert runs[0].covariances()[-1][0, 0] == pytest.approx(var_x, rel=0.01)


@pytest.mark.parametrize("model", ["barge", "crane"])
def test_lsl_risk_from_a_dirac_matches_the_propagation(model):
    # lsl_risk's default cov0 = 0 is the Dirac start; its kernel and the numpy propagation
    # agree from it (zero mean coordinates, singular cubature factor).  The crane's first
    # RK4 step from P = 0 is indefinite at rounding level (eigenvalue -1e-13 against 7e-5):
    # the numpy propagation repairs it (stats["repairs"] == 1), the kernel does not, which
    # moves the tails by up to 7.4e-6 relative (measured); hence rtol 5e-5 there
    if model == "barge":
        params, z0, kind, thr = BargeParams(), np.zeros(2), "closed_form", {0: 0.05, 1: 0.05}
        rtol = 1e-9
    else:
        params, z0, kind, thr = CraneParams(), np.zeros(4), "unscented", {1: 0.01, 0: 0.05}
        rtol = 5e-5
    forcing = WaveForcing(sigma=0.01)
    path = lsl_risk(params, forcing, z0, 0.0, 8.0, thr, expectation=kind, reduce="path")
    assert np.all(np.isfinite(path)) and np.all(path[0] == 0.0) and path[-1].min() > 0.0
    res = propagate(params, forcing, _dirac(z0), 0.0, 8.0,
                    dataclasses.replace(NO_SPLIT, expectation=kind))
    for col, (d, lim) in enumerate(thr.items()):
        np.testing.assert_allclose(path[:, col], res.tail_mass(d, lim), rtol=rtol, atol=1e-14)
