"""Convergence orders of the time-steppers and the linear oscillator's stationary law.

* the NumPy oracle: each scheme (Euler-Maruyama, Heun, and RK4 with the noise force held
  constant over the step) re-implemented here with explicit Brownian increments (and
  Model B's acceleration from a linear solve of M(Y) Y'' = q - k), checked against the
  numba kernel driven by the rng's own normals;
* strong order: coarse steps H = m dt driven by the sums of the reference's fine
  increments, against the kernel at the fine step;
* weak order: the exact stationary covariance of each scheme's linear recursion (discrete
  Lyapunov equation, one-step maps extracted from the kernel) against the continuous one;
* the Monte Carlo stationary variance of the linear oscillator, MODEL.md section 6;
* ODE orders (RK4 4, Heun 2, Euler 1) by self-convergence.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import linalg

from offshore_gym import BargeParams, CraneParams, Simulator, WaveForcing
from offshore_gym.integrators import SCHEMES
from offshore_gym.rng import key_from_seed, normal


# --- the NumPy oracle -------------------------------------------------------------------------
def harmonic_force(f: WaveForcing, t: float) -> float:
    """Regular wave plus drift, MODEL.md section 3."""
    om = f.omega
    return f.wave_amplitude * (f.k_r * math.cos(om * t) + f.k_i * math.sin(om * t)) + f.mean_force


def oracle_rates(p, z: np.ndarray, force: np.ndarray) -> np.ndarray:
    """f(z) of Model A or B (MODEL.md sections 1-2), written independently of the core."""
    if not isinstance(p, CraneParams):
        x, v = z.T
        acc = (p.mooring_force(x) - p.drag_factor * np.abs(v) * v - p.radiation_damping * v
               + force) / p.surge_mass
        return np.column_stack([v, acc])
    x, al, v, om = z.T
    ml, l = p.load_mass, p.rope_length
    mass = np.empty((len(x), 2, 2))
    mass[:, 0, 0], mass[:, 0, 1] = p.surge_mass + ml, l * ml * np.cos(al)
    mass[:, 1, 0], mass[:, 1, 1] = l * ml * np.cos(al), l**2 * ml
    q1 = (p.mooring_force(x) - p.drag_factor * np.abs(v) * v - p.radiation_damping * v + force
          + l * ml * om**2 * np.sin(al))
    q2 = -p.gravity * l * ml * np.sin(al) - p.sway_damping * om
    acc = np.linalg.solve(mass, np.stack([q1, q2], axis=1)[..., None])[..., 0]
    return np.column_stack([v, om, acc[:, 0], acc[:, 1]])


def oracle_scheme(p, f: WaveForcing, scheme: str, z0: np.ndarray, dw: np.ndarray, h: float):
    """Euler-Maruyama, stochastic Heun or RK4 with explicit increments dw (N, n_steps); the
    noise enters as the force epsilon dW_n / h held over step n."""
    z = np.array(z0, dtype=float)
    for n in range(dw.shape[1]):
        s = f.epsilon * dw[:, n] / h
        k1 = oracle_rates(p, z, harmonic_force(f, n * h) + s)
        if scheme == "euler_maruyama":
            z = z + h * k1
        elif scheme == "heun":
            k2 = oracle_rates(p, z + h * k1, harmonic_force(f, (n + 1) * h) + s)
            z = z + 0.5 * h * (k1 + k2)
        else:
            fm = harmonic_force(f, (n + 0.5) * h) + s
            k2 = oracle_rates(p, z + 0.5 * h * k1, fm)
            k3 = oracle_rates(p, z + 0.5 * h * k2, fm)
            k4 = oracle_rates(p, z + h * k3, harmonic_force(f, (n + 1) * h) + s)
            z = z + h / 6.0 * (k1 + 2.0 * (k2 + k3) + k4)
    return z


MODELS = [
    pytest.param(BargeParams(), np.array([1.0, 0.3]), id="barge"),
    pytest.param(CraneParams(), np.array([1.0, 0.1, 0.3, 0.0]), id="crane"),
]


STOCHASTIC = ["euler_maruyama", "heun", "rk4"]


@pytest.mark.parametrize("params, z0", MODELS)
@pytest.mark.parametrize("scheme", STOCHASTIC)
def test_kernel_matches_numpy_oracle(params, z0, scheme):
    """Same increments dW_n = sqrt(dt) xi_n (xi from offshore_gym.rng.normal): the kernel
    and the oracle agree to roundoff.  (This also catches a stale numba cache of the kernel
    after an edit of rng.py: numba's cache key is the kernel's own file only.)"""
    f = WaveForcing(sigma=0.05)
    dt, n, paths = 0.02, 400, 16
    sim = Simulator(params, f, dt=dt, scheme=scheme)
    got = sim.run(z0, n_paths=paths, n_steps=n, seed=21).final
    xi = normal(key_from_seed(21), paths, range(n))
    want = oracle_scheme(params, f, scheme, np.tile(z0, (paths, 1)), math.sqrt(dt) * xi, dt)
    scale = np.max(np.abs(want), axis=0)
    assert np.max(np.abs(got - want) / scale) < 1e-11


@pytest.mark.parametrize("params, z0", MODELS)
@pytest.mark.parametrize("scheme", STOCHASTIC)
def test_strong_order(params, z0, scheme):
    """RMS error at T = 16 s over 300 paths of the nonlinear models under the operating
    point's wave with white noise, steps 1/16 .. 1/128 s, against the kernel at a 16x finer
    step than the finest tested one, on the same Brownian paths.  sigma = 0.05 and these
    small steps: with smaller noise or larger steps Heun's O(h^2) deterministic error
    still dominates (its asymptotic strong order is 1, the pre-asymptotic slope up to 2;
    at the operating point's strong wave, sigma = 0.05 and h = 1/8 .. 1/64 s it is 1.3)."""
    f = WaveForcing(sigma=0.05)
    order = SCHEMES[scheme].strong_order
    paths, t_end = 300, 16.0
    h_top = 0.0625
    steps = h_top / 2.0 ** np.arange(4)
    dt = steps[-1] / 16
    n_ref = int(round(t_end / dt))
    z_start = np.tile(z0, (paths, 1))
    ref = Simulator(params, f, dt=dt, scheme="heun").run(z_start, n_steps=n_ref, seed=8).final
    dw_fine = math.sqrt(dt) * normal(key_from_seed(8), paths, range(n_ref))
    errs = []
    for h in steps:
        m = int(round(h / dt))
        dw = dw_fine.reshape(paths, -1, m).sum(axis=2)
        zh = oracle_scheme(params, f, scheme, z_start, dw, h)
        errs.append(math.sqrt(np.mean((zh[:, 0] - ref[:, 0]) ** 2)))
    slope = np.polyfit(np.log(steps), np.log(errs), 1)[0]
    assert abs(slope - order) < 0.25, (errs, slope)
    # the reference's own error is far below the finest tested one
    assert errs[-1] < 0.1 * np.max(np.abs(ref[:, 0]))


# --- the linear oscillator --------------------------------------------------------------------
ZETA = 0.1


def linear_oscillator(eps: float | None = None):
    """m X'' + c X' + k X = eps xi(t) with the barge's m and k, 10 % of critical damping;
    eps defaults to sqrt(2 c k), which makes sigma_X = 1 m."""
    b = BargeParams()
    m, k = b.surge_mass, b.c1
    c = 2 * ZETA * math.sqrt(k * m)
    p = BargeParams(c2=0.0, c3=0.0, drag_coefficient=0.0, radiation_damping=c)
    eps = math.sqrt(2 * c * k) if eps is None else eps
    f = WaveForcing(wave_amplitude=0.0, p_d=0.0, noise="white", noise_intensity=eps)
    return p, f, m, c, k, eps


def continuous_covariance(m, c, k, eps):
    """MODEL.md section 6: sigma_X^2 = eps^2/(2ck), sigma_V^2 = eps^2/(2cm), uncorrelated."""
    return np.diag([eps**2 / (2 * c * k), eps**2 / (2 * c * m)])


def one_step_maps(scheme: str, dt: float):
    """z_{n+1} = Phi z_n + g xi_n for the kernel's recursion: Phi from the basis vectors
    with the noise off, g from one noisy step from rest."""
    p, f, *_ = linear_oscillator()
    quiet = WaveForcing(wave_amplitude=0.0, p_d=0.0, noise="white", noise_intensity=0.0)
    phi = Simulator(p, quiet, dt=dt, scheme=scheme).run(np.eye(2), n_steps=1).final.T
    z1 = Simulator(p, f, dt=dt, scheme=scheme).run(np.zeros(2), n_steps=1, seed=1).final[0]
    xi = normal(key_from_seed(1), 1, range(1))[0, 0]
    return phi, z1 / xi


def test_continuous_lyapunov_closed_form():
    p, f, m, c, k, eps = linear_oscillator()
    a = np.array([[0.0, 1.0], [-k / m, -c / m]])
    g = np.array([[0.0], [eps / m]])
    np.testing.assert_allclose(linalg.solve_continuous_lyapunov(a, -g @ g.T),
                               continuous_covariance(m, c, k, eps), rtol=1e-10, atol=1e-16)


@pytest.mark.parametrize("scheme", STOCHASTIC)
def test_weak_order_of_stationary_covariance(scheme):
    """|P_dt - P| / P of each variance scales as dt^(weak order) (exact, no sampling)."""
    _, _, m, c, k, eps = linear_oscillator()
    pc = continuous_covariance(m, c, k, eps)
    steps = np.array([0.125, 0.0625, 0.03125])
    bias = []
    for dt in steps:
        phi, g = one_step_maps(scheme, dt)
        assert np.max(np.abs(np.linalg.eigvals(phi))) < 1.0
        pd = linalg.solve_discrete_lyapunov(phi, np.outer(g, g))
        bias.append(np.abs(np.diag(pd) / np.diag(pc) - 1.0))
    bias = np.array(bias)
    for j in range(2):
        slope = np.polyfit(np.log(steps), np.log(bias[:, j]), 1)[0]
        assert abs(slope - SCHEMES[scheme].weak_order) < 0.25, (bias, slope)


@pytest.mark.parametrize("scheme, dt", [("heun", 0.125), ("euler_maruyama", 0.25),
                                        ("rk4", 0.125)])
def test_monte_carlo_stationary_variance(scheme, dt):
    """20000 paths from rest, 10 relaxation times 1/(zeta omega_0): the sample covariance
    matches the scheme's exact covariance after n steps, P_n = sum_j Phi^j g g^T Phi^jT,
    within 4.5 standard errors (var of a sample variance 2 s^4/(N-1); of a sample
    covariance (s_X^2 s_V^2 + c^2)/N), and the continuous Lyapunov solution within that plus
    the scheme's bias.  Euler at dt = 0.25 s has a 42 % bias, which the estimate must show.
    """
    p, f, m, c, k, eps = linear_oscillator()
    omega0 = math.sqrt(k / m)
    n_steps = int(math.ceil(10.0 / (ZETA * omega0) / dt))
    paths = 20000
    res = Simulator(p, f, dt=dt, scheme=scheme).run(np.zeros(2), n_paths=paths,
                                                    n_steps=n_steps, seed=77, record=False)
    est = np.cov(res.final.T)
    phi, g = one_step_maps(scheme, dt)
    pn = np.zeros((2, 2))
    step = np.outer(g, g)
    for _ in range(n_steps):
        pn = phi @ pn @ phi.T + step
    pc = continuous_covariance(m, c, k, eps)
    for j in range(2):
        se = pn[j, j] * math.sqrt(2.0 / (paths - 1))
        assert abs(est[j, j] - pn[j, j]) < 4.5 * se
        assert abs(est[j, j] - pc[j, j]) < 4.5 * se + abs(pn[j, j] - pc[j, j])
    se_xv = math.sqrt((pn[0, 0] * pn[1, 1] + pn[0, 1] ** 2) / paths)
    assert abs(est[0, 1] - pn[0, 1]) < 4.5 * se_xv
    assert abs(np.mean(res.final[:, 0])) < 4.5 * math.sqrt(pn[0, 0] / paths)
    if scheme == "euler_maruyama":
        assert abs(est[0, 0] / pc[0, 0] - 1) > 0.3  # the bias is resolved, not hidden


# --- deterministic orders ---------------------------------------------------------------------
@pytest.mark.parametrize("params, z0", MODELS)
@pytest.mark.parametrize("scheme", ["rk4", "heun", "euler_maruyama"])
def test_ode_order_self_convergence(params, z0, scheme):
    """Regular wave, no noise, T = 16 s: the final-state error against RK4 at a 16x finer
    step than the finest tested one shrinks as dt^(ode order)."""
    f = WaveForcing(noise="none")
    t_end = 16.0
    top = {"rk4": 0.25, "heun": 0.125, "euler_maruyama": 0.04}[scheme]
    steps = top / 2.0 ** np.arange(3)
    fine = steps[-1] / 16
    ref = Simulator(params, f, dt=fine, scheme="rk4").run(z0, n_steps=int(round(t_end / fine)))
    errs = []
    for h in steps:
        res = Simulator(params, f, dt=h, scheme=scheme).run(z0, n_steps=int(round(t_end / h)))
        errs.append(np.max(np.abs(res.final - ref.final) / np.max(np.abs(ref.final))))
    slope = np.polyfit(np.log(steps), np.log(errs), 1)[0]
    assert abs(slope - SCHEMES[scheme].ode_order) < 0.25, (errs, slope)


def test_shaping_filter_stationary_covariance():
    """White noise through the band-pass filter H(s) = K s / (s^2 + 2 lambda w_f s + w_f^2),
    K = 2 lambda w_f, into the linear oscillator: the 4-state system is linear, so the
    kernel's covariance after n steps (from its one-step maps) is exact; the Monte Carlo
    estimate must match it, and it must match the continuous Lyapunov solution up to
    Heun's O(dt^2) bias.  Closed form of the filter alone: var(w2) = eps^2 / (4 lambda w_f),
    so the filtered force K w2 has variance lambda w_f eps^2."""
    p, _, m, c, k, eps = linear_oscillator()
    lam, wf = 0.1, 2 * math.pi / 8.0
    f = WaveForcing(wave_amplitude=0.0, p_d=0.0, noise="filtered", noise_intensity=eps,
                    filter_damping=lam)
    quiet = WaveForcing(wave_amplitude=0.0, p_d=0.0, noise="filtered", noise_intensity=0.0,
                        filter_damping=lam)
    dt, paths = 0.125, 20000
    sim = Simulator(p, f, dt=dt, scheme="heun")
    assert sim.n_states == 4
    phi = Simulator(p, quiet, dt=dt, scheme="heun").run(np.eye(4), n_steps=1).final.T
    z1 = sim.run(np.zeros(4), n_steps=1, seed=1).final[0]
    g = z1 / normal(key_from_seed(1), 1, range(1))[0, 0]
    kf = 2 * lam * wf
    a = np.array([[0, 1, 0, 0], [-k / m, -c / m, 0, kf / m], [0, 0, 0, 1],
                  [0, 0, -wf**2, -2 * lam * wf]])
    gc = np.array([0, 0, 0, eps])
    pc = linalg.solve_continuous_lyapunov(a, -np.outer(gc, gc))
    assert pc[3, 3] == pytest.approx(eps**2 / (4 * lam * wf), rel=1e-10)
    pd = linalg.solve_discrete_lyapunov(phi, np.outer(g, g))
    # Heun's bias is O((w dt)^2) = O(1e-2) times a small constant: 0.13 % here
    np.testing.assert_allclose(np.diag(pd), np.diag(pc), rtol=5e-3)
    n_steps = int(math.ceil(10.0 / min(ZETA * math.sqrt(k / m), lam * wf) / dt))
    res = sim.run(np.zeros(2), n_paths=paths, n_steps=n_steps, seed=5, record=False)
    pn = np.zeros((4, 4))
    for _ in range(n_steps):
        pn = phi @ pn @ phi.T + np.outer(g, g)
    est = np.cov(res.final.T)
    for j in range(4):
        assert abs(est[j, j] - pn[j, j]) < 4.5 * pn[j, j] * math.sqrt(2.0 / (paths - 1))
