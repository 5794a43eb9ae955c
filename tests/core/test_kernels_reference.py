"""The split kernels against today's straightforward kernels: bitwise-equal arrays.

``_reference_kernels.py`` holds the kernels as they were before the split (one loop per
path with the scheme and noise branches inside, a cosine per JONSWAP harmonic).  For every
model x scheme x noise, serial and parallel builds, with and without the running maxima,
with per-path and shared controls, the new kernels must give the same bits (the JONSWAP
sea excepted: there the force is evaluated in product form, equal up to rounding, bounded
below).  Also: independence from the thread count and from cutting a run into calls.
"""

from __future__ import annotations

import numba
import numpy as np
import pytest

from offshore_gym import BargeParams, CraneParams, Simulator, WaveForcing
from offshore_gym.integrators import (
    BLOCK,
    SCHEMES,
    _jonswap_basis,
    _jonswap_coeffs,
    _wave_forces,
    advance_barge,
    advance_crane,
    kernel,
)
from offshore_gym.rng import path_streams

try:  # tests/core as a package or as a rootdir-relative folder
    from . import _reference_kernels as ref
except ImportError:
    import _reference_kernels as ref

N_PATHS = BLOCK + 57  # one full block and a partial one
N_STEPS = 24
NOISES = ("none", "white", "filtered", "jonswap")
MODELS = ("barge", "crane")


def _forcing(noise: str) -> WaveForcing:
    if noise == "none":
        return WaveForcing(noise="none")
    if noise == "jonswap":
        return WaveForcing(noise="jonswap", hs=2.0, tp=8.0, n_harmonics=16)
    return WaveForcing(sigma=0.05, noise=noise)


def _case(model: str, noise: str, scheme: str, seed: int = 3):
    """Simulator and kernel inputs of a small ensemble with random states and controls."""
    params = CraneParams() if model == "crane" else BargeParams()
    sim = Simulator(params, _forcing(noise), scheme=scheme, dt=0.05)
    rng = np.random.default_rng(seed)
    n = N_PATHS
    z = rng.normal(size=(n, sim.n_states)) * 0.5
    streams = path_streams(np.uint64(seed), 0, n)
    u = np.ascontiguousarray(rng.normal(size=(n, 2)) * 1e4)
    phases = np.ascontiguousarray(sim.phases(np.uint64(seed), 0, n))
    return sim, z, streams, u, phases


def _args(sim, z, k0, n_steps, streams, u, phases, maxabs):
    return (z, 0.25, k0, n_steps, sim.dt, sim._p, sim._w, sim.scheme.code, streams, u,
            sim._jfreq, sim._jamp, phases, maxabs, np.zeros(z.shape[0], dtype=np.int64))


def _run(fn, sim, z, streams, u, phases, track, k0=5, n_steps=N_STEPS, new=True):
    z = z.copy()
    maxabs = (np.abs(z[:, : sim.n_mech]) if track else np.zeros((0, sim.n_mech)))
    args = list(_args(sim, z, k0, n_steps, streams, u, phases, maxabs))
    if new:
        del args[7]  # the new kernels have the scheme built in
    n_bad = fn(*args)
    return z, maxabs, n_bad


@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize("scheme", sorted(SCHEMES))
@pytest.mark.parametrize("noise", NOISES)
def test_split_kernels_match_reference(model, scheme, noise) -> None:
    sim, z, streams, u, phases = _case(model, noise, scheme)
    old = ref.advance_crane_serial if model == "crane" else ref.advance_barge_serial
    m = 1 if model == "crane" else 0
    for parallel in (False, True):
        new = kernel(m, sim.scheme.code, sim._w[6], parallel)
        for track in (True, False):
            for uu in (u, u[:1].copy()):
                z_ref, mx_ref, bad_ref = _run(old, sim, z, streams, uu, phases, track, new=False)
                z_new, mx_new, bad_new = _run(new, sim, z, streams, uu, phases, track)
                assert bad_new == bad_ref
                if noise == "jonswap":
                    # product form of the harmonics: equal up to rounding
                    np.testing.assert_allclose(z_new, z_ref, rtol=1e-9,
                                               atol=1e-9 * np.abs(z_ref).max())
                    np.testing.assert_allclose(mx_new, mx_ref, rtol=1e-9)
                else:
                    assert np.array_equal(z_new, z_ref), (parallel, track)
                    assert np.array_equal(mx_new, mx_ref), (parallel, track)
                assert not np.array_equal(z_new, z), "the kernel did not move the state"


@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize("noise", ["white", "filtered", "jonswap"])
def test_thread_count_and_chunking_do_not_change_bits(model, noise) -> None:
    sim, z, streams, u, phases = _case(model, noise, "heun", seed=11)
    m = 1 if model == "crane" else 0
    par = kernel(m, sim.scheme.code, sim._w[6], True)
    ser = kernel(m, sim.scheme.code, sim._w[6], False)
    whole, mx_whole, _ = _run(ser, sim, z, streams, u, phases, True, k0=0, n_steps=30)
    threads = numba.get_num_threads()
    try:
        for n_threads in sorted({1, threads}):
            numba.set_num_threads(n_threads)
            zp, mxp, _ = _run(par, sim, z, streams, u, phases, True, k0=0, n_steps=30)
            assert np.array_equal(zp, whole) and np.array_equal(mxp, mx_whole)
    finally:
        numba.set_num_threads(threads)
    # the same run cut into calls of 7, 1, 0 and 22 steps
    zc = z.copy()
    mx = np.abs(zc[:, : sim.n_mech])
    k = 0
    for n in (7, 1, 0, 22):
        args = list(_args(sim, zc, k, n, streams, u, phases, mx))
        del args[7]
        ser(*args)
        k += n
    assert np.array_equal(zc, whole) and np.array_equal(mx, mx_whole)


