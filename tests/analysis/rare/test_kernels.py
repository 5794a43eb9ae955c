"""The given-noise integrators against the simulator and against closed forms."""

from __future__ import annotations

import numpy as np
import pytest

from analysis.rare import OscillatorProblem, SeaProblem
from offshore_gym import BargeParams, CraneParams, WaveForcing
from offshore_gym.rng import key_from_seed, normal, path_streams

CASES = [
    (BargeParams(), WaveForcing(sigma=0.01), "rk4"),
    (CraneParams(), WaveForcing(sigma=0.01), "rk4"),
    (CraneParams(), WaveForcing(sigma=0.01), "heun"),
    (BargeParams(), WaveForcing(sigma=0.01, noise="filtered"), "rk4"),
    (CraneParams(), WaveForcing(sigma=0.01, noise="filtered"), "heun"),
    (CraneParams(), WaveForcing(noise="jonswap", hs=2.0, tp=9.0, n_harmonics=8), "rk4"),
    (BargeParams(), WaveForcing(noise="jonswap", hs=2.0, tp=9.0, n_harmonics=19), "heun"),
    (BargeParams(), WaveForcing(noise="jonswap", hs=2.0, tp=9.0, n_harmonics=19), "rk4"),
    (CraneParams(), WaveForcing(noise="jonswap", hs=2.0, tp=9.0, n_harmonics=19), "heun"),
]


@pytest.mark.parametrize(("params", "forcing", "scheme"), CASES)
def test_given_noise_reproduces_simulator_run(params, forcing, scheme):
    prob = SeaProblem(params, forcing, horizon=4 * forcing.wave_period, scheme=scheme)
    # JONSWAP: 40 paths, so the simulator sums most of them in its register tiles
    n, steps, seed = (40 if forcing.noise == "jonswap" else 7), prob.n_control * prob.n_sub, 11
    key = key_from_seed(seed)
    ref = prob.sim.run(prob.z0[: prob.spec.n_state], n_paths=n, n_steps=steps, seed=seed,
                       record=False).final
    z = prob.initial_states(n)
    u = normal(key, range(n), range(steps))
    phases = prob.phases(key, 0, n)
    for k in range(prob.n_control):
        prob.advance_given(z, k, np.ascontiguousarray(u[:, k * prob.n_sub:(k + 1) * prob.n_sub]),
                           phases)
    # the JONSWAP sea too: both sum it by offshore_gym.integrators.jonswap_force
    np.testing.assert_array_equal(z, ref)


def test_stream_and_given_paths_agree_with_a_policy():
    """advance (simulator streams) and advance_given (normals) are one path, policy in loop."""
    params, forcing = CraneParams(), WaveForcing(sigma=0.01)
    gain = np.array([[0.0, 0.0, 1e3, 0.0], [0.0, 0.0, 0.0, 1e2]])
    prob = SeaProblem(params, forcing, horizon=3 * forcing.wave_period,
                      policy=lambda obs: -obs[:, :4] @ gain.T, b_force=np.eye(2))
    n, key = 5, key_from_seed(3)
    streams = path_streams(key, 0, n)
    z1, z2 = prob.initial_states(n), prob.initial_states(n)
    u = normal(key, range(n), range(prob.n_control * prob.n_sub))
    for k in range(prob.n_control):
        prob.advance(z1, k, streams, prob.phases(key, 0, n))
        prob.advance_given(z2, k, np.ascontiguousarray(u[:, k * prob.n_sub:(k + 1) * prob.n_sub]),
                           prob.phases(key, 0, n))
    np.testing.assert_array_equal(z1, z2)
    assert not np.array_equal(z1[:, 1], np.zeros(n))


def test_oscillator_stationary_variance():
    """Ensemble variance of x at t = 25 s (8 relaxation times) vs pi S / (2 zeta omega^3)."""
    prob = OscillatorProblem(horizon=25.0)
    n = 4000
    u = np.random.default_rng(0).standard_normal((n, prob.dim))
    z, m = np.zeros((n, 2)), np.zeros(n)
    from analysis.rare.kernels import oscillator_advance

    oscillator_advance(z, u, prob.omega, prob.zeta, prob.scale, prob.dt, m)
    var = z[:, 0].var()
    # at t = 25 s the transient factor 1 - exp(-2 zeta omega t) is 1 - 4e-4; the sample
    # variance of n normals has relative std sqrt(2 / n) = 2.2 %: 4 sigma band
    assert var == pytest.approx(prob.stationary_std**2, rel=4 * np.sqrt(2.0 / n))
    assert np.all(m >= np.abs(z[:, 0]))
