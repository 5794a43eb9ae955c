"""The JONSWAP sea the kernels evaluate: its spectrum against the target, its variance.

The kernels evaluate sum_k a_k cos(omega_k t + phi_ik) in product form from tabulated
cos/sin(omega_k t) (``offshore_gym.integrators._wave_forces``, the code the kernels inline).
Both tests use that code path on the half-step grid of a simulator.
"""

from __future__ import annotations

import numpy as np

from offshore_gym import BargeParams, Simulator, WaveForcing
from offshore_gym.forcing import froude_krylov, jonswap_spectrum
from offshore_gym.integrators import _jonswap_basis, _jonswap_coeffs, _wave_forces

FORCING = WaveForcing(noise="jonswap", hs=2.5, tp=8.0, gamma=3.3, n_harmonics=48)


def _forces(sim: Simulator, n_paths: int, n_half: int, seed: int) -> np.ndarray:
    """(n_half, n_paths) JONSWAP force (without the regular wave) at t = j dt / 2."""
    phases = np.ascontiguousarray(sim.phases(np.uint64(seed), 0, n_paths))
    cs, sn = _jonswap_basis(0.0, 0, sim.dt, n_half, sim._jfreq)
    ca, cb = _jonswap_coeffs(phases, sim._jamp, 0, n_paths)
    out = np.empty((n_half, n_paths))
    _wave_forces(np.zeros(n_half), 0, n_half, 1, cs, sn, ca, cb, out)
    return out


def test_force_spectrum_matches_the_jonswap_target() -> None:
    """Demodulated amplitude of each harmonic = sqrt(2 S(f_k) df) |k_FK(omega_k)|.

    With a Hann window w over the record, the estimate C_k = 2 sum_j w_j F_j
    e^{-i omega_k t_j} / sum_j w_j of a path differs from a_k e^{i phi_k} by the leakage
    of the other components only, bounded by a_k L_k with
    L_k = [sum_{m != k} a_m |W(omega_m - omega_k)| + sum_m a_m |W(omega_m + omega_k)|] / a_k,
    W the normalised window transform; the tolerance is that bound, computed here.
    """
    params = BargeParams()
    sim = Simulator(params, FORCING)
    n_half = 2 * 12000  # 6000 s of record
    t = 0.5 * sim.dt * np.arange(n_half)
    f = _forces(sim, 8, n_half, seed=4)
    w = np.hanning(n_half)
    omega = sim._jfreq
    e = np.exp(-1j * np.outer(omega, t))  # (K, T)
    c = 2.0 * (e * w) @ f / w.sum()  # (K, paths)

    def window(d):
        return np.abs(np.exp(1j * np.outer(d, t)) @ w) / w.sum()

    fp = 1.0 / FORCING.tp
    df = (3.0 - 0.5) * fp / FORCING.n_harmonics
    fk = omega / (2.0 * np.pi)
    kr, ki = froude_krylov(params, omega)
    target = np.sqrt(2.0 * jonswap_spectrum(fk, FORCING.hs, FORCING.tp, FORCING.gamma) * df)
    target = target * np.hypot(kr, ki)
    amp = sim._jamp
    np.testing.assert_allclose(amp, target, rtol=1e-12)
    for k in range(omega.size):
        others = np.delete(np.arange(omega.size), k)
        leak = (amp[others] @ window(omega[others] - omega[k])
                + amp @ window(omega + omega[k])) / amp[k]
        est = np.abs(c[k])
        assert np.all(np.abs(est / target[k] - 1.0) <= leak + 1e-9), (k, est / target[k], leak)
    # the estimated spectrum, averaged over paths, against the target where it carries energy
    s_est = (np.abs(c) ** 2).mean(axis=1) / (2.0 * df * (kr**2 + ki**2))
    s_true = jonswap_spectrum(fk, FORCING.hs, FORCING.tp, FORCING.gamma)
    big = s_true > 0.05 * s_true.max()
    np.testing.assert_allclose(s_est[big], s_true[big], rtol=0.02)


def test_ensemble_variance_matches_the_sum_of_component_variances() -> None:
    """E[F^2] = sum a_k^2 / 2 over random phases; the sample mean of F^2 over N paths has
    variance (E[F^4] - E[F^2]^2) / N with E[F^4] = 3 s^4 - (3/8) sum a_k^4: 5 sigma."""
    sim = Simulator(BargeParams(), FORCING)
    n = 20000
    f = _forces(sim, n, 3, seed=9)[2]
    a = sim._jamp
    s2 = 0.5 * np.sum(a**2)
    m4 = 3.0 * s2**2 - 0.375 * np.sum(a**4)
    se = np.sqrt((m4 - s2**2) / n)
    assert abs(np.mean(f**2) - s2) <= 5.0 * se
    assert abs(np.mean(f)) <= 5.0 * np.sqrt(s2 / n)


def _forces_numpy(table, j0, n_half, stride, cs, sn, ca, cb):
    """The sum in its defining order, one IEEE operation at a time (NumPy, no FMA)."""
    out = np.full((n_half, ca.shape[1]), np.nan)
    for jj in range(0, n_half, stride):
        j = j0 + jj
        o = np.zeros(ca.shape[1])
        for k in range(ca.shape[0]):
            o = o + (ca[k] * cs[j, k] - cb[k] * sn[j, k])
        out[jj] = table[j] + o
    return out


def test_register_tiles_give_the_bits_of_the_plain_sum() -> None:
    """The tiled evaluation (whole tiles of paths and half steps, then the remainders) is
    bitwise the harmonic-order sum, for block widths around the tile width, both strides
    (RK4 every half step, Heun every step) and an offset into the tabulated steps."""
    from offshore_gym.integrators import TILE_PATHS, TILE_ROWS

    rng = np.random.default_rng(16)
    for nb in (1, TILE_PATHS - 1, TILE_PATHS, TILE_PATHS + 3, 256):
        for n_harm in (1, 17, 64):
            n_half = 2 * TILE_ROWS + 3
            table = rng.standard_normal(n_half + 5)
            cs, sn = rng.standard_normal((2, n_half + 5, n_harm))
            ca, cb = rng.standard_normal((2, n_harm, nb))
            for stride in (1, 2):
                out = np.full((n_half, nb), np.nan)
                _wave_forces(table, 5, n_half, stride, cs, sn, np.ascontiguousarray(ca),
                             np.ascontiguousarray(cb), out)
                ref = _forces_numpy(table, 5, n_half, stride, cs, sn, ca, cb)
                assert np.array_equal(out, ref, equal_nan=True), (nb, n_harm, stride)
