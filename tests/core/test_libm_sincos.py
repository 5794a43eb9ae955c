"""The crane's vectorizable sin/cos: the C library's bits (glibc 2.28+ on an FMA CPU)."""

from __future__ import annotations

import numpy as np
import pytest
from numba import njit

from offshore_gym.libm_sincos import SINCOS_LIMIT, sincos_small

TAYLOR = float.fromhex("0x1.020c49ba5e354p-3")  # glibc's 0.126


@njit(cache=True)
def _replica(x, s, c, ok):
    for i in range(x.shape[0]):
        s[i], c[i], ok[i] = sincos_small(x[i])


@njit(cache=True)
def _library(x, s, c):
    for i in range(x.shape[0]):
        s[i] = np.sin(x[i])
        c[i] = np.cos(x[i])


def _arguments() -> np.ndarray:
    rng = np.random.default_rng(20261223)
    n = 1_000_000
    parts = [rng.uniform(-0.86, 0.86, n), rng.normal(0.0, 0.05, n),
             rng.uniform(-0.13, 0.13, n),
             np.exp(rng.uniform(np.log(1e-12), np.log(0.86), n)) * rng.choice([-1, 1], n)]
    # 40 doubles either side of every branch bound and of every table grid point k/128
    # and midpoint (k + 1/2)/128, where |x| rounds to the next grid point
    bounds = [SINCOS_LIMIT, TAYLOR, 2.0**-27, *(np.arange(111) / 128),
              *((np.arange(110) + 0.5) / 128)]
    near = [np.float64(b) + d * np.spacing(np.float64(b)) for b in bounds
            for d in range(-40, 41)]
    special = [0.0, -0.0, 5e-324, -5e-324, 1e-300, 2.0**-1022]
    x = np.concatenate(parts + [np.array(near), -np.array(near), np.array(special)])
    return x


def test_bits_equal_the_libraries_below_the_limit() -> None:
    x = _arguments()
    s, c, ok = np.empty_like(x), np.empty_like(x), np.zeros(x.shape, dtype=np.bool_)
    s_lib, c_lib = np.empty_like(x), np.empty_like(x)
    _replica(x, s, c, ok)
    _library(x, s_lib, c_lib)
    np.testing.assert_array_equal(ok, np.abs(x) < SINCOS_LIMIT)
    assert ok.sum() > 4_000_000
    # bitwise: the int64 views, so that -0.0 and 0.0 count as different
    np.testing.assert_array_equal(s[ok].view(np.int64), s_lib[ok].view(np.int64))
    np.testing.assert_array_equal(c[ok].view(np.int64), c_lib[ok].view(np.int64))


@pytest.mark.parametrize("x", [SINCOS_LIMIT, -SINCOS_LIMIT, 1.0, 3.0, 1e6, np.inf, -np.inf,
                               np.nan])
def test_flags_what_it_does_not_cover(x: float) -> None:
    """|x| >= 0.85546875, inf and NaN are flagged for the library call."""
    assert not sincos_small(x)[2]
