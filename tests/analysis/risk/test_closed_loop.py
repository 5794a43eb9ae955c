"""Closed-loop risk: clip moments, Rice rates, the LSL kernel against its NumPy reference,
the mean path against a noise-free closed-loop simulation, Monte Carlo clones."""

from __future__ import annotations

import math

import gymnasium
import numpy as np
import pytest

import offshore_gym  # noqa: F401
from analysis.risk.closed_loop import (
    ClosedLoopLSL,
    LinearFeedback,
    PolicyOutputError,
    TorchPolicy,
    _level_terms,
    clip_moments,
    closed_loop_monte_carlo,
    policy_observations,
)
from analysis.risk.sea_filter import _target, fit_jonswap_filter, sea_filter
from offshore_gym.forcing import WaveForcing
from offshore_gym.integrators import W_FK
from offshore_gym.simulator import pack_forcing

KW = {"max_tagline": 2.5e5, "sigma": 0.08}
# a stabilising hand gain (user order X, X', alpha, alpha'): thruster on surge, tagline on sway
K = np.array([[0.2, 0.4, 0.0, 0.0], [0.0, 0.0, 4.0, 8.0]])
# LQR+ff gains of LimitedTagline (agents.lqr.LQRController, Q velocity weights x 0.1, R x 3)
LQR_K = np.array([[0.12353874, 1.49817713, -1.96979242, -2.21410324],
                  [0.04744447, 0.12333742, 7.99989124, 26.56049303]])
LQR_KW = np.array([[1.70948754, 0.45788548], [-0.62356706, -1.09537088]])


@pytest.fixture(scope="module")
def env():
    e = gymnasium.make("OffshoreCrane-v0", **KW)
    yield e.unwrapped
    e.close()


def _obs(task, rng, n):
    z = task.z_eq + rng.normal(size=(n, 4)) * np.array([0.5, 0.02, 0.1, 0.01])
    return policy_observations(task, z, rng.uniform(0, task.forcing.wave_period, n))


def test_clip_moments_match_quadrature():
    rng = np.random.default_rng(0)
    m, s = rng.normal(0, 1.2, 20), rng.uniform(0.05, 1.5, 20)
    # a fine Riemann sum of the standard normal (the clip's kinks defeat Gauss-Hermite)
    x = np.linspace(-9.0, 9.0, 36001)
    w = np.exp(-0.5 * x * x)
    w = w / w.sum()
    v = m[:, None] + s[:, None] * x[None, :]
    sat = np.clip(v, -1, 1)
    mean, var, gain = clip_moments(m, s)
    np.testing.assert_allclose(mean, sat @ w, atol=1e-6)
    np.testing.assert_allclose(var, (sat**2) @ w - (sat @ w) ** 2, atol=1e-6)
    np.testing.assert_allclose(gain, (np.abs(v) < 1) @ w, atol=1e-3)
    # s = 0: the deterministic clip and its derivative
    mean0, var0, gain0 = clip_moments(np.array([0.3, 2.0, -3.0]), np.zeros(3))
    np.testing.assert_array_equal(mean0, [0.3, 1.0, -1.0])
    np.testing.assert_array_equal(var0, 0.0)
    np.testing.assert_array_equal(gain0, [1.0, 0.0, 0.0])


def test_rice_rate_of_a_stationary_gaussian():
    # zero mean, independent x and x': nu(+-a) = (1/pi) (s_v / s_x) exp(-a^2 / 2 s_x^2)
    sx, sv, a = 0.05, 0.03, 0.1
    tail, rate = _level_terms(np.zeros(1), np.array([sx**2]), np.zeros(1), np.array([sv**2]),
                              np.zeros(1), a)
    assert rate[0] == pytest.approx(sv / sx / math.pi * math.exp(-0.5 * (a / sx) ** 2), rel=1e-12)
    assert tail[0] == pytest.approx(math.erfc(a / sx / math.sqrt(2)), rel=1e-12)


