"""The JONSWAP sea the kernels evaluate: its spectrum, its variance, its arithmetic.

The kernels evaluate sum_k a_k cos(omega_k t + phi_ik) in product form from tabulated
cos/sin(omega_k t) (``offshore_gym.integrators._wave_forces``, the code the kernels inline),
with fused multiply-adds (``llvm.fma``) summed in groups of ceil(K / ``JGROUPS``)
harmonics.  The spectrum and variance tests use that code path on the half-step grid of a
simulator; the arithmetic tests pin its bits against an exact fused multiply-add written
here, compare its error with the unfused form's, and check that the bits do not depend on
how the steps are cut into calls or the paths into blocks and tiles.
"""

from __future__ import annotations

import math
from fractions import Fraction

import numba
import numpy as np
import pytest

from offshore_gym import BargeParams, CraneParams, Simulator, WaveForcing
from offshore_gym.forcing import froude_krylov, jonswap_spectrum
from offshore_gym.integrators import (
    BLOCK,
    CBLOCK,
    JGROUPS,
    TILE_PATHS,
    TILE_ROWS,
    _fma,
    _jonswap_basis,
    _jonswap_coeffs,
    _wave_forces,
    jonswap_coefficients,
    kernel,
)
from offshore_gym.rng import path_streams

FORCING = WaveForcing(noise="jonswap", hs=2.5, tp=8.0, gamma=3.3, n_harmonics=48)


def _forces(sim: Simulator, n_paths: int, n_half: int, seed: int) -> np.ndarray:
    """(n_half, n_paths) JONSWAP force (without the regular wave) at t = j dt / 2."""
    phases = np.ascontiguousarray(sim.phases(np.uint64(seed), 0, n_paths))
    cs, sn = _jonswap_basis(0.0, 0, sim.dt, n_half, sim._jfreq)
    ca, cb = _jonswap_coeffs(phases, sim._jamp, 0, n_paths)
    out = np.empty((n_half, n_paths))
    _wave_forces(np.zeros(n_half), 0, 0, n_half, 1, cs, sn, ca, cb, out)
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


