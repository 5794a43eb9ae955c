"""The kernels' bits pinned (issue 16).

Commit 3e1610e introduced the grouped fused JONSWAP sum; its successor changed only where
the kernels read the JONSWAP coefficients from, and the crane's sines and cosines are now
evaluated in vectorizable form with the C library's bits (:mod:`offshore_gym.libm_sincos`):
the digests of the noise-free and the JONSWAP cases are still those 3e1610e computed.
Those of white and filtered noise changed once, when the ziggurat's layer table began to
be computed in exact decimal arithmetic (before, NumPy's float64 exp/log made it depend
on the CPU: AVX-512 machines and others gave different normals).

The SHA-256 digests below are of the final states and running maxima for every model x
scheme x noise (x86-64, numba's LLVM, glibc 2.36's libm): through ``Simulator.run``
(calls of 33 steps; serial and parallel builds; 1 and 2 threads) and through
``Simulator.advance`` one control interval at a time with a few paths' phases redrawn
between calls, as an environment does.  A different libm can change the cosines and so
the digests; the relative tests of ``test_kernels_reference.py`` and
``test_kernels_jonswap.py`` do not depend on it.
"""

from __future__ import annotations

import hashlib

import numba
import numpy as np
import pytest

from offshore_gym import BargeParams, CraneParams, Simulator, WaveForcing, integrators
from offshore_gym.integrators import BLOCK, SCHEMES
from offshore_gym.rng import path_streams

N_PATHS = 2 * BLOCK + 57  # barge: two full blocks and a partial one; crane: 8 + 57 paths
NOISES = ("none", "white", "filtered", "jonswap")
MODELS = ("barge", "crane")


def _forcing(noise: str) -> WaveForcing:
    if noise == "jonswap":
        return WaveForcing(noise="jonswap", hs=2.0, tp=8.0, n_harmonics=19)
    if noise == "none":
        return WaveForcing(noise="none")
    return WaveForcing(sigma=0.05, noise=noise)


def _digest(*arrays: np.ndarray) -> str:
    h = hashlib.sha256()
    for a in arrays:
        h.update(np.ascontiguousarray(a, dtype=np.float64).tobytes())
    return h.hexdigest()[:20]


def digests(model: str, scheme: str, noise: str, serial_work: int | None = None) -> dict:
    """The digests of one case (``serial_work`` overrides the serial/parallel cut-off)."""
    params = CraneParams() if model == "crane" else BargeParams()
    sim = Simulator(params, _forcing(noise), scheme=scheme, dt=0.05)
    rng = np.random.default_rng(16)
    z0 = rng.normal(size=(N_PATHS, sim.n_mech)) * 0.5
    out = {}
    old = integrators._SERIAL_WORK
    threads = numba.get_num_threads()
    try:
        if serial_work is not None:
            integrators._SERIAL_WORK = serial_work
        for n_threads in sorted({1, threads}):
            numba.set_num_threads(n_threads)
            res = sim.run(z0, n_steps=75, record_every=33, seed=16, record=False)
            out[f"run{n_threads}"] = _digest(res.final, res.max_abs)
        # an environment's pattern: one interval per call, some paths' phases redrawn
        z = sim.initial_state(z0)
        streams = path_streams(np.uint64(5), 0, N_PATHS)
        u = np.ascontiguousarray(rng.normal(size=(N_PATHS, 2)) * 1e4)
        phases = (np.ascontiguousarray(sim.phases(np.uint64(5), 0, N_PATHS)) if
                  noise == "jonswap" else sim.phases(np.uint64(5), 0, 1))
        bad = np.zeros(N_PATHS, dtype=np.int64)
        mx = np.abs(z[:, : sim.n_mech])
        for c in range(6):
            if c in (2, 4) and noise == "jonswap":
                rows = rng.choice(N_PATHS, 7, replace=False)
                phases[rows] = 2 * np.pi * rng.random((7, phases.shape[1]))
            sim.advance(z, step0=8 * c, n_steps=8, streams=streams, u=u, phases=phases,
                        bad=bad, max_abs=mx, raise_nonfinite=False)
        out["advance"] = _digest(z, mx)
    finally:
        integrators._SERIAL_WORK = old
        numba.set_num_threads(threads)
    return out