def test_dispatch_picks_serial_below_the_cutoff_with_the_same_bits(monkeypatch) -> None:
    from offshore_gym import integrators

    sim, z, streams, u, phases = _case("barge", "white", "rk4")
    picked = []
    for cut in (0, 10**12):
        monkeypatch.setattr(integrators, "_SERIAL_WORK", cut)
        zz = z.copy()
        advance_barge(*_args(sim, zz, 0, N_STEPS, streams, u, phases, np.zeros((0, 2))))
        picked.append(zz)
    assert np.array_equal(picked[0], picked[1])
    sim, z, streams, u, phases = _case("crane", "white", "rk4")
    zz = z.copy()
    advance_crane(*_args(sim, zz, 0, N_STEPS, streams, u, phases, np.zeros((0, 4))))
    z_ref, _, _ = _run(ref.advance_crane_serial, sim, z, streams, u, phases, False, k0=0,
                       new=False)
    assert np.array_equal(zz, z_ref)


def test_jonswap_product_form_matches_cosines_over_long_times() -> None:
    """|F_product - F_cosines| <= 1e-9 sum_k a_k, for t up to 1e4 s (no growth in time)."""
    forcing = WaveForcing(noise="jonswap", hs=3.0, tp=9.0, n_harmonics=64)
    sim = Simulator(BargeParams(), forcing)
    jfreq, jamp = sim._jfreq, sim._jamp
    n = 37
    phases = np.ascontiguousarray(sim.phases(np.uint64(5), 0, n))
    table = np.zeros(401)
    worst = 0.0
    for k0 in (0, 10**5, 4 * 10**5):  # t up to (k0 + 200) dt ~ 5e4 s
        cs, sn = _jonswap_basis(0.0, k0, sim.dt, 401, jfreq)
        ca, cb = _jonswap_coeffs(phases, jamp, 0, n)
        out = np.empty((401, n))
        _wave_forces(table, 0, 0, 401, 1, cs, sn, ca, cb, out)
        t = (k0 + 0.5 * np.arange(401)) * sim.dt
        exact = (jamp * np.cos(jfreq * t[:, None, None] + phases[None])).sum(axis=2)
        worst = max(worst, np.abs(out - exact).max())
    assert worst <= 1e-9 * jamp.sum()


def test_long_jonswap_calls_run_in_pieces_with_the_same_bits(monkeypatch) -> None:
    from offshore_gym import integrators

    sim, z, streams, u, phases = _case("barge", "jonswap", "rk4", seed=2)
    out = []
    for limit in (10**6, 7):
        monkeypatch.setattr(integrators, "_JONSWAP_CALL", limit)
        zz = z.copy()
        advance_barge(*_args(sim, zz, 3, 40, streams, u, phases, np.zeros((0, 2))))
        out.append(zz)
    assert np.array_equal(out[0], out[1])


@pytest.mark.parametrize("model", MODELS)
def test_jonswap_coefficients_in_place_of_phases_give_the_same_bits(model) -> None:
    from offshore_gym.integrators import CBLOCK, jonswap_coefficients

    sim, z, streams, u, phases = _case(model, "jonswap", "heun", seed=8)
    m = 1 if model == "crane" else 0
    block = CBLOCK if model == "crane" else BLOCK
    fn = kernel(m, sim.scheme.code, sim._w[6], False)
    coef = jonswap_coefficients(phases, sim._jamp, block)
    nh = sim._jamp.shape[0]
    assert coef.shape == (-(-N_PATHS // block), 2, nh, block)
    # the layout: path i = c block + b at [c, :, k, b], a_k cos and sin of its phase, 0 after
    flat = coef.transpose(0, 3, 1, 2).reshape(-1, 2, nh)
    np.testing.assert_allclose(flat[:N_PATHS, 0], sim._jamp * np.cos(phases), rtol=1e-15,
                               atol=1e-15 * sim._jamp.max())
    np.testing.assert_allclose(flat[:N_PATHS, 1], sim._jamp * np.sin(phases), rtol=1e-15,
                               atol=1e-15 * sim._jamp.max())
    assert not flat[N_PATHS:].any()
    a, _, _ = _run(fn, sim, z, streams, u, phases, True)
    b, _, _ = _run(fn, sim, z, streams, u, coef, True)
    assert np.array_equal(a, b)
    with pytest.raises(ValueError, match="phases must be"):
        (advance_crane if model == "crane" else advance_barge)(*_args(
            sim, z.copy(), 0, 4, streams, u, coef[:, :, 1:], np.zeros((0, sim.n_mech))))
    # Simulator.advance keeps the coefficients of unchanged rows and redoes changed ones
    zz = [z.copy(), z.copy()]
    ph = phases.copy()
    bad = np.zeros(N_PATHS, dtype=np.int64)
    for step0 in (0, 4):
        if step0:
            ph[[3, 100]] = np.random.default_rng(0).uniform(0, 6.28, (2, ph.shape[1]))
        sim.advance(zz[0], step0=step0, n_steps=4, streams=streams, u=u, phases=ph, bad=bad)
        args = list(_args(sim, zz[1], step0, 4, streams, u,
                          jonswap_coefficients(ph, sim._jamp, block), np.zeros((0, sim.n_mech))))
        del args[7]
        args[1] = 0.0
        fn(*args)
    assert np.array_equal(zz[0], zz[1])
