"""Time-stepping kernels: N sample paths advanced in one numba call, serial or parallel.

Three schemes, each with its declared orders (``SCHEMES``):

``euler_maruyama``
    z_{n+1} = z_n + f(z_n, t_n) dt + g dW_n.  Strong order 1.0 here, not the general
    0.5: the noise is additive in Model A, and in Model B its coefficient
    g = M^-1(alpha) [epsilon, 0] depends only on alpha, which carries no noise, so the
    Milstein correction g . grad g vanishes.  Weak order 1.0.  It adds energy to a lightly
    damped mode unless omega dt < 2 zeta, which the step-size check enforces.
``heun``
    Stochastic Heun (trapezoidal predictor-corrector): predictor
    z~ = z_n + f(z_n, t_n) dt + g dW_n, then
    z_{n+1} = z_n + [f(z_n, t_n) + f(z~, t_{n+1})] dt/2 + [g(z_n) + g(z~)] dW_n / 2.
    Strong order 1.0, weak order 2.0 for this additive noise.
``rk4``
    Classical Runge-Kutta: order 4 for the deterministic case (the JONSWAP sea is a smooth
    random function, so its paths are ODEs too).  With white noise the noise force is held
    constant over the step as in the other two schemes (RK4 then integrates the
    piecewise-constant Wong-Zakai approximation): strong order 1.0 and weak order 2.0 for
    this additive noise, like Heun, but with a fourth-order drift.  That matters near a
    lightly damped resonance: at dt = T_w/64 Heun's phase error lowers the resonant
    amplitude of the 1 %-damped barge by about 4 % (1 % at T_w/128), RK4's by far less.

All schemes are written with the white noise entering as the constant force
s_n = epsilon dW_n / dt during the step, since f is affine in the external force:
f(z, f_e + s_n) dt = f(z, f_e) dt + g(z) dW_n exactly.  With the shaping filter the noise
drives the filter state w2 instead.

The harmonic part of the force is the same for every path, so each call tabulates it once
at the half steps t_0 + j dt/2 and the path loops read the table.  The Gaussian of path i
at global step n is :func:`offshore_gym.rng.normal_draw` of (stream_i, n), where the
stream key of each path is passed in (normally ``path_stream(key, path index)``, but an
environment may give each path its own seed's key): results do not
depend on the number of threads nor on how the paths or the steps are cut into calls.

How the kernels are built.  One Python source per model (``_make_barge``, ``_make_crane``)
is compiled for each (scheme, noise kind) with the scheme and the noise as closure
constants, so their branches are resolved at compile time, and twice: ``njit(cache=True)``
(serial) and ``njit(parallel=True, cache=True)``.  :func:`advance_barge` and
:func:`advance_crane` pick the serial build below :func:`offshore_gym.parallel.serial_work`
path-steps per call.  Inside, the paths are cut into blocks of :data:`BLOCK`; per block
and step the kernel first fills a buffer with the normals (the same
``normal_draw(stream, k)`` values as before), then runs the scheme over the block in a
loop without branches, which the compiler turns into packed (SIMD) arithmetic.  The
crane's blocks are :data:`CBLOCK` paths, and each of its stages is two loops: the sines
and cosines of alpha (:func:`offshore_gym.libm_sincos.sincos_small`: the math library's
bits without a call, vectorized; the library itself for |alpha| >= 0.855), then the rest
of the rates; its kernels are built with ``error_model="numpy"`` so that
no division-by-zero test keeps the per-path divisions out of SIMD (the divisors are
positive).  Every operation of a path is the same as in the straightforward form (kept in
``tests/core/_reference_kernels.py``; the tests require bitwise-equal arrays), so results
are bitwise identical for every noise except ``"jonswap"``, serial or parallel, on any
number of threads.

The JONSWAP sea.  sum_k a_k cos(omega_k t + phi_ik) is evaluated as
sum_k [a_k cos(phi_ik)] cos(omega_k t) - [a_k sin(phi_ik)] sin(omega_k t): the cosines
and sines of omega_k t are shared by all paths and tabulated once per call at the half
steps (each from its global step index, so a run cut into calls in time gives bitwise
the same forces as one call).  The per-path coefficients a_k cos(phi_ik), a_k sin(phi_ik)
come in the layout the sum reads, per block of paths and harmonic-major
(:func:`jonswap_coefficients`: (blocks, 2, K, block), block = :data:`BLOCK` for the
barge and :data:`CBLOCK` for the crane), which the simulator keeps between calls and
updates for the paths whose phases changed: a call reads each block's planes in place,
without computing or copying them (given phases (N, K) instead, a call computes its
blocks' coefficients from them, the same values).  A path
then costs two fused multiply-adds per harmonic per evaluation instead of a cosine, and
nothing is propagated from step to step, so no error accumulates (a rotating phasor
would drift and need renormalisation).  The sum runs in harmonic order, in groups of
ceil(K / :data:`JGROUPS`) harmonics (at most four groups, the last one may be shorter):
within a group p = fma(a_k, c_k, p), p = fma(-b_k, s_k, p) from p = 0, and the group
sums are added in order.  The fused multiply-add is LLVM's ``llvm.fma`` (IEEE-754
fusedMultiplyAdd, one rounding), never fast-math contraction, so the bits are the same
on every CPU and compiler; and each value is a function of its half step and the path's
coefficients alone, so they do not depend on how the steps are cut into calls and chunks
or the paths into blocks and tiles.  Against the exact sum of the same terms, its error
is no larger than the unfused form's (multiply, multiply, subtract, add per harmonic,
used before issue 16): measured over paths and half steps for 1-128 harmonics, the
maximum is equal up to 5 harmonics and 0.3-0.5 times it from 8 on, the RMS 0.5-0.95
times it (``tests/core/test_kernels_jonswap.py``).  It differs from the cosine form by
rounding only: below 1e-12 of the force amplitude sum_k a_k over 1e4 s (the tests bound
it at 1e-9).  Each chunk of :data:`JCHUNK` steps copies its first row of forces from the
chunk before instead of summing that half step twice.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import get_parallel_chunksize, njit, prange, set_parallel_chunksize, types
from numba.extending import overload

from . import libm_sincos, models, rng
from .libm_sincos import SINCOS_LIMIT, sincos_small
from .libm_sincos import fma as _fma
from .models import barge_accel, crane_accel_sc
from .parallel import serial_work, source_key
from .rng import normal_draw

__all__ = [
    "Scheme",
    "SCHEMES",
    "EM",
    "HEUN",
    "RK4",
    "W_SIZE",
    "BLOCK",
    "CBLOCK",
    "advance_barge",
    "advance_crane",
    "kernel",
    "jonswap_coefficients",
    "jonswap_force",
]

EM, HEUN, RK4 = 0, 1, 2

# Layout of the packed forcing vector w (float64) the kernels read.
W_A, W_OMEGA, W_KR, W_KI, W_MEAN, W_EPS, W_NOISE, W_FW, W_FL, W_FK = range(10)
W_SIZE = 10
NOISE_NONE, NOISE_WHITE, NOISE_FILTERED, NOISE_JONSWAP = 0, 1, 2, 3


@dataclass(frozen=True)
class Scheme:
    """A time-stepping scheme and what it promises.

    ``stability`` holds the coefficients of its stability polynomial R(h lambda) =
    sum_k c_k (h lambda)^k for the linear test equation z' = lambda z.
    """

    name: str
    code: int
    strong_order: float | None
    weak_order: float | None
    ode_order: float
    stochastic: bool
    stability: tuple[float, ...]

    def amplification(self, h_lambda: np.ndarray) -> np.ndarray:
        """|R(h lambda)|: growth factor per step of a mode with eigenvalue lambda."""
        z = np.asarray(h_lambda, dtype=complex)
        return np.abs(np.polyval(self.stability[::-1], z))


SCHEMES: dict[str, Scheme] = {
    "euler_maruyama": Scheme("euler_maruyama", EM, 1.0, 1.0, 1.0, True, (1.0, 1.0)),
    "heun": Scheme("heun", HEUN, 1.0, 2.0, 2.0, True, (1.0, 1.0, 0.5)),
    "rk4": Scheme("rk4", RK4, 1.0, 2.0, 4.0, True, (1.0, 1.0, 0.5, 1.0 / 6.0, 1.0 / 24.0)),
}



#: Paths advanced together in one block (one thread's unit of work): the normals of a
#: block are drawn into a buffer, then the scheme runs over the block without branches.
BLOCK = 256

# The sources every kernel inlines: their hash is a closure constant of the kernels, which
# numba's cache key includes (see offshore_gym.parallel), so an edit of any of them
# triggers a fresh compile instead of loading stale machine code.
_SOURCE_KEY = source_key(rng.__file__, models.__file__, libm_sincos.__file__,
                         libm_sincos.TABLE_PATH, __file__)

# serial below this much work per call (OFFSHORE_GYM_SERIAL_WORK, read at import), counted
# in barge-Heun path-steps: a path-step of each (model, scheme) weighs its measured cost
# relative to the barge's Heun step (one thread, white noise)
_SERIAL_WORK = serial_work()
_STEP_COST = ((0.5, 1.0, 2.0), (1.5, 4.0, 6.0))  # [model][scheme]: barge, crane x EM, Heun, RK4


@njit(cache=True, inline="always")
def _filter_rates(w1, w2, s, w):
    wf = w[W_FW]
    return w2, -wf * wf * w1 - 2.0 * w[W_FL] * wf * w2 + s


@njit(cache=True, inline="always")
def _barge_f(x, v, w1, w2, fw, s, uT, p, w, noise):
    """Rates of (X, X', w1, w2) under wave force fw, noise force/drive s, thrust uT."""
    if noise == NOISE_FILTERED:
        dw1, dw2 = _filter_rates(w1, w2, s, w)
        fr = w[W_FK] * w2
    else:
        dw1, dw2, fr = 0.0, 0.0, s
    return v, barge_accel(x, v, fw + fr + uT, p), dw1, dw2


@njit(cache=True)
def _harmonic_table(t_start, k0, dt, n_steps, w):
    # harmonic force at the half steps t_start + (k0 + j / 2) dt, shared by all paths; the
    # time is formed from the global step index so that a run cut into calls at any step
    # evaluates the force at bitwise the same times as the whole run
    table = np.empty(2 * n_steps + 1)
    for j in range(2 * n_steps + 1):
        tj = t_start + (k0 + 0.5 * j) * dt
        table[j] = (
            w[W_A] * (w[W_KR] * np.cos(w[W_OMEGA] * tj) + w[W_KI] * np.sin(w[W_OMEGA] * tj))
            + w[W_MEAN]
        )
    return table


@njit(cache=True)
def _jonswap_basis(t_start, k0, dt, n_half, jfreq):
    # cos and sin of omega_k t at the half steps j < n_half, from the global step index
    nh = jfreq.shape[0]
    cs = np.empty((n_half, nh))
    sn = np.empty((n_half, nh))
    for j in range(n_half):
        tj = t_start + (k0 + 0.5 * j) * dt
        for k in range(nh):
            cs[j, k] = np.cos(jfreq[k] * tj)
            sn[j, k] = np.sin(jfreq[k] * tj)
    return cs, sn


@njit(cache=True, inline="always")
def _jonswap_coeffs(phases, jamp, lo, nb):
    # a_k cos(phi_ik) and a_k sin(phi_ik) of the paths lo .. lo + nb - 1 from their phases
    # (N, K), harmonic-major (K, nb)
    nh = jamp.shape[0]
    ca = np.empty((nh, nb))
    cb = np.empty((nh, nb))
    for k in range(nh):
        for b in range(nb):
            ph = phases[lo + b, k]
            ca[k, b] = jamp[k] * np.cos(ph)
            cb[k, b] = jamp[k] * np.sin(ph)
    return ca, cb


def _block_coeffs(phases, jamp, blk, lo, nb):
    """(ca, cb) of block ``blk`` (paths lo .. lo + nb - 1): views of the block layout
    (:func:`jonswap_coefficients`) or, from phases (N, K), computed here."""
    raise NotImplementedError("a numba overload only")


@overload(_block_coeffs, inline="always")
def _block_coeffs_impl(phases, jamp, blk, lo, nb):
    if isinstance(phases, types.Array) and phases.ndim == 4:
        def from_layout(phases, jamp, blk, lo, nb):
            return phases[blk, 0], phases[blk, 1]
        return from_layout

    def from_phases(phases, jamp, blk, lo, nb):
        return _jonswap_coeffs(phases, jamp, lo, nb)
    return from_phases


@njit(cache=True)
def _coefficients(phases, jamp, rows, out):
    # the rows' coefficients into the block layout out (n_blocks, 2, K, block)
    nh = jamp.shape[0]
    width = out.shape[3]
    for i in rows:
        c, b = i // width, i % width
        for k in range(nh):
            ph = phases[i, k]
            out[c, 0, k, b] = jamp[k] * np.cos(ph)
            out[c, 1, k, b] = jamp[k] * np.sin(ph)


def _aligned_zeros(shape: tuple[int, ...], align: int = 64) -> np.ndarray:
    # zeros whose first element sits on an ``align``-byte boundary: NumPy's large arrays
    # start 16 bytes past a page, so every 512-bit load of the JONSWAP tiles would straddle
    # two cache lines (measured: barge RK4 JONSWAP 16.1 ns per path-step against 14.2 ns
    # with the aligned per-call copy it replaced, one thread)
    n = int(np.prod(shape))
    buf = np.zeros(n + align // 8)
    first = (-buf.ctypes.data % align) // 8
    return buf[first:first + n].reshape(shape)


def jonswap_coefficients(phases: np.ndarray, jamp: np.ndarray, block: int = BLOCK,
                         out: np.ndarray | None = None,
                         rows: np.ndarray | None = None) -> np.ndarray:
    """The JONSWAP coefficients of phases (N, K) in the layout the kernels read.

    Returns (or updates) ``out`` of shape (ceil(N / block), 2, K, block): ``out[c, 0, k, b]``
    = a_k cos(phi_ik) and ``out[c, 1, k, b]`` = a_k sin(phi_ik) of path i = c block + b,
    zero beyond the last path, allocated on a 64-byte boundary (the kernels' vector loads
    then never straddle cache lines).  ``block`` is the kernel's block of paths: :data:`BLOCK`
    for :func:`advance_barge`, :data:`CBLOCK` for :func:`advance_crane`.  Each block's
    (K, block) planes are what the kernel's JONSWAP sum reads, harmonic-major, so a call
    neither computes nor copies them; the kernels accept them in place of the phases
    (bitwise the same results: the same expression, and the same values go into the same
    sums).  ``rows`` restricts the update of ``out`` to those paths (an environment resets
    a few at a time).
    """
    phases = np.asarray(phases, dtype=np.float64)
    if phases.ndim != 2 or phases.shape[1] != jamp.shape[0]:
        raise ValueError(f"phases must have shape (N, {jamp.shape[0]}), got {phases.shape}")
    if isinstance(block, bool) or not isinstance(block, (int, np.integer)) or block < 1:
        raise ValueError(f"block must be a positive integer, got {block!r}")
    n = phases.shape[0]
    shape = (-(-n // block), 2, jamp.shape[0], block)
    if out is None:
        out = _aligned_zeros(shape)
    elif out.shape != shape or out.dtype != np.float64 or not out.flags.c_contiguous:
        raise ValueError(f"out must be a C-contiguous float64 array of shape {shape}, got "
                         f"{out.dtype} {out.shape}")
    if rows is None:
        rows = np.arange(n)
    _coefficients(phases, jamp, np.asarray(rows, dtype=np.int64), out)
    return out


def _check_layout(phases: np.ndarray, n: int, n_harmonics: int, block: int) -> None:
    # the JONSWAP input of advance_barge / advance_crane: phases (N, K) or the block layout
    if phases.ndim == 2 and phases.shape[0] >= n and phases.shape[1] == n_harmonics:
        return
    if phases.ndim == 4 and phases.shape == (-(-n // block), 2, n_harmonics, block):
        return
    raise ValueError(f"phases must be the JONSWAP phases ({n}, {n_harmonics}) or their "
                     f"coefficients ({-(-n // block)}, 2, {n_harmonics}, {block}) "
                     f"(jonswap_coefficients with block={block}), got shape {phases.shape}")


#: Steps per chunk of tabulated JONSWAP forces (a chunk's table is (2 JCHUNK + 1) x BLOCK).
JCHUNK = 32


#: Doubles per explicit SIMD vector of the JONSWAP sum (512 bits; LLVM splits the vector
#: into two or four where the CPU has narrower registers, with the same results).
SIMD_WIDTH = 8


def _has_avx512() -> bool:
    """True where numba compiles for a CPU with AVX-512 (32 vector registers of 8 doubles),
    False for AVX2 and narrower (16 registers of 4); ``NUMBA_CPU_FEATURES`` is honoured."""
    from llvmlite import binding
    from numba.core import config

    features = config.CPU_FEATURES or binding.get_host_cpu_features().flatten()
    return "+avx512f" in features.split(",")


#: The register tile of the JONSWAP sum: rows (half steps) x vectors of paths, chosen by
#: the CPU's registers (the bits do not depend on it: each value is summed alone).  On
#: AVX-512, 4 x 4 (16 accumulators of 8 doubles) and 8 x 2 are the fastest in the barge
#: RK4 JONSWAP kernel (a Sapphire Rapids Xeon; one thread, 64 harmonics, within the noise
#: of each other); 4 x 2, 2 x 4, 8 x 1 and 256-bit vectors are 5-15 % slower, tiles of 24
#: paths leave a tenth of a block to the plain loop.  On AVX2 (an AMD EPYC, 16 ymm
#: registers) 4 x 4 spills: its JONSWAP cost was x3.5 white noise's in the barge RK4
#: kernel (one thread), 4 x 1 (8 ymm accumulators, the other registers for the
#: coefficients) gives x1.94; in vectors of 4 doubles, 4 x 2 x2.0, 6 x 2 and 5 x 2 x1.95,
#: 4 x 3 x2.5, 2 x 2 x2.8 (one run each, issue 16).
TILE_ROWS, TILE_VECTORS = (4, 4) if _has_avx512() else (4, 1)
TILE_PATHS = SIMD_WIDTH * TILE_VECTORS
#: Groups of the JONSWAP sum (:func:`_wave_forces`): K harmonics are summed in groups of
#: ceil(K / JGROUPS).  A group is summed by fused multiply-adds from zero, and only the
#: group sums meet the running total, which is what keeps the error below the unfused
#: form's (see the module notes).  One chain of fused multiply-adds over all harmonics
#: rounds twice per harmonic at the size of the total: 1.1-1.4 times the unfused form's
#: error, for about 7 % less time per barge RK4 step (each group costs one addition more
#: per row and path; groups of 8 harmonics instead of 16 at K = 64 cost 2 % more).
JGROUPS = 4


def _make_tile(n_rows: int, n_vectors: int):
    """A numba intrinsic computing a register tile of :func:`_wave_forces`.

    ``tile(table, j0, jj, stride, cs, sn, ca, cb, out, b, group)`` writes out[jj + r stride,
    b + i] for r < ``n_rows`` and i < ``n_vectors`` x :data:`SIMD_WIDTH`.  Its accumulators
    (one vector per row and vector of paths) stay in registers for the whole harmonic loop,
    so each coefficient vector of ``ca``/``cb`` is loaded once per tile instead of once per
    half step, and the per-path partial sums never go through memory.  The arithmetic of
    every lane is the plain loop's in :func:`_wave_forces`, in its order: o = 0; per group
    of ``group`` harmonics p = 0, p = fma(a_k, c, p), p = fma(-b_k, s, p) for its k,
    then o = o + p; finally table[j] + o.  The fused multiply-adds are ``llvm.fma`` calls
    (correctly rounded on every CPU), the additions plain IEEE additions without fast-math
    flags, so the bits are the same.
    """
    from llvmlite import ir
    from numba import types
    from numba.core import cgutils
    from numba.extending import intrinsic

    def c_array(a):
        return isinstance(a, types.Array) and a.dtype == types.float64 and a.layout == "C"

    @intrinsic
    def tile(typingctx, table, j0, jj, stride, cs, sn, ca, cb, out, b, group):
        if not all(c_array(a) for a in (table, cs, sn, ca, cb, out)):
            return None
        i64 = types.int64
        sig = types.void(table, i64, i64, i64, cs, sn, ca, cb, out, i64, i64)

        def codegen(context, builder, signature, args):
            arrays = {}
            for name, pos in (("table", 0), ("cs", 4), ("sn", 5), ("ca", 6), ("cb", 7),
                              ("out", 8)):
                ty = signature.args[pos]
                arrays[name] = (ty, context.make_array(ty)(context, builder, args[pos]))
            j0_v, jj_v, stride_v, b_v, group = args[1], args[2], args[3], args[9], args[10]
            vty = ir.VectorType(ir.DoubleType(), SIMD_WIDTH)
            lane0 = ir.Constant(ir.IntType(32), 0)
            splat = ir.Constant(ir.VectorType(ir.IntType(32), SIMD_WIDTH), [0] * SIMD_WIDTH)
            fma = cgutils.get_or_insert_function(builder.module, ir.FunctionType(vty, [vty] * 3),
                                                 f"llvm.fma.v{SIMD_WIDTH}f64")

            def ptr(name, *idx):
                ty, ary = arrays[name]
                return cgutils.get_item_pointer(context, builder, ty, ary, list(idx))

            def vptr(name, *idx):
                return builder.bitcast(ptr(name, *idx), vty.as_pointer())

            def broadcast(x):
                v = builder.insert_element(ir.Constant(vty, ir.Undefined), x, lane0)
                return builder.shuffle_vector(v, ir.Constant(vty, ir.Undefined), splat)

            def const(n):
                return ir.Constant(ir.IntType(64), n)

            rows = [builder.add(jj_v, builder.mul(stride_v, const(r))) for r in range(n_rows)]
            steps = [builder.add(j0_v, r) for r in rows]
            cols = [builder.add(b_v, const(SIMD_WIDTH * v)) for v in range(n_vectors)]
            zero = ir.Constant(vty, [0.0] * SIMD_WIDTH)
            # allocas of the entry block: LLVM promotes them to registers
            acc = [[cgutils.alloca_once_value(builder, zero) for _ in range(n_vectors)]
                   for _ in range(n_rows)]
            part = [[cgutils.alloca_once_value(builder, zero) for _ in range(n_vectors)]
                    for _ in range(n_rows)]
            n_harmonics = cgutils.unpack_tuple(builder, arrays["ca"][1].shape)[0]
            n_groups = builder.sdiv(builder.sub(builder.add(n_harmonics, group), const(1)),
                                    group)
            with cgutils.for_range(builder, n_groups) as groups:
                k0 = builder.mul(groups.index, group)
                k1 = builder.add(k0, group)
                k1 = builder.select(builder.icmp_signed("<", k1, n_harmonics), k1, n_harmonics)
                for r in range(n_rows):
                    for v in range(n_vectors):
                        builder.store(zero, part[r][v])
                with cgutils.for_range_slice(builder, k0, k1, const(1)) as (k, _):
                    av = [builder.load(vptr("ca", k, c), align=8) for c in cols]
                    nbv = [builder.fneg(builder.load(vptr("cb", k, c), align=8)) for c in cols]
                    for r in range(n_rows):
                        c = broadcast(builder.load(ptr("cs", steps[r], k)))
                        s = broadcast(builder.load(ptr("sn", steps[r], k)))
                        for v in range(n_vectors):
                            # part + a_k c, then - b_k s: llvm.fma, fused with one rounding
                            # on every CPU (never split or re-contracted by the optimiser,
                            # unlike llvm.fmuladd)
                            o = builder.call(fma, [av[v], c, builder.load(part[r][v])])
                            builder.store(builder.call(fma, [nbv[v], s, o]), part[r][v])
                for r in range(n_rows):
                    for v in range(n_vectors):
                        total = builder.fadd(builder.load(acc[r][v]), builder.load(part[r][v]))
                        builder.store(total, acc[r][v])
            for r in range(n_rows):
                t = broadcast(builder.load(ptr("table", steps[r])))
                for v in range(n_vectors):
                    value = builder.fadd(t, builder.load(acc[r][v]))
                    builder.store(value, vptr("out", rows[r], cols[v]), align=8)
            return context.get_dummy_value()

        return sig, codegen

    return tile


_tile_rows = _make_tile(TILE_ROWS, TILE_VECTORS)
_tile_row = _make_tile(1, TILE_VECTORS)


@njit(cache=True, inline="always")
def _group_size(n_harmonics):
    """Harmonics per group of the JONSWAP sum: ceil(K / :data:`JGROUPS`), at least 1."""
    return max(1, (n_harmonics + JGROUPS - 1) // JGROUPS)


@njit(cache=True, inline="always")
def jonswap_force(t, cs, sn, j, ca, cb, b):
    """The JONSWAP wave force of path (column) ``b`` at half step ``j``, plus ``t``.

    t + sum_k ca[k, b] cs[j, k] - cb[k, b] sn[j, k], summed as every kernel sums it (the
    register tiles of :func:`_make_tile` lane by lane): in harmonic order, in groups of
    :func:`_group_size` harmonics, within a group p = fma(a_k, c, p), p = fma(-b_k, s, p)
    from p = 0 (:func:`offshore_gym.libm_sincos.fma`), o = o + p from o = 0, then t + o.
    The remainder loop of :func:`_wave_forces` and the rare-event given-noise integrators
    (``analysis/rare/kernels.py``) call it, so their forces are bitwise the kernels'.
    """
    nh = ca.shape[0]
    group = _group_size(nh)
    o = 0.0
    for k0 in range(0, nh, group):
        p = 0.0
        for k in range(k0, min(k0 + group, nh)):
            p = _fma(-cb[k, b], sn[j, k], _fma(ca[k, b], cs[j, k], p))
        o += p
    return t + o


@njit(cache=True, inline="always")
def _wave_forces(table, j0, first, n_half, stride, cs, sn, ca, cb, out):
    """JONSWAP wave forces out[jj, b] at the half steps j0 + jj (first <= jj < n_half,
    every ``stride``-th) of the paths b of a block: table[j] + sum_k ca[k] cos - cb[k] sin.

    Each value is a function of (j, the path's coefficients) alone, summed in harmonic
    order in groups of :func:`_group_size` harmonics, one fused multiply-add per product
    (:func:`offshore_gym.libm_sincos.fma`): within a group p = fma(a_k, c, p),
    p = fma(-b_k, s, p) from p = 0, then o = o + p from o = 0, and table[j] + o.  So the
    bits are the same whatever the chunking of the steps or the blocking of the paths.
    The paths in whole tiles of :data:`TILE_PATHS` go through the register tiles of
    :func:`_make_tile` (:data:`TILE_ROWS` half steps at a time, then one at a time); the
    last ``nb % TILE_PATHS`` paths through :func:`jonswap_force`, the same arithmetic.
    Measured on the AVX-512 Xeon (one thread, 64 harmonics, 256 paths): 3.9 ns per
    path-evaluation, against 5.0 ns for the unfused form of the same tiles (issue 16).
    """
    nb = out.shape[1]
    nh = ca.shape[0]
    group = _group_size(nh)
    n_rows = (n_half - first + stride - 1) // stride
    n_tiled = nb - nb % TILE_PATHS
    n_full = n_rows - n_rows % TILE_ROWS
    for b in range(0, n_tiled, TILE_PATHS):  # a tile's coefficients stay in L1 meanwhile
        for r in range(0, n_full, TILE_ROWS):
            _tile_rows(table, j0, first + r * stride, stride, cs, sn, ca, cb, out, b, group)
    r = n_full
    while r < n_rows:
        for b in range(0, n_tiled, TILE_PATHS):
            _tile_row(table, j0, first + r * stride, stride, cs, sn, ca, cb, out, b, group)
        r += 1
    if n_tiled == nb:
        return
    for jj in range(first, n_half, stride):
        j = j0 + jj
        for b in range(n_tiled, nb):
            out[jj, b] = jonswap_force(table[j], cs, sn, j, ca, cb, b)


@njit(cache=True, inline="always")
def _wave_chunk(table, n, n_steps, stride, cs, sn, ca, cb, fw):
    """The rows of ``fw`` (2 JCHUNK + 1, paths) for the chunk of steps from step n of a
    call: the forces at its half steps 2n + jj (every ``stride``-th).  Row 0, the last
    half step of the chunk before, is copied from that chunk's last row (the same value:
    it depends on j alone), so each half step is summed once; only the call's first chunk
    computes it."""
    n_half = 2 * min(JCHUNK, n_steps - n) + 1
    first = 0
    if n > 0:
        fw[0, :] = fw[2 * JCHUNK, :]
        first = stride
    _wave_forces(table, 2 * n, first, n_half, stride, cs, sn, ca, cb, fw)


@njit(cache=True, inline="always")
def _p_tuple(p):
    # the parameter vector as a tuple: scalars the compiler keeps in registers
    return (p[0], p[1], p[2], p[3], p[4], p[5], p[6], p[7], p[8], p[9], p[10])


@njit(cache=True, inline="always")
def _w_tuple(w):
    return (w[0], w[1], w[2], w[3], w[4], w[5], w[6], w[7], w[8], w[9])


def _make_barge(scheme: int, kind: int, parallel: bool):
    """The barge kernel for one scheme and noise kind (closure constants)."""
    SCHEME, KIND, PARALLEL, KEY = scheme, kind, parallel, _SOURCE_KEY

    def advance(z, t_start, k0, n_steps, dt, p, w, streams, u, jfreq, jamp, phases, maxabs,
                bad):
        _cache_tag = (KEY, PARALLEL)  # noqa: F841  (closure cells: part of numba's cache key)
        filt = KIND == NOISE_FILTERED
        jons = KIND == NOISE_JONSWAP
        pt, wt = _p_tuple(p), _w_tuple(w)
        eps = w[W_EPS]
        stoch = eps > 0.0
        scale = eps / np.sqrt(dt)
        track = maxabs.shape[0] > 0
        u_stride = np.int64(0) if u.shape[0] == 1 else np.int64(1)
        table = _harmonic_table(t_start, k0, dt, n_steps, w)
        cs, sn = _jonswap_basis(t_start, k0, dt, 2 * n_steps + 1 if jons else 0, jfreq)
        h, hh = dt, 0.5 * dt
        n_paths = z.shape[0]
        n_blocks = (n_paths + BLOCK - 1) // BLOCK
        n_bad = 0
        for blk in prange(n_blocks):
            lo = blk * BLOCK
            nb = min(BLOCK, n_paths - lo)
            xa, va = np.empty(nb), np.empty(nb)
            w1a, w2a = np.zeros(nb), np.zeros(nb)
            mxa, mva = np.zeros(nb), np.zeros(nb)
            ua, sa = np.empty(nb), np.zeros(nb)
            fw = np.empty((2 * JCHUNK + 1 if jons else 0, nb))
            for b in range(nb):
                i = lo + b
                xa[b], va[b] = z[i, 0], z[i, 1]
                if filt:
                    w1a[b], w2a[b] = z[i, 2], z[i, 3]
                if track:
                    mxa[b], mva[b] = maxabs[i, 0], maxabs[i, 1]
                ua[b] = u[np.int64(i) * u_stride, 0]
            ca, cb = _block_coeffs(phases, jamp, blk, lo, nb if jons else 0)
            for n in range(n_steps):
                if stoch:
                    for b in range(nb):
                        sa[b] = scale * normal_draw(streams[lo + b], k0 + n)
                jj = 2 * (n % JCHUNK)  # this step's half steps in the chunk of forces
                if jons and jj == 0:
                    _wave_chunk(table, n, n_steps, 1 if SCHEME == RK4 else 2, cs, sn, ca, cb,
                                fw)
                for b in range(nb):
                    x, v, w1, w2 = xa[b], va[b], w1a[b], w2a[b]
                    s, uT = sa[b], ua[b]
                    if jons:
                        f0, f1, f2 = fw[jj, b], fw[jj + 1, b], fw[jj + 2, b]
                    else:
                        f0, f1, f2 = table[2 * n], table[2 * n + 1], table[2 * n + 2]
                    k1x, k1v, k1a, k1b = _barge_f(x, v, w1, w2, f0, s, uT, pt, wt, KIND)
                    if SCHEME == EM:
                        x, v, w1, w2 = x + h * k1x, v + h * k1v, w1 + h * k1a, w2 + h * k1b
                    elif SCHEME == HEUN:
                        k2x, k2v, k2a, k2b = _barge_f(x + h * k1x, v + h * k1v, w1 + h * k1a,
                                                      w2 + h * k1b, f2, s, uT, pt, wt, KIND)
                        x += hh * (k1x + k2x)
                        v += hh * (k1v + k2v)
                        w1 += hh * (k1a + k2a)
                        w2 += hh * (k1b + k2b)
                    else:
                        k2x, k2v, k2a, k2b = _barge_f(x + hh * k1x, v + hh * k1v, w1 + hh * k1a,
                                                      w2 + hh * k1b, f1, s, uT, pt, wt, KIND)
                        k3x, k3v, k3a, k3b = _barge_f(x + hh * k2x, v + hh * k2v, w1 + hh * k2a,
                                                      w2 + hh * k2b, f1, s, uT, pt, wt, KIND)
                        k4x, k4v, k4a, k4b = _barge_f(x + h * k3x, v + h * k3v, w1 + h * k3a,
                                                      w2 + h * k3b, f2, s, uT, pt, wt, KIND)
                        x += h / 6.0 * (k1x + 2.0 * (k2x + k3x) + k4x)
                        v += h / 6.0 * (k1v + 2.0 * (k2v + k3v) + k4v)
                        w1 += h / 6.0 * (k1a + 2.0 * (k2a + k3a) + k4a)
                        w2 += h / 6.0 * (k1b + 2.0 * (k2b + k3b) + k4b)
                    xa[b], va[b] = x, v
                    if filt:
                        w1a[b], w2a[b] = w1, w2
                    mxa[b] = max(mxa[b], abs(x))
                    mva[b] = max(mva[b], abs(v))
            for b in range(nb):
                i = lo + b
                x, v = xa[b], va[b]
                z[i, 0], z[i, 1] = x, v
                if filt:
                    z[i, 2], z[i, 3] = w1a[b], w2a[b]
                if track:
                    maxabs[i, 0], maxabs[i, 1] = mxa[b], mva[b]
                bad[i] = 0 if (np.isfinite(x) and np.isfinite(v)) else 1
                n_bad += bad[i]
        return n_bad

    advance.__qualname__ = advance.__name__ = "advance_barge_kernel"
    return njit(cache=True, parallel=parallel)(advance)


#: Paths per block of the crane kernel: its ~30 rows of stage inputs and rates of CBLOCK
#: paths (15 kB) stay in the L1 cache.
CBLOCK = 64


@njit(cache=True, inline="always")
def _crane_stage(nb, y, sc, ue, frow, fconst, pt, wt, kind, jons, k):
    """Rates k[0..5] of the block's paths at the stage state y[0..5] = (x, alpha, x',
    alpha', w1, w2) under the wave force frow[b] (JONSWAP) or fconst, controls and noise
    ue[0..2] = (u_T, u_L, noise force): first sin/cos(alpha) of every path (one call to the
    math library's sincos), then the rest in a loop without calls, which packs into SIMD.
    Every group of rows is one 2D array of BLOCK columns (a constant), so the compiler
    sees rows at constant distances and checks few pointers for overlap."""
    n_lib = 0
    for b in range(nb):
        sc[0, b], sc[1, b], ok = sincos_small(y[1, b])
        n_lib += 0 if ok else 1
    if n_lib > 0:  # |alpha| >= 0.855 rad (or not finite): the library itself
        for b in range(nb):
            if not abs(y[1, b]) < SINCOS_LIMIT:
                sc[0, b] = np.sin(y[1, b])
                sc[1, b] = np.cos(y[1, b])
    for b in range(nb):
        fw = frow[b] if jons else fconst
        s = ue[2, b]
        if kind == NOISE_FILTERED:
            k[4, b], k[5, b] = _filter_rates(y[4, b], y[5, b], s, wt)
            fr = wt[W_FK] * y[5, b]
        else:
            fr = s
        xdd, add = crane_accel_sc(y[0, b], sc[0, b], sc[1, b], y[2, b], y[3, b],
                                   fw + fr + ue[0, b], ue[1, b], pt)
        k[0, b], k[1, b], k[2, b], k[3, b] = y[2, b], y[3, b], xdd, add


@njit(cache=True, inline="always")
def _crane_input(nb, z, c, k, nr, y):
    # stage input y = z + c k over the first nr rows (4, or 6 with the filter)
    for j in range(nr):
        for b in range(nb):
            y[j, b] = z[j, b] + c * k[j, b]


def _make_crane(scheme: int, kind: int, parallel: bool):
    """The crane kernel for one scheme and noise kind (closure constants).

    Per block and step every stage runs in two loops over the block's paths (see
    :func:`_crane_stage`): the sines and cosines, then the branch-free rest.
    """
    SCHEME, KIND, PARALLEL, KEY = scheme, kind, parallel, _SOURCE_KEY

    def advance(z, t_start, k0, n_steps, dt, p, w, streams, u, jfreq, jamp, phases, maxabs,
                bad):
        _cache_tag = (KEY, PARALLEL)  # noqa: F841  (closure cells: part of numba's cache key)
        filt = KIND == NOISE_FILTERED
        jons = KIND == NOISE_JONSWAP
        nr = 6 if filt else 4
        pt, wt = _p_tuple(p), _w_tuple(w)
        eps = w[W_EPS]
        stoch = eps > 0.0
        scale = eps / np.sqrt(dt)
        track = maxabs.shape[0] > 0
        u_stride = np.int64(0) if u.shape[0] == 1 else np.int64(1)
        table = _harmonic_table(t_start, k0, dt, n_steps, w)
        cs, sn = _jonswap_basis(t_start, k0, dt, 2 * n_steps + 1 if jons else 0, jfreq)
        h, hh, c6 = dt, 0.5 * dt, dt / 6.0
        n_paths = z.shape[0]
        n_blocks = (n_paths + CBLOCK - 1) // CBLOCK
        n_bad = 0
        for blk in prange(n_blocks):
            lo = blk * CBLOCK
            nb = min(CBLOCK, n_paths - lo)
            # rows: the state (x, alpha, x', alpha', w1, w2); the running maxima; u_T, u_L
            # and the noise force; sin and cos; a stage input; the rates of the stages
            st, mx = np.zeros((6, CBLOCK)), np.zeros((4, CBLOCK))
            ue, sc, y = np.zeros((3, CBLOCK)), np.empty((2, CBLOCK)), np.zeros((6, CBLOCK))
            r, q = np.zeros((6, CBLOCK)), np.zeros((6, CBLOCK))
            t3 = np.zeros((6, CBLOCK if SCHEME == RK4 else 0))
            fw = np.empty((2 * JCHUNK + 1 if jons else 0, nb))
            for b in range(nb):
                i = lo + b
                for j in range(4):
                    st[j, b] = z[i, j]
                    if track:
                        mx[j, b] = maxabs[i, j]
                if filt:
                    st[4, b], st[5, b] = z[i, 4], z[i, 5]
                iu = np.int64(i) * u_stride
                ue[0, b], ue[1, b] = u[iu, 0], u[iu, 1]
            cfa, cfb = _block_coeffs(phases, jamp, blk, lo, nb if jons else 0)
            noise = ue[2]
            for n in range(n_steps):
                if stoch:
                    for b in range(nb):
                        noise[b] = scale * normal_draw(streams[lo + b], k0 + n)
                jj = 2 * (n % JCHUNK)  # this step's half steps in the chunk of forces
                if jons and jj == 0:
                    _wave_chunk(table, n, n_steps, 1 if SCHEME == RK4 else 2, cs, sn, cfa, cfb,
                                fw)
                g0, g1, g2 = table[2 * n], table[2 * n + 1], table[2 * n + 2]
                fj = jj if jons else 0
                f0 = fw[fj] if jons else noise
                f1 = fw[fj + 1] if jons else noise
                f2 = fw[fj + 2] if jons else noise
                _crane_stage(nb, st, sc, ue, f0, g0, pt, wt, KIND, jons, r)
                if SCHEME == EM:
                    for j in range(nr):
                        for b in range(nb):
                            st[j, b] = st[j, b] + h * r[j, b]
                elif SCHEME == HEUN:
                    _crane_input(nb, st, h, r, nr, y)
                    _crane_stage(nb, y, sc, ue, f2, g2, pt, wt, KIND, jons, q)
                    for j in range(nr):
                        for b in range(nb):
                            st[j, b] += hh * (r[j, b] + q[j, b])
                else:
                    _crane_input(nb, st, hh, r, nr, y)
                    _crane_stage(nb, y, sc, ue, f1, g1, pt, wt, KIND, jons, q)
                    _crane_input(nb, st, hh, q, nr, y)
                    _crane_stage(nb, y, sc, ue, f1, g1, pt, wt, KIND, jons, t3)
                    _crane_input(nb, st, h, t3, nr, y)
                    for j in range(nr):  # k2 + k3 into the k2 rows, k4 into the k3 rows
                        for b in range(nb):
                            q[j, b] = q[j, b] + t3[j, b]
                    _crane_stage(nb, y, sc, ue, f2, g2, pt, wt, KIND, jons, t3)
                    for j in range(nr):
                        for b in range(nb):
                            st[j, b] += c6 * (r[j, b] + 2.0 * q[j, b] + t3[j, b])
                for j in range(4):
                    for b in range(nb):
                        mx[j, b] = max(mx[j, b], abs(st[j, b]))
            for b in range(nb):
                i = lo + b
                finite = True
                for j in range(4):
                    z[i, j] = st[j, b]
                    finite = finite and np.isfinite(st[j, b])
                    if track:
                        maxabs[i, j] = mx[j, b]
                if filt:
                    z[i, 4], z[i, 5] = st[4, b], st[5, b]
                bad[i] = 0 if finite else 1
                n_bad += bad[i]
        return n_bad

    advance.__qualname__ = advance.__name__ = "advance_crane_kernel"
    # error_model="numpy": a float division by zero gives inf/nan instead of raising, so no
    # zero test sits in the path loops (it kept the crane's divisions by l Delta, which
    # vary per path, out of SIMD).  Delta = m_p + a_x + m_l sin^2 alpha > 0 and l > 0 are
    # validated, so no result changes: IEEE division is the same either way.
    return njit(cache=True, parallel=parallel, error_model="numpy")(advance)


_KINDS = {NOISE_NONE: NOISE_WHITE, NOISE_WHITE: NOISE_WHITE, NOISE_FILTERED: NOISE_FILTERED,
          NOISE_JONSWAP: NOISE_JONSWAP}
_MAKERS = (_make_barge, _make_crane)
_BUILT: dict[tuple[int, int, int, bool], object] = {}


def kernel(model: int, scheme: int, noise: int, parallel: bool):
    """The compiled kernel of ``model`` (0 barge, 1 crane) for a scheme code and noise code.

    ``parallel`` selects the ``njit(parallel=True)`` build of the same source.  Built (and
    compiled or loaded from numba's cache) on first use.  Arguments of the kernel: those of
    :func:`advance_barge` without ``scheme``.
    """
    key = (int(model), int(scheme), _KINDS[int(noise)], bool(parallel))
    fn = _BUILT.get(key)
    if fn is None:
        fn = _BUILT[key] = _MAKERS[key[0]](key[1], key[2], key[3])
    return fn


#: Longest JONSWAP call in steps: longer ones run in pieces (bitwise the same results), which
#: bounds the per-call table of cos/sin(omega_k t) at 2 x 1025 x harmonics doubles.
_JONSWAP_CALL = 512


def _in_pieces(fn, par, z, t_start, k0, n_steps, dt, p, w, streams, u, jfreq, jamp, phases,
               maxabs, bad):
    call = _parallel_call if par else _serial_call
    n_bad, done = 0, 0
    while done < n_steps:
        m = min(_JONSWAP_CALL, n_steps - done)
        n_bad = call(fn, z, t_start, k0 + done, m, dt, p, w, streams, u, jfreq, jamp, phases,
                     maxabs, bad)
        done += m
    return n_bad


def _serial_call(fn, *args):
    return fn(*args)


def _parallel_call(fn, z, t_start, k0, n_steps, dt, p, w, streams, u, jfreq, jamp, phases,
                   maxabs, bad):
    # blocks handed out one at a time (numba's public chunk-size setting, per calling
    # thread): a worker the OS deschedules on a loaded machine then holds up one block, not
    # a static share of the call.  Which thread runs a block does not change any result.
    old = get_parallel_chunksize()
    set_parallel_chunksize(1)
    try:
        return fn(z, t_start, k0, n_steps, dt, p, w, streams, u, jfreq, jamp, phases, maxabs,
                  bad)
    finally:
        set_parallel_chunksize(old)


def advance_barge(z, t_start, k0, n_steps, dt, p, w, scheme, streams, u, jfreq, jamp,
                  phases, maxabs, bad):
    """Advance every barge path of ``z`` (N, 2 or 4) in place by ``n_steps`` steps.

    Step n of this call is global step k0 + n at time t_start + (k0 + n) dt; path i draws
    its Gaussians from the counter-based stream ``streams[i]`` (uint64, see
    :func:`offshore_gym.rng.path_streams`).  ``u`` holds
    the thrust per path in column 0, or one row for all.  ``maxabs`` (N, 2), if it has
    rows, receives the running maximum of |X| and |X'|.  ``bad[i]`` is set to 1 when path
    i is not finite at the end of the call, else 0; the call returns the number of such
    paths.  Runs the serial build of the kernel below
    :func:`offshore_gym.parallel.serial_work` path-steps (N x n_steps), the parallel one
    above; both give bitwise the same results.
    """
    par = z.shape[0] * n_steps * _STEP_COST[0][scheme] >= _SERIAL_WORK and z.shape[0] > BLOCK
    noise = int(w[W_NOISE])
    fn = _BUILT.get((0, scheme, _KINDS[noise], par))
    if fn is None:
        fn = kernel(0, scheme, noise, par)
    if noise == NOISE_JONSWAP:
        _check_layout(phases, z.shape[0], jamp.shape[0], BLOCK)
    if noise == NOISE_JONSWAP and n_steps > _JONSWAP_CALL:
        return _in_pieces(fn, par, z, t_start, k0, n_steps, dt, p, w, streams, u, jfreq, jamp,
                          phases, maxabs, bad)
    if par:
        return _parallel_call(fn, z, t_start, k0, n_steps, dt, p, w, streams, u, jfreq, jamp,
                              phases, maxabs, bad)
    return fn(z, t_start, k0, n_steps, dt, p, w, streams, u, jfreq, jamp, phases, maxabs, bad)


def advance_crane(z, t_start, k0, n_steps, dt, p, w, scheme, streams, u, jfreq, jamp,
                  phases, maxabs, bad):
    """As :func:`advance_barge` for the crane: z (N, 4 or 6), u (N or 1, 2) = (u_T, u_L),
    maxabs (N, 4) of |X|, |alpha|, |X'|, |alpha'|."""
    par = z.shape[0] * n_steps * _STEP_COST[1][scheme] >= _SERIAL_WORK and z.shape[0] > BLOCK
    noise = int(w[W_NOISE])
    fn = _BUILT.get((1, scheme, _KINDS[noise], par))
    if fn is None:
        fn = kernel(1, scheme, noise, par)
    if noise == NOISE_JONSWAP:
        _check_layout(phases, z.shape[0], jamp.shape[0], CBLOCK)
    if noise == NOISE_JONSWAP and n_steps > _JONSWAP_CALL:
        return _in_pieces(fn, par, z, t_start, k0, n_steps, dt, p, w, streams, u, jfreq, jamp,
                          phases, maxabs, bad)
    if par:
        return _parallel_call(fn, z, t_start, k0, n_steps, dt, p, w, streams, u, jfreq, jamp,
                              phases, maxabs, bad)
    return fn(z, t_start, k0, n_steps, dt, p, w, streams, u, jfreq, jamp, phases, maxabs, bad)
