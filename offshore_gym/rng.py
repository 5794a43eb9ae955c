"""Counter-based random numbers: the same draws for any thread count or chunking.

Every Gaussian the simulator uses is a pure function of (key, path index, step index):
path ``i`` gets the stream key ``mix(key ^ mix(i + 1))`` and draw ``j`` of that stream is
``mix(stream + j * golden)``: the SplitMix64 generator (Steele, Lea & Flood, "Fast
splittable pseudorandom number generators", OOPSLA 2014), whose 64-bit finaliser
``mix`` is applied to a Weyl sequence.  A path's numbers therefore do not depend on which
thread runs it or how the ensemble is cut into blocks, and a run cut into pieces in time
draws exactly what the whole run draws.  Normals come from a 256-layer ziggurat fed by
the same hash; its rare rejection steps draw from a second stream indexed by the draw's
own number, so draw ``j`` is a function of (stream, j) alone.
"""

from __future__ import annotations

import decimal

import numpy as np
from numba import njit, uint64

from . import parallel  # noqa: F401  (sets the OpenMP wait policy before numba's pool starts)

__all__ = [
    "key_from_seed",
    "normal",
    "normal_draw",
    "uniform53",
    "uniforms",
    "path_stream",
    "path_streams",
]

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_S30, _S27, _S31, _S11 = np.uint64(30), np.uint64(27), np.uint64(31), np.uint64(11)
_TWO_PI = 2.0 * np.pi
_INV53 = 1.0 / 9007199254740992.0  # 2^-53

#: Domain separators for the independent streams of one key.
DOMAIN_NOISE = np.uint64(0)
DOMAIN_PHASES = np.uint64(0x5DEECE66D)


@njit(cache=True, inline="always")
def _mix(z):
    z = (z ^ (z >> _S30)) * _M1
    z = (z ^ (z >> _S27)) * _M2
    return z ^ (z >> _S31)


@njit(cache=True, inline="always")
def path_stream(key, path):
    """Stream key of path number ``path`` (an int64 >= 0) under ``key`` (uint64)."""
    return _mix(key ^ _mix(uint64(path) + uint64(1)))


@njit(cache=True, inline="always")
def uniform53(stream, j):
    """Draw ``j`` (int64 >= 0) of a stream as a uniform on the open interval (0, 1)."""
    h = _mix(stream + (uint64(j) + uint64(1)) * _GOLDEN)
    return (float(h >> _S11) + 0.5) * _INV53


# --- Ziggurat normals (Marsaglia & Tsang, J. Stat. Softw. 5(8), 2000; with the layer
# construction and the exact wedge test of Doornik, "An improved ziggurat method to
# generate normal random samples", 2005).  256 layers: r and v are the published values.
_ZIG_R = 3.6541528853610088
_ZIG_V = 0.00492867323399


def _ziggurat_tables() -> tuple[np.ndarray, np.ndarray]:
    """The layer edges x_0 > x_1 = r > ... > x_255 > x_256 = 0 and the ratios x_{i+1} / x_i.

    The recurrence x_i = sqrt(-2 ln(v / x_{i-1} + f(x_{i-1}))), f(t) = exp(-t^2 / 2), is
    evaluated in 60-digit decimal arithmetic and each edge rounded to the nearest double
    once, so the table is the same on every CPU and C library.  (It used to be evaluated
    in float64 with ``np.exp`` / ``np.log``, whose bits depend on the CPU: NumPy's own
    AVX-512 exp and log differ from the C library's in the last bit for some arguments,
    so the normals differed between machines.)"""
    ctx = decimal.Context(prec=60)
    r, v = ctx.create_decimal_from_float(_ZIG_R), ctx.create_decimal_from_float(_ZIG_V)
    half = decimal.Decimal("0.5")

    def f(t: decimal.Decimal) -> decimal.Decimal:
        return ctx.exp(ctx.minus(ctx.multiply(half, ctx.multiply(t, t))))

    c = 256
    exact = [ctx.divide(v, f(r)), r]
    for _ in range(2, c):
        prev = exact[-1]
        inner = ctx.add(ctx.divide(v, prev), f(prev))
        exact.append(ctx.sqrt(ctx.multiply(decimal.Decimal(-2), ctx.ln(inner))))
    x = np.array([float(e) for e in exact] + [0.0])
    return x, x[1:] / x[:-1]


_ZX, _ZRATIO = _ziggurat_tables()
_S8 = np.uint64(8)
_MASK8 = np.uint64(255)
_INV52 = 2.0 / 4503599627370496.0  # 2 * 2^-52: maps 52 bits onto (-1, 1)
_DOMAIN_RETRY = np.uint64(0xD1B54A32D192ED03)


@njit(cache=True, inline="always")
def _signed_unit(h):
    # the top 52 bits of h as a uniform on the open interval (-1, 1)
    return (float(h >> np.uint64(12)) + 0.5) * _INV52 - 1.0