def _two_product(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """a b = p + e exactly (Dekker's product with Veltkamp's split; no over/underflow)."""
    split = 134217729.0  # 2^27 + 1

    def halves(x):
        t = split * x
        hi = t - (t - x)
        return hi, x - hi

    p = a * b
    (ah, al), (bh, bl) = halves(a), halves(b)
    return p, ((ah * bh - p) + ah * bl + al * bh) + al * bl


def _fma_exact(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """IEEE-754 fusedMultiplyAdd a b + c, rounded once: the exact pieces of a b and c summed
    by ``math.fsum`` (correctly rounded)."""
    a, b, c = np.broadcast_arrays(*(np.asarray(x, dtype=float) for x in (a, b, c)))
    p, e = _two_product(a, b)
    out = [math.fsum(t) for t in zip(p.ravel().tolist(), e.ravel().tolist(),
                                      c.ravel().tolist(), strict=True)]
    return np.array(out).reshape(a.shape)


def _forces_fma(table, j0, first, n_half, stride, cs, sn, ca, cb):
    """The defining arithmetic of ``_wave_forces``, one IEEE operation at a time: per group
    of ceil(K / JGROUPS) harmonics p = fma(a_k, c, p), p = fma(-b_k, s, p) from p = 0;
    o = o + p from o = 0; table[j] + o."""
    out = np.full((n_half, ca.shape[1]), np.nan)
    nh = ca.shape[0]
    group = -(-nh // JGROUPS)
    for jj in range(first, n_half, stride):
        j = j0 + jj
        o = np.zeros(ca.shape[1])
        for k0 in range(0, nh, group):
            part = np.zeros(ca.shape[1])
            for k in range(k0, min(k0 + group, nh)):
                part = _fma_exact(ca[k], cs[j, k], part)
                part = _fma_exact(-cb[k], sn[j, k], part)
            o = o + part
        out[jj] = table[j] + o
    return out


def _forces_unfused(table, j0, n_half, stride, cs, sn, ca, cb):
    """The unfused sum the kernels used before issue 16, in its order: o = 0,
    o = o + (a_k c - b_k s) for k = 0 .. K-1, one IEEE operation at a time (NumPy)."""
    out = np.full((n_half, ca.shape[1]), np.nan)
    for jj in range(0, n_half, stride):
        j = j0 + jj
        o = np.zeros(ca.shape[1])
        for k in range(ca.shape[0]):
            o = o + (ca[k] * cs[j, k] - cb[k] * sn[j, k])
        out[jj] = table[j] + o
    return out


def test_exact_fma_reference_is_the_correctly_rounded_fused_result() -> None:
    """The test's fused multiply-add is exact rounding of a b + c (checked with fractions),
    and differs from the unfused fl(fl(a b) + c) where the product's low bits matter."""
    rng = np.random.default_rng(3)
    a, b, c = rng.standard_normal((3, 400)) * np.exp(rng.uniform(-20, 20, (3, 400)))
    got = _fma_exact(a, b, c)
    want = [float(Fraction(x) * Fraction(y) + Fraction(z))
            for x, y, z in zip(a, b, c, strict=True)]
    assert np.array_equal(got, np.array(want))
    x, y = 1.0 + 2.0**-30, 1.0 - 2.0**-30  # x y = 1 - 2^-60 exactly
    assert _fma_exact(np.array(x), np.array(y), np.array(-1.0)) == -(2.0**-60)
    assert x * y - 1.0 == 0.0


def test_compiled_fma_is_fused() -> None:
    """The kernels' fma rounds once: x y - 1 = -2^-60 where the unfused form gives 0; in
    the scalar intrinsic, the register tiles and the plain remainder loop alike."""
    from numba import njit

    @njit
    def scalar(x, y, z):
        return _fma(x, y, z)

    x, y = 1.0 + 2.0**-30, 1.0 - 2.0**-30
    assert scalar(x, y, -1.0) == -(2.0**-60)
    # one harmonic: p = fma(x, y, 0) = 1 (rounded); p = fma(-x, y, p) = 1 - x y = 2^-60
    for nb in (TILE_PATHS, TILE_PATHS + 1, 1):
        ca = np.full((1, nb), x)
        cs = np.full((3, 1), y)
        out = np.empty((3, nb))
        _wave_forces(np.zeros(3), 0, 0, 3, 1, cs, cs, ca, ca.copy(), out)
        assert np.all(out == 2.0**-60), nb


def test_register_tiles_give_the_bits_of_the_defining_sum() -> None:
    """The tiled evaluation (whole tiles of paths and half steps, then the remainders) is
    bitwise the defining grouped fused sum, for block widths around the tile width, harmonic
    counts giving groups of one and of several harmonics and a shorter last group (10 =
    3 + 3 + 3 + 1), both strides (RK4 every half step, Heun every step), an offset into
    the tabulated steps and a first row (a chunk's carried row) skipped."""
    rng = np.random.default_rng(16)
    for nb in (1, TILE_PATHS - 1, TILE_PATHS, TILE_PATHS + 3, 2 * TILE_PATHS + 1):
        for n_harm in (1, 3, 10, 64):
            n_half = 2 * TILE_ROWS + 3
            table = rng.standard_normal(n_half + 5)
            cs, sn = rng.standard_normal((2, n_half + 5, n_harm))
            ca, cb = np.ascontiguousarray(rng.standard_normal((2, n_harm, nb)))
            for stride, first in ((1, 0), (2, 2)):
                out = np.full((n_half, nb), np.nan)
                _wave_forces(table, 5, first, n_half, stride, cs, sn, ca, cb, out)
                ref = _forces_fma(table, 5, first, n_half, stride, cs, sn, ca, cb)
                assert np.array_equal(out, ref, equal_nan=True), (nb, n_harm, stride)


@pytest.mark.parametrize("n_harmonics", [1, 3, 8, 16, 64, 128])
def test_fused_sum_is_no_less_accurate_than_the_unfused_one(n_harmonics) -> None:
    """Against the exact sum of the same terms (the exact pieces of every product summed by
    ``math.fsum``), the kernels' grouped fused sum errs no more than the unfused form, in
    the maximum and the RMS over paths and half steps, relative to the force's standard
    deviation sqrt(sum a_k^2 / 2); both stay within a few units of the last place."""
    forcing = WaveForcing(noise="jonswap", hs=2.5, tp=8.0, n_harmonics=n_harmonics)
    sim = Simulator(BargeParams(), forcing)
    n, n_half = 48, 150
    phases = np.ascontiguousarray(sim.phases(np.uint64(7), 0, n))
    ca, cb = _jonswap_coeffs(phases, sim._jamp, 0, n)
    std = math.sqrt(0.5 * np.sum(sim._jamp**2))
    err_new, err_old = [], []
    for k0 in (0, 10**5):  # t up to about 2.5e4 s
        cs, sn = _jonswap_basis(0.0, k0, sim.dt, n_half, sim._jfreq)
        table = np.zeros(n_half)
        new = np.empty((n_half, n))
        _wave_forces(table, 0, 0, n_half, 1, cs, sn, ca, cb, new)
        old = _forces_unfused(table, 0, n_half, 1, cs, sn, ca, cb)
        p1, e1 = _two_product(cs[:, :, None], ca[None])
        p2, e2 = _two_product(sn[:, :, None], cb[None])
        terms = np.concatenate([p1, e1, -p2, -e2], axis=1)  # (n_half, 4K, n)
        exact = np.array([[math.fsum(terms[j, :, b]) for b in range(n)]
                          for j in range(n_half)])
        err_new.append((new - exact).ravel() / std)
        err_old.append((old - exact).ravel() / std)
    e_new, e_old = np.concatenate(err_new), np.concatenate(err_old)
    max_new, max_old = np.abs(e_new).max(), np.abs(e_old).max()
    rms_new, rms_old = np.sqrt(np.mean(e_new**2)), np.sqrt(np.mean(e_old**2))
    assert max_new <= max_old and rms_new <= rms_old, (max_new, max_old, rms_new, rms_old)
    assert max_old <= 50 * np.finfo(float).eps


def _jonswap_run(model, scheme, z, k0, n_steps, streams, u, coef, maxabs, sim, parallel):
    fn = kernel(1 if model == "crane" else 0, sim.scheme.code, sim._w[6], parallel)
    bad = np.zeros(z.shape[0], dtype=np.int64)
    fn(z, 0.25, k0, n_steps, sim.dt, sim._p, sim._w, streams, u, sim._jfreq, sim._jamp, coef,
       maxabs, bad)


@pytest.mark.parametrize("model", ["barge", "crane"])
@pytest.mark.parametrize("scheme", ["heun", "rk4"])
def test_jonswap_bits_do_not_depend_on_calls_chunks_blocks_or_tiles(model, scheme) -> None:
    """One call of 75 steps (three chunks of forces) against the same run cut into calls
    of 7, 1, 0, 33 and 34 steps (chunks starting at other steps, the carried row crossing
    calls), the parallel build on every thread, and the paths run in three separate groups
    (paths that were in a register tile land in the plain remainder loop and back), each
    with the coefficients in the block layout of its own paths."""
    params = CraneParams() if model == "crane" else BargeParams()
    forcing = WaveForcing(noise="jonswap", hs=2.5, tp=9.0, n_harmonics=19)
    sim = Simulator(params, forcing, scheme=scheme, dt=0.05)
    n = BLOCK + 57
    rng = np.random.default_rng(21)
    z0 = rng.normal(size=(n, sim.n_states)) * 0.5
    streams = path_streams(np.uint64(21), 0, n)
    u = np.ascontiguousarray(rng.normal(size=(n, 2)) * 1e4)
    phases = np.ascontiguousarray(sim.phases(np.uint64(21), 0, n))
    block = CBLOCK if model == "crane" else BLOCK

    def run(rows, calls, parallel=False):
        z = z0[rows].copy()
        mx = np.abs(z[:, : sim.n_mech])
        k = 3
        for m in calls:
            _jonswap_run(model, scheme, z, k, m, streams[rows], u[rows],
                         jonswap_coefficients(phases[rows], sim._jamp, block), mx, sim,
                         parallel)
            k += m
        return z, mx

    everything = np.arange(n)
    whole, mx_whole = run(everything, (75,))
    assert not np.array_equal(whole, z0)
    pieces = run(everything, (7, 1, 0, 33, 34))
    assert np.array_equal(pieces[0], whole) and np.array_equal(pieces[1], mx_whole)
    threads = numba.get_num_threads()
    try:
        for n_threads in sorted({1, threads}):
            numba.set_num_threads(n_threads)
            par = run(everything, (75,), parallel=True)
            assert np.array_equal(par[0], whole) and np.array_equal(par[1], mx_whole)
    finally:
        numba.set_num_threads(threads)
    for rows in (np.arange(5), np.arange(5, 5 + TILE_PATHS + 3), np.arange(5 + TILE_PATHS + 3, n)):
        part, mx_part = run(rows, (40, 35))
        assert np.array_equal(part, whole[rows]) and np.array_equal(mx_part, mx_whole[rows])
