"""sin and cos of the crane's pendulum angle, in a form the compiler can vectorize, with the
bits of the C library's ``sincos``.

The crane kernels need sin(alpha) and cos(alpha) of every path at every stage.  A call to
the math library per path costs ~10 ns on this machine's CPU (about half of a crane
Euler-Maruyama step) and keeps that loop scalar.  SVML's vector sin/cos are 1-ulp
approximations with other bits, so they are not used.  Instead :func:`sincos_small`
evaluates, without calls or branches, exactly the operations of glibc's own ``sincos``
for |x| < 0.85546875 (``sysdeps/ieee754/dbl-64/s_sin.c``, glibc 2.28 and later, as compiled
for CPUs with FMA: the ``__sincos_fma`` variant that glibc's ifunc selects there):

* |x| < 2^-27: sin x = x, cos x = 1;
* |x| < 0.126: sin by the odd Taylor polynomial TAYLOR_SIN (coefficients s1..s5), cos by
  the table;
* otherwise: both from the table of sin and cos at the grid k/128 (glibc's
  ``__sincostab``, as head and tail doubles) and short polynomials in the distance to the
  grid point (sn3, sn5; cs2, cs4, cs6), glibc's ``do_sin`` / ``do_cos`` with dx = 0.

Every product-plus-sum that GCC contracted into a fused multiply-add in that build is an
``llvm.fma`` here (read off the instructions of the ``__sincos_fma`` of glibc 2.36), every
other operation is the same IEEE operation in the same order, and the constants are
glibc's.  The result is then bitwise that of the library, which the tests check against
``np.sin`` and ``np.cos`` over millions of arguments and every branch boundary.  Outside
|x| < 0.85546875 (and for NaN) :func:`sincos_small` flags the argument and the caller calls
the library itself.

Where the C library is not glibc 2.28+ on an FMA CPU, these are still the same values to
within the library's 0.55 ulp, but not the same bits as ``np.sin`` there.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from numba import njit

__all__ = ["SINCOS_LIMIT", "TABLE_PATH", "fma", "sincos_small"]

#: |x| below which :func:`sincos_small` gives the library's bits (glibc's branch bound
#: 0x3feb6000 on the high word).
SINCOS_LIMIT = 0.85546875


#: The table's file (part of the crane kernels' cache key, as the table is compiled in).
TABLE_PATH = Path(__file__).parent / "data" / "sincostab_glibc.json"


def _table() -> np.ndarray:
    doc = json.loads(TABLE_PATH.read_text())
    return np.array([float.fromhex(v) for v in doc["values"]], dtype=np.float64)


_TAB = _table()

# the constants of glibc 2.36, sysdeps/ieee754/dbl-64/s_sin.c and usncs.h (as hex floats)
_BIG = float.fromhex("0x1.8p+45")                    # 52776558133248: rounds |x| to k/128
_TAYLOR = float.fromhex("0x1.020c49ba5e354p-3")      # 0.126
_TINY = float.fromhex("0x1p-27")
_S1 = float.fromhex("-0x1.5555555555555p-3")
_S2 = float.fromhex("0x1.1111111110ecep-7")
_S3 = float.fromhex("-0x1.a01a019db08b8p-13")
_S4 = float.fromhex("0x1.71de27b9a7ed9p-19")
_S5 = float.fromhex("-0x1.addffc2fcdf59p-26")
_SN3 = float.fromhex("-0x1.5555555555515p-3")
_SN5 = float.fromhex("0x1.11110e829872fp-7")
_CS2 = float.fromhex("0x1p-1")
_CS4 = float.fromhex("-0x1.5555555555535p-5")
_CS6 = float.fromhex("0x1.6c16bedd9e239p-10")


def _make_fma():
    """A numba intrinsic ``fma(x, y, z)`` of three float64: x y + z rounded once.

    It emits ``llvm.fma.f64``, IEEE-754 fusedMultiplyAdd, which LLVM must keep fused: a
    ``vfmadd`` where the CPU has FMA, a correctly rounded library call where it has not,
    so the bits are the same on every machine.  (``llvm.fmuladd``, what fast-math
    contraction produces, may be fused or not at the compiler's choice.)  The JONSWAP sum
    of :mod:`offshore_gym.integrators` uses it too.
    """
    from numba import types
    from numba.extending import intrinsic

    f64 = types.float64

    @intrinsic
    def fma(typingctx, x, y, z):
        if not all(a == f64 for a in (x, y, z)):
            return None

        def codegen(context, builder, signature, args):
            return builder.fma(*args)

        return f64(f64, f64, f64), codegen

    return fma


fma = _make_fma()
_fma = fma


@njit(cache=True, inline="always")
def sincos_small(x):
    """(sin x, cos x, ok): the C library's bits where ok (|x| < :data:`SINCOS_LIMIT`);
    where not ok (larger |x|, inf, NaN) the two values are meaningless and the caller must
    call ``np.sin`` / ``np.cos``.  No branches: a loop over it vectorizes."""
    ax = abs(x)
    ok = ax < SINCOS_LIMIT
    a = ax if ok else 0.0  # NaN and large |x| read the table's first row
    u = a + _BIG
    g = u - _BIG  # the grid point k/128 nearest |x|
    k = 4 * np.int64(g * 128.0)
    xr = a - g
    sn, ssn, cs, ccs = _TAB[k], _TAB[k + 1], _TAB[k + 2], _TAB[k + 3]
    # sin, |x| < 0.126: TAYLOR_SIN(x^2, x, 0)
    x2 = x * x
    p = _fma(x2, _S5, _S4)
    p = _fma(x2, p, _S3)
    p = _fma(x2, p, _S2)
    p = _fma(x2, p, _S1)
    p = _fma(x, p, -0.0)
    sin_taylor = x + _fma(x2, p, 0.0)
    # sin, table: do_sin(x, 0) (dx = -0 for x <= 0)
    dxs = 0.0 if x > 0.0 else -0.0
    xx = xr * xr
    s = _fma(xr * xx, _fma(xx, _SN5, _SN3), dxs) + xr
    c = _fma(dxs, xr, xx * _fma(_fma(xx, _CS6, _CS4), xx, _CS2))
    r = _fma(s, cs, _fma(-c, sn, _fma(s, ccs, ssn))) + sn
    sin_table = np.copysign(r, x)
    # cos: do_cos(x, 0) (dx = -0 for x < 0)
    xc = (0.0 if x >= 0.0 else -0.0) + xr
    xxc = xc * xc
    sc = _fma(xc * xxc, _fma(xxc, _SN5, _SN3), xc)
    cc = xxc * _fma(_fma(xxc, _CS6, _CS4), xxc, _CS2)
    cos_table = _fma(-sc, sn, _fma(-cc, cs, _fma(-ssn, sc, ccs))) + cs
    tiny = ax < _TINY
    sin_x = x if tiny else (sin_taylor if ax < _TAYLOR else sin_table)
    cos_x = 1.0 if tiny else cos_table
    return sin_x, cos_x, ok