# (model, scheme, noise) -> (run, advance): the same for the serial and the parallel
# builds, on one and two threads
PINNED: dict[tuple[str, str, str], tuple[str, str]] = {
    ('barge', 'euler_maruyama', 'filtered'): ('1e697b70f8603c5f726b', '998d927c7aaaad34ca3d'),
    ('barge', 'euler_maruyama', 'jonswap'): ('72f6b46990611667e7ee', '21232c10d3d149fb59e7'),
    ('barge', 'euler_maruyama', 'none'): ('0832530e81934ad63c59', '543a6ce7f31d21285562'),
    ('barge', 'euler_maruyama', 'white'): ('ba1016721b0c22b8173e', '5b43e88966b297b5ac56'),
    ('barge', 'heun', 'filtered'): ('2d3029c29c15e66e441a', '7e57d2767e16c2c1a1d1'),
    ('barge', 'heun', 'jonswap'): ('d2e3e0f8c3956123e3c1', '42c0bd00321f8265338a'),
    ('barge', 'heun', 'none'): ('2a4a22fc0f75c9af90a6', '2a262a4370fa7033fb94'),
    ('barge', 'heun', 'white'): ('22b7681ae27e5442b56f', 'e7b1f3bee5c8184ac7e2'),
    ('barge', 'rk4', 'filtered'): ('e12dabc76b78d8a20338', 'e7906ef65872981c7566'),
    ('barge', 'rk4', 'jonswap'): ('920715a35b64145658c6', 'c13a3e06721d928209e9'),
    ('barge', 'rk4', 'none'): ('4d82ac943cba6c078dfc', '47345218983129021521'),
    ('barge', 'rk4', 'white'): ('1ef9612d5f65be6480d8', '1d51dcba8397711fc91b'),
    ('crane', 'euler_maruyama', 'filtered'): ('c59ca4e4e7f968c5ee62', '439cae16d83f857703bc'),
    ('crane', 'euler_maruyama', 'jonswap'): ('48f650a2ff42cb6889db', '8e8974e79f002a69c36d'),
    ('crane', 'euler_maruyama', 'none'): ('6335ff7801bd89a2f093', '81429ca70c9407ba6c5d'),
    ('crane', 'euler_maruyama', 'white'): ('b5f0e2406b6ed491432a', 'a2b1fc796fdb0a3e5a8f'),
    ('crane', 'heun', 'filtered'): ('fb5354db27b27a922fa0', '69161dec414503a99608'),
    ('crane', 'heun', 'jonswap'): ('569c3d42e0d694790c86', '6e28ec3065cf4c9b0eb9'),
    ('crane', 'heun', 'none'): ('29819fed85cb4ee9e1f2', '5cd33a499c92839ca05e'),
    ('crane', 'heun', 'white'): ('b86390b5ec6d48311aac', '8319c12972ff2c86d420'),
    ('crane', 'rk4', 'filtered'): ('c72d851549c316b181b9', 'cd044ce9cdeb1af33e6f'),
    ('crane', 'rk4', 'jonswap'): ('c2c29e63c03bbe5fc1d1', '9d24651e9a1ff61281f6'),
    ('crane', 'rk4', 'none'): ('6471990fbe2e1789c9dc', 'cc4880bb84359c908110'),
    ('crane', 'rk4', 'white'): ('4d46c5ca3f28594db0e4', 'd5ab70337e1f12aeea30'),
}


@pytest.mark.parametrize("serial_work", [None, 0])
@pytest.mark.parametrize("case", sorted(PINNED))
def test_kernel_bits_pinned(case, serial_work) -> None:
    """``serial_work=0``: every call runs the parallel build."""
    got = digests(*case, serial_work=serial_work)
    run, advance = PINNED[case]
    assert got == {"run1": run, "run2": run, "advance": advance} or (
        numba.get_num_threads() == 1 and got == {"run1": run, "advance": advance})


def test_every_case_is_pinned() -> None:
    assert set(PINNED) == {(m, s, n) for m in MODELS for s in sorted(SCHEMES) for n in NOISES}