def test_kernel_matches_numpy_reference(env):
    obs = _obs(env.task, np.random.default_rng(1), 6)
    pol = LinearFeedback(K)
    fast = ClosedLoopLSL(env, pol, 6.0).profile(obs)
    ref = ClosedLoopLSL(env, pol, 6.0, kernel=False).profile(obs)
    np.testing.assert_allclose(fast["mean"], ref["mean"], rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(fast["risk"], ref["risk"], rtol=1e-7, atol=1e-10)


def test_mean_path_is_the_noise_free_closed_loop():
    # sigma = 0: the Gaussian stays a point, the LSL mean is the deterministic closed loop
    e = gymnasium.make("OffshoreCrane-v0", max_tagline=2.5e5, sigma=0.0).unwrapped
    task = e.task
    obs = _obs(task, np.random.default_rng(2), 3)
    pol = LinearFeedback(K, K_w=np.array([[0.1, -0.2], [0.05, 0.3]]))
    prof = ClosedLoopLSL(e, pol, 10.0, substeps=8).profile(obs)
    n_h = prof["mean"].shape[0] - 1
    z0 = prof["mean"][0]
    t0 = np.mod(np.arctan2(obs[:, 5], obs[:, 4]), 2 * np.pi) / task.omega
    for i in range(3):
        z = np.zeros((1, task.sim.n_states))
        z[0, :4] = z0[i]
        streams = np.zeros(1, dtype=np.uint64)
        for k in range(n_h):
            t = t0[i] + k * task.control_interval
            a = pol(policy_observations(task, z, t))
            task.sim.advance(z, step0=k * task.substeps, n_steps=task.substeps,
                             streams=streams, u=np.ascontiguousarray(a @ task.B_force.T),
                             phases=task.sim.phases(0, 0, 1), bad=np.zeros(1, np.int64),
                             t_start=t0[i])
            # RK4 at 0.0625 s against RK4 at 0.0625 s of the moment equations
            np.testing.assert_allclose(prof["mean"][k + 1, i], z[0, :4], rtol=1e-6,
                                       atol=1e-8 * np.array([1, 1e-2, 1, 1e-2]).max())
    e.close()


def test_monte_carlo_clones(env):
    task = env.task
    pol = LinearFeedback(K)
    rng = np.random.default_rng(3)
    obs = _obs(task, rng, 4)
    p1, se1 = closed_loop_monte_carlo(env, obs, pol, 5.0, 64, seed=11)
    p2, _ = closed_loop_monte_carlo(env, obs, pol, 5.0, 64, seed=11)
    np.testing.assert_array_equal(p1, p2)
    np.testing.assert_allclose(se1, np.sqrt(p1 * (1 - p1) / 64))
    # a state far beyond the sway limit exceeds at the first step, surely
    far = obs[:1].copy()
    far[0, 2] = 0.3
    assert closed_loop_monte_carlo(env, far, pol, 1.0, 16, seed=0)[0][0] == 1.0


def test_lsl_agrees_with_monte_carlo_on_an_uncertain_state(env):
    # the tuned LQR+ff of LimitedTagline (R x 3, velocity weights x 0.1: agents.lqr design,
    # gains copied) and a load swinging outwards (alpha 0.06 rad, alpha' 0.07 rad/s)
    task = env.task
    pol = LinearFeedback(LQR_K, LQR_KW)
    z = task.z_eq.copy()
    z[1], z[3] = 0.06, 0.07
    obs = policy_observations(task, z[None, :], np.array([1.0]))
    q, se = closed_loop_monte_carlo(env, obs, pol, 8.0, 1000, seed=5)
    r = ClosedLoopLSL(env, pol, 8.0)(obs)
    assert 0.1 < q[0] < 0.5  # measured 0.25 with 400 clones
    # Gaussian closure and Poisson crossings: measured 0.33 against 0.25; 0.12 allows that
    # and 4 standard errors of 1000 clones (0.055)
    assert abs(r[0] - q[0]) < 0.12
    # the peak mass is a lower bound of the Rice form
    prof = ClosedLoopLSL(env, pol, 8.0).profile(obs)
    assert prof["peak"][0] <= prof["risk"][0]


def test_torch_policy_jacobian_of_a_linear_layer():
    torch = pytest.importorskip("torch")
    lin = torch.nn.Linear(6, 2)
    pol = TorchPolicy(lin, n_mech=4)
    obs = np.random.default_rng(4).normal(size=(5, 6))
    v, jac = pol.linearize(obs)
    np.testing.assert_allclose(jac, np.broadcast_to(lin.weight.detach().numpy()[:, :4],
                                                    (5, 2, 4)), rtol=1e-6)
    np.testing.assert_allclose(v, lin(torch.as_tensor(obs, dtype=torch.float32))
                               .detach().numpy(), rtol=1e-5)


def test_bad_input(env):
    pol = LinearFeedback(K)
    obs = _obs(env.task, np.random.default_rng(5), 2)
    for h in (0.0, -1.0):
        with pytest.raises(ValueError, match="horizon"):
            ClosedLoopLSL(env, pol, h)
        with pytest.raises(ValueError, match="horizon"):
            closed_loop_monte_carlo(env, obs, pol, h, 4, seed=0)

    def nan_policy(o):
        return np.full((o.shape[0], 2), np.nan)

    with pytest.raises(PolicyOutputError, match="non-finite"):
        closed_loop_monte_carlo(env, obs, nan_policy, 2.0, 4, seed=0)

    class NaNLinear:
        def linearize(self, o):
            return np.full((o.shape[0], 2), np.nan), np.zeros((o.shape[0], 2, 4))

    with pytest.raises(PolicyOutputError):
        ClosedLoopLSL(env, NaNLinear(), 2.0)(obs)
    with pytest.raises(TypeError, match="linearize"):
        ClosedLoopLSL(env, nan_policy, 2.0)


@pytest.mark.parametrize("activation", ["tanh", "relu", "identity"])
def test_mlp_jacobian_matches_central_differences(activation):
    from analysis.risk.closed_loop_mlp import MLPPolicy

    rng = np.random.default_rng(6)
    widths = [6, 16, 12, 2]
    layers = [(rng.normal(size=(o, i)) / math.sqrt(i), rng.normal(size=o) * 0.1)
              for i, o in zip(widths[:-1], widths[1:], strict=True)]
    scale = np.array([5.0, 1.0, 0.1, 0.05, 1.0, 1.0])
    pol = MLPPolicy(layers, activation, scale, n_mech=4)
    obs = rng.normal(size=(7, 6)) * scale
    v, jac = pol.linearize(obs)
    assert v.shape == (7, 2) and jac.shape == (7, 2, 4)
    for j in range(4):  # float64: central differences agree to O(h^2)
        d = np.zeros(6)
        d[j] = 1e-6 * scale[j]
        fd = (pol.pre_clip(obs + d) - pol.pre_clip(obs - d)) / (2 * d[j])
        np.testing.assert_allclose(jac[:, :, j], fd, rtol=1e-5, atol=1e-7)
    np.testing.assert_allclose(pol(obs), np.clip(v, -1, 1))


def test_mlp_policy_in_torch_equals_torch_func():
    torch = pytest.importorskip("torch")
    from analysis.risk.closed_loop_mlp import MLPPolicy

    torch.manual_seed(0)
    net = torch.nn.Sequential(torch.nn.Linear(6, 32), torch.nn.Tanh(), torch.nn.Linear(32, 32),
                              torch.nn.Tanh(), torch.nn.Linear(32, 2))
    scale = torch.tensor([5.0, 1.0, 0.1, 0.05, 1.0, 1.0])
    ref = TorchPolicy(lambda o: net(o / scale), n_mech=4)
    lin = [m for m in net if isinstance(m, torch.nn.Linear)]
    fast = MLPPolicy([(m.weight.detach(), m.bias.detach()) for m in lin], "tanh",
                     scale.numpy(), n_mech=4)
    obs = np.random.default_rng(7).normal(size=(9, 6)) * scale.numpy()
    (v0, j0), (v1, j1) = ref.linearize(obs), fast.linearize(obs)
    np.testing.assert_allclose(v1, v0, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(j1, j0, rtol=1e-4, atol=1e-5)
    with torch.no_grad():  # live views: an in-place weight update shows at the next call
        lin[-1].weight.mul_(2.0)
        lin[-1].bias.mul_(2.0)
    np.testing.assert_allclose(fast.linearize(obs)[1], 2 * j1, rtol=1e-6)


def test_mlp_policy_shapes_are_checked():
    from analysis.risk.closed_loop_mlp import MLPPolicy

    with pytest.raises(ValueError, match=r"layers\[1\]"):
        MLPPolicy([(np.zeros((4, 6)), np.zeros(4)), (np.zeros((2, 5)), np.zeros(2))], "tanh",
                  np.ones(6), 4)
    with pytest.raises(ValueError, match="activation"):
        MLPPolicy([(np.zeros((2, 6)), np.zeros(2))], "softsign", np.ones(6), 4)


# --- filtered and JONSWAP seas (issue 12): the sea's filter appended to the Gaussian ------------
IRREGULAR = "OffshoreCraneIrregular-v1"
# the tuned LQR+ff of Irregular (agents.learners.residual.base_controller, gains copied; its
# feedforward gain is 0: there is no regular wave)
IRR_K = np.array([[0.31546248334777655, 2.5131492818609935, -3.8170242221119244,
                   -3.1661019985277794],
                  [0.08391242680329691, 0.3136379544301744, 18.915132705064902,
                   44.87979373913353]])
# the forcing's band-pass filter tuned near Irregular's sea (order-2 fit: omega_0 0.590 rad/s,
# lambda 0.101, force std 2.06 MN), no regular wave
FILTERED = {"wave_amplitude": 0.0, "noise": "filtered", "noise_intensity": 8.4e6,
            "filter_frequency": 0.59, "filter_damping": 0.1}


@pytest.fixture(scope="module")
def irregular():
    e = gymnasium.make(IRREGULAR)
    yield e.unwrapped
    e.close()


@pytest.fixture(scope="module")
def filtered():
    e = gymnasium.make("OffshoreCrane-v0", max_tagline=2.5e5, forcing=WaveForcing(**FILTERED))
    yield e.unwrapped
    e.close()


def _free_clones(task, z0, t0, n_steps, m, seed, sea=None):
    """(n_steps + 1, m, n_mech) states of m uncontrolled clones of z0 from t0 (fresh sea)."""
    from offshore_gym.rng import key_from_seed, path_streams

    sim, n = task.sim, task.n_mech
    key = key_from_seed(np.random.default_rng(seed))
    z = np.zeros((m, sim.n_states))
    z[:, :n] = z0
    if sea is not None:
        root = np.linalg.cholesky(sea.stationary_covariance())
        z[:, n:] = np.random.default_rng(seed + 1).standard_normal((m, sea.order)) @ root.T
    streams, phases = path_streams(key, 0, m), sim.phases(key, 0, m)
    out = [z[:, :n].copy()]
    for k in range(n_steps):
        sim.advance(z, step0=k * task.substeps, n_steps=task.substeps, streams=streams,
                    u=np.zeros((m, 2)), phases=phases, bad=np.zeros(m, np.int64), t_start=t0)
        out.append(z.copy())
    return np.stack([o[:, :n] for o in out]), z


def test_filtered_sea_is_the_forcings_own_filter(filtered):
    task = filtered.task
    f = task.forcing
    sea = sea_filter(f, task.params)
    eps, wf, lam = f.epsilon, f.filter_omega, f.filter_damping
    # closed form of the stationary Lyapunov equation of w1' = w2, w2' = -wf^2 w1 - 2 lam wf
    # w2 + eps xi: diag(eps^2 / (4 lam wf^3), eps^2 / (4 lam wf)); force K w2, K = 2 lam wf
    exact = np.diag([eps**2 / (4 * lam * wf**3), eps**2 / (4 * lam * wf)])
    np.testing.assert_allclose(sea.stationary_covariance(), exact, rtol=1e-10,
                               atol=1e-12 * exact.max())
    assert sea.force_variance() == pytest.approx(lam * wf * eps**2, rel=1e-10)
    assert sea.C[1] == pack_forcing(f, task.params)[W_FK]
    # the simulator's own filter keeps that stationary law: 20000 paths from N(0, P_s) over
    # 20 s; a variance estimate of 20000 draws has relative s.e. sqrt(2 / 20000) = 1 %
    _, z = _free_clones(task, task.z_eq, 0.0, 40, 20000, seed=8, sea=sea)
    var = np.var(z[:, 4:6], axis=0)
    np.testing.assert_allclose(var, np.diag(sea.stationary_covariance()), rtol=0.05)


@pytest.mark.parametrize("order", [2, 4])
def test_jonswap_filter_variance_and_spectrum(irregular, order):
    task = irregular.task
    f = task.forcing
    sea = fit_jonswap_filter(f, task.params, order)
    _, amp, _ = f.jonswap_components(task.params)
    # the variance is matched exactly: the 64 components' sum F_k^2 / 2
    assert sea.force_variance() == pytest.approx(0.5 * np.sum(amp**2), rel=1e-9)
    # the spectrum integrates to that variance (S ~ omega^-2 (order 2) or omega^-4 above the
    # peak: the tail beyond 60 omega_p holds < 0.5 % for order 2)
    wp = 2 * np.pi / f.tp
    w = np.linspace(1e-4, 60 * wp, 600_001)
    assert np.trapezoid(sea.spectrum(w), w) == pytest.approx(sea.force_variance(), rel=0.006)
    # near the pendulum (0.572 rad/s = the peak of this sea) the fit is within its stated
    # accuracy (measured: order 4 +1 %, order 2 -10 %)
    w_pend = np.array([0.572])
    ratio = sea.spectrum(w_pend)[0] / _target(f, task.params, w_pend)[0]
    assert abs(ratio - 1) < (0.03 if order == 4 else 0.15)
    # the fitted peak sits near the target's peak frequency (measured +1.7 % for order 2,
    # -0.4 % for order 4; the fit's grid step is 0.66 % of omega_p)
    g = wp * np.linspace(0.3, 2.0, 1701)
    assert g[np.argmax(sea.spectrum(g))] == pytest.approx(g[np.argmax(_target(f, task.params, g))],
                                                          rel=0.03)


@pytest.mark.parametrize("sea", ["jonswap-2", "jonswap-4", "filtered"])
def test_kernel_matches_numpy_reference_with_a_sea_filter(irregular, filtered, sea):
    env = filtered if sea == "filtered" else irregular
    order = 4 if sea == "jonswap-4" else 2
    obs = _obs(env.task, np.random.default_rng(9), 5)
    pol = LinearFeedback(IRR_K)
    fast = ClosedLoopLSL(env, pol, 6.0, sea_order=order).profile(obs)
    ref = ClosedLoopLSL(env, pol, 6.0, sea_order=order, kernel=False).profile(obs)
    for key in ("mean", "std", "sea_force_std"):
        np.testing.assert_allclose(fast[key], ref[key], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(fast["risk"], ref["risk"], rtol=1e-7, atol=1e-10)


@pytest.mark.parametrize("order", [2, 4])
def test_open_loop_response_matches_monte_carlo_of_the_64_harmonics(irregular, order):
    # uncontrolled (nearly linear over 10 s from rest): the LSL's std of X, alpha, X',
    # alpha' against 4000 clones of the simulator's JONSWAP sum; the sea force's std stays
    # the components' sqrt(sum F_k^2 / 2) (the filter starts stationary)
    task = irregular.task
    est = ClosedLoopLSL(irregular, LinearFeedback(np.zeros((2, 4))), 10.0, sea_order=order)
    prof = est.profile(policy_observations(task, task.z_eq[None, :], np.zeros(1)))
    _, amp, _ = task.forcing.jonswap_components(task.params)
    np.testing.assert_allclose(prof["sea_force_std"], np.sqrt(0.5 * np.sum(amp**2)), rtol=1e-9)
    states, _ = _free_clones(task, task.z_eq, 0.0, 20, 4000, seed=10)
    mc_std = np.std(states[-1], axis=0)
    # a std from 4000 clones has relative s.e. 1 / sqrt(8000) = 1.1 %: 3 s.e. plus the fit's
    # spectral error over the band (measured ratios 0.95-1.06 for both orders) -> 9 %
    np.testing.assert_allclose(prof["std"][-1, 0], mc_std, rtol=0.09)


@pytest.mark.parametrize("sea", ["jonswap", "filtered"])
def test_lsl_agrees_with_monte_carlo_on_uncertain_irregular_states(irregular, filtered, sea):
    # the tuned LQR+ff of Irregular and loads swinging outwards (alpha, alpha') near the
    # edge of what the 250 kN tagline can catch within 8 s
    env = irregular if sea == "jonswap" else filtered
    task = env.task
    z = np.repeat(task.z_eq[None, :], 3, axis=0)
    z[:, 1] = [0.07, 0.065, 0.07]
    z[:, 3] = [0.055, 0.065, 0.06]
    obs = policy_observations(task, z, np.zeros(3))
    pol = LinearFeedback(IRR_K)
    m = 2000
    q, se = closed_loop_monte_carlo(env, obs, pol, 8.0, m, seed=5)
    r = ClosedLoopLSL(env, pol, 8.0)(obs)
    # measured q 0.39, 0.87, 0.83 (jonswap); 0.41, 0.87, 0.85 (filtered)
    assert np.all((q > 0.2) & (q < 0.95))
    # measured |r - q| <= 0.013 with 2000 clones; allowed: 4 binomial s.e. + 0.02 of model
    # error (Gaussian closure, Poisson crossings)
    assert np.all(np.abs(r - q) < 4 * np.sqrt(q * (1 - q) / m) + 0.02)


def test_barge_with_its_single_actuator():
    # the barge has the thruster only (no tagline column in B_force): its held-force scale
    # falls back to 1 N and the LSL agrees with the clones on two uncertain states
    e = gymnasium.make("OffshoreBarge-v0", sigma=0.05).unwrapped
    task = e.task
    pol = LinearFeedback(np.array([[0.3, 0.5]]))
    z = task.z_eq[None, :] + np.array([[1.0, 0.0], [0.5, 0.2]])
    obs = policy_observations(task, z, np.zeros(2))
    m = 2000
    q, _ = closed_loop_monte_carlo(e, obs, pol, 10.0, m, seed=0)
    r = ClosedLoopLSL(e, pol, 10.0)(obs)
    assert np.all((q > 0.2) & (q < 0.8))  # measured 0.35, 0.62
    # measured |r - q| 0.019, 0.029: 4 binomial s.e. + 0.03 of model error
    assert np.all(np.abs(r - q) < 4 * np.sqrt(q * (1 - q) / m) + 0.03)
    e.close()


@pytest.mark.parametrize("sea", ["white", "filtered", "jonswap"])
def test_monte_carlo_truth_does_not_depend_on_the_batch(env, filtered, irregular, sea):
    # four states of one phase group: with batch = m each is simulated alone (first clone
    # m j), with batch = 4 m together; every random number of a clone (noise, JONSWAP
    # phases, the filter's stationary start) comes from the clone's own stream, so the
    # counts are bitwise equal
    e = {"white": env, "filtered": filtered, "jonswap": irregular}[sea]
    task = e.task
    z = np.repeat(task.z_eq[None, :], 4, axis=0)
    z[:, 1], z[:, 3] = 0.07, 0.06
    obs = policy_observations(task, z, np.zeros(4))
    pol, m = LinearFeedback(IRR_K), 64
    alone, _ = closed_loop_monte_carlo(e, obs, pol, 4.0, m, seed=5, batch=m)
    together, _ = closed_loop_monte_carlo(e, obs, pol, 4.0, m, seed=5, batch=4 * m)
    np.testing.assert_array_equal(alone, together)
    assert np.all((together > 0.0) & (together < 1.0))  # uncertain, so the draws matter


def test_sea_order_is_checked(irregular):
    pol = LinearFeedback(IRR_K)
    for bad in (3, 0, 6):
        with pytest.raises(ValueError, match=f"sea_order must be one of \\[2, 4\\], got {bad}"):
            ClosedLoopLSL(irregular, pol, 2.0, sea_order=bad)
    for bad in (4.5, "4", True, None):
        with pytest.raises(TypeError, match="sea_order must be an integer"):
            ClosedLoopLSL(irregular, pol, 2.0, sea_order=bad)
    # an integral float is the integer (offshore_gym.validators.check_int)
    assert ClosedLoopLSL(irregular, pol, 2.0, sea_order=4.0).sea.kind == "jonswap-4"
    task = irregular.task
    with pytest.raises(TypeError, match="order must be an integer"):
        fit_jonswap_filter(task.forcing, task.params, 2.5)
    with pytest.raises(ValueError, match="order must be one of"):
        fit_jonswap_filter(task.forcing, task.params, 3)
    with pytest.raises(ValueError, match="forcing.noise must be 'jonswap', got 'white'"):
        fit_jonswap_filter(WaveForcing(noise="white"), task.params)


def test_filtered_sea_of_zero_intensity_is_the_noise_free_sea():
    # the filter's states start at their stationary law N(0, 0) and stay 0: the LSL (a
    # known state under no noise keeps zero covariance, every cubature point at the mean)
    # and the clones are those of the noise-free sea.  It used to divide by the sea
    # force's standard deviation 0 (ZeroDivisionError in the kernel, Cholesky of 0)
    pol = LinearFeedback(K)
    out = {}
    for noise in ("filtered", "none"):
        kw = {"noise_intensity": 0.0} if noise == "filtered" else {}
        e = gymnasium.make("OffshoreCrane-v0", max_tagline=2.5e5,
                           forcing=WaveForcing(noise=noise, **kw)).unwrapped
        task = e.task
        z = task.z_eq + np.array([[0.0, 0.02, 0.0, 0.03], [0.0, 0.06, 0.0, 0.08]])
        obs = policy_observations(task, z, np.zeros(2))
        out[noise] = (ClosedLoopLSL(e, pol, 6.0).profile(obs),
                      ClosedLoopLSL(e, pol, 6.0, kernel=False).profile(obs),
                      closed_loop_monte_carlo(e, obs, pol, 6.0, 8, seed=0)[0])
        e.close()
    (fk, fr, fq), (nk, _, nq) = out["filtered"], out["none"]
    for prof in (fk, fr):
        np.testing.assert_allclose(prof["mean"], nk["mean"], rtol=1e-12, atol=1e-12)
        np.testing.assert_array_equal(prof["sea_force_std"], 0.0)
        np.testing.assert_allclose(prof["risk"], nk["risk"], atol=1e-12)
    np.testing.assert_array_equal(fq, nq)
    assert set(nq) == {0.0, 1.0} and np.array_equal(nk["risk"], nq)  # one safe, one not