@njit(cache=True)
def _ziggurat_slow(stream, j, i, u):
    # the rare path of the ziggurat: wedges and the tail; extra draws come from a
    # separate stream indexed by (j, attempt), so draw j stays a function of (stream, j)
    retry = _mix(stream ^ _DOMAIN_RETRY ^ _mix(uint64(j)))
    k = uint64(0)
    while True:
        if i == 0:
            # tail beyond r (Marsaglia 1964)
            while True:
                k += uint64(1)
                a = -np.log(uniform53(retry, k)) / _ZIG_R
                k += uint64(1)
                b = -np.log(uniform53(retry, k))
                if 2.0 * b > a * a:
                    return -(_ZIG_R + a) if u < 0.0 else _ZIG_R + a
        xs = u * _ZX[i]
        f0 = np.exp(-0.5 * (_ZX[i] * _ZX[i] - xs * xs))
        f1 = np.exp(-0.5 * (_ZX[i + 1] * _ZX[i + 1] - xs * xs))
        k += uint64(1)
        if f1 + uniform53(retry, k) * (f0 - f1) < 1.0:
            return xs
        k += uint64(1)
        # the same indexing as uniform53(retry, k): every retry draw has its own k
        h = _mix(retry + (k + uint64(1)) * _GOLDEN)
        i = int(h & _MASK8)
        u = _signed_unit(h)
        if abs(u) < _ZRATIO[i]:
            return u * _ZX[i]


@njit(cache=True, inline="always")
def normal_draw(stream, j):
    """Standard normal number ``j`` (int64 >= 0) of a stream (ziggurat, 256 layers)."""
    h = _mix(stream + (uint64(j) + uint64(1)) * _GOLDEN)
    i = int(h & _MASK8)
    u = _signed_unit(h)
    if abs(u) < _ZRATIO[i]:
        return u * _ZX[i]
    return _ziggurat_slow(stream, j, i, u)


@njit(cache=True)
def _normals(key, path0, n_paths, step0, n_steps, out):
    for i in range(n_paths):
        s = path_stream(key, path0 + i)
        for n in range(n_steps):
            out[i, n] = normal_draw(s, step0 + n)


def normal(key: int, paths: np.ndarray | range, steps: range) -> np.ndarray:
    """The Gaussians the simulator draws for ``paths`` x ``steps``, as an array.

    For tests and for schemes driven by explicit increments: row ``i``, column ``n`` is
    the standard normal of path ``paths[i]`` at step ``steps[n]``.
    """
    paths = range(paths) if isinstance(paths, int) else paths
    if not isinstance(paths, range) or paths.step != 1 or steps.step != 1:
        raise ValueError("paths and steps must be ranges with step 1")
    out = np.empty((len(paths), len(steps)))
    _normals(np.uint64(key), paths.start, len(paths), steps.start, len(steps), out)
    return out


def key_from_seed(seed: int | np.random.Generator | np.random.SeedSequence | None) -> np.uint64:
    """One 64-bit key from a seed, a :class:`~numpy.random.SeedSequence` or a Generator.

    ``None`` draws fresh entropy (not reproducible).  A Generator is advanced by one draw.
    """
    if isinstance(seed, np.random.Generator):
        return np.uint64(seed.integers(0, 2**64, dtype=np.uint64))
    if isinstance(seed, np.random.SeedSequence):
        return np.uint64(seed.generate_state(1, np.uint64)[0])
    if seed is None or (isinstance(seed, (int, np.integer)) and not isinstance(seed, bool)):
        if seed is not None and seed < 0:
            raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
        return np.uint64(np.random.SeedSequence(seed).generate_state(1, np.uint64)[0])
    raise TypeError(f"seed must be an int, a SeedSequence, a Generator or None, got {seed!r}")


@njit(cache=True)
def _path_streams(key, path0, n, out):
    for i in range(n):
        out[i] = path_stream(key, path0 + i)


def path_streams(key: int | np.uint64, path0: int, n_paths: int) -> np.ndarray:
    """Stream keys (uint64, (n_paths,)) of paths ``path0 .. path0 + n_paths - 1``."""
    out = np.empty(n_paths, dtype=np.uint64)
    _path_streams(np.uint64(key), path0, n_paths, out)
    return out


@njit(cache=True)
def _uniforms(key, path0, n_paths, n_draws, out):
    for i in range(n_paths):
        s = path_stream(key, path0 + i)
        for j in range(n_draws):
            out[i, j] = uniform53(s, j)


def uniforms(key: int, path0: int, n_paths: int, n_draws: int) -> np.ndarray:
    """(n_paths, n_draws) uniforms on (0, 1): path ``path0 + i`` draws row ``i``.

    Used with a domain-separated key (``key ^ DOMAIN_PHASES``) for the random phases of
    the JONSWAP sea, so that they too depend only on the key and the path index.
    """
    out = np.empty((n_paths, n_draws))
    _uniforms(np.uint64(key), path0, n_paths, n_draws, out)
    return out
