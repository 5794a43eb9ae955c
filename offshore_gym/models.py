"""The equations of motion of both models: one implementation, as numba kernels.

Everything else (the simulator, the environments, the Monte Carlo, the linearization and
LQR) calls these.  States, in SI units:

* Model A (barge):  z = [X, X']                    (m, m/s)
* Model B (crane):  z = [X, alpha, X', alpha']     (m, rad, m/s, rad/s)

Model B (``../shared/MODEL.md`` section 2, with the sign of the centripetal term corrected):

.. math::

    \\begin{bmatrix} M_0 & l m_l \\cos\\alpha \\\\ l m_l\\cos\\alpha & l^2 m_l \\end{bmatrix}
    \\begin{bmatrix} \\ddot X \\\\ \\ddot\\alpha \\end{bmatrix}
    = \\begin{bmatrix} r_1 \\\\ r_2 \\end{bmatrix},\\quad
    \\begin{aligned}
    r_1 &= l m_l \\dot\\alpha^2 \\sin\\alpha - D|\\dot X|\\dot X - b_x\\dot X
           - c_1 X - c_2 X|X| - c_3 X^3 + f_e + u_T \\\\
    r_2 &= -g l m_l \\sin\\alpha - b_\\alpha \\dot\\alpha + u_L l \\cos\\alpha
    \\end{aligned}

with M0 = m_p + m_l + a_x, D = rho c_D B T / 2, u_T the thruster force on the barge and
u_L the horizontal tagline force on the load (its reaction acts on the barge, so it adds
no net surge force).  det M = l^2 m_l (m_p + a_x + m_l sin^2 alpha) > 0, so the system is
solved in closed form:

.. math::

    \\ddot X = \\frac{l r_1 - \\cos\\alpha\\, r_2}{l\\,\\Delta},\\qquad
    \\ddot\\alpha = \\frac{M_0 r_2 - l m_l \\cos\\alpha\\, r_1}{l^2 m_l \\Delta},\\qquad
    \\Delta = m_p + a_x + m_l\\sin^2\\alpha .

Model A is the same with m_l = 0: (m_p + a_x) X'' = r_1.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .params import BargeParams, CraneParams

__all__ = [
    "BARGE",
    "CRANE",
    "STATE_NAMES",
    "pack_params",
    "n_dof",
    "rhs",
    "jacobian",
    "input_matrix",
    "energy",
    "equilibrium",
]

BARGE, CRANE = 0, 1

#: Names (and units) of the mechanical state of each model.
STATE_NAMES: dict[int, tuple[str, ...]] = {
    BARGE: ("X [m]", "X' [m/s]"),
    CRANE: ("X [m]", "alpha [rad]", "X' [m/s]", "alpha' [rad/s]"),
}

# Layout of the packed parameter vector p (float64) the kernels read.
P_MODEL, P_M, P_ML, P_L, P_G, P_D, P_BX, P_C1, P_C2, P_C3, P_BA = range(11)
N_P = 11


def pack_params(params: BargeParams) -> np.ndarray:
    """The kernel parameter vector of a :class:`BargeParams` or :class:`CraneParams`."""
    if not isinstance(params, BargeParams):
        raise TypeError(f"params must be BargeParams or CraneParams, got {type(params).__name__}")
    p = np.zeros(N_P)
    crane = isinstance(params, CraneParams)
    p[P_MODEL] = CRANE if crane else BARGE
    p[P_M] = params.surge_mass
    p[P_G] = params.gravity
    p[P_D] = params.drag_factor
    p[P_BX] = params.radiation_damping
    p[P_C1], p[P_C2], p[P_C3] = params.c1, params.c2, params.c3
    if crane:
        p[P_ML] = params.load_mass
        p[P_L] = params.rope_length
        p[P_BA] = params.sway_damping
    return p


def n_dof(params: BargeParams) -> int:
    """Degrees of freedom: 1 for the barge, 2 for the crane (the state has twice as many)."""
    return 2 if isinstance(params, CraneParams) else 1


# --- scalar kernels (inlined into the simulator's loops) ------------------------------------
@njit(cache=True, inline="always")
def surge_force(x, v, p):
    """Mooring, drag and radiation force on the barge, N."""
    return (
        -p[P_D] * abs(v) * v
        - p[P_BX] * v
        - p[P_C1] * x
        - p[P_C2] * x * abs(x)
        - p[P_C3] * x * x * x
    )


@njit(cache=True, inline="always")
def barge_accel(x, v, force, p):
    """X'' of Model A under the external surge force ``force`` (waves + thruster), m/s^2."""
    return (surge_force(x, v, p) + force) / p[P_M]


@njit(cache=True, inline="always")
def crane_accel(x, al, v, om, force, tag, p):
    """(X'', alpha'') of Model B; ``force`` = waves + thruster, ``tag`` the tagline force."""
    return crane_accel_sc(x, np.sin(al), np.cos(al), v, om, force, tag, p)


@njit(cache=True, inline="always")
def crane_accel_sc(x, s, c, v, om, force, tag, p):
    """:func:`crane_accel` with s = sin(alpha), c = cos(alpha) given, so that a kernel can
    take the sines and cosines of a block of paths in a loop of their own (the rest then
    packs into SIMD); the same operations in the same order, hence the same bits."""
    ml, l = p[P_ML], p[P_L]
    r1 = l * ml * om * om * s + surge_force(x, v, p) + force
    r2 = -p[P_G] * l * ml * s - p[P_BA] * om + tag * l * c
    delta = p[P_M] + ml * s * s
    xdd = (l * r1 - c * r2) / (l * delta)
    add = ((p[P_M] + ml) * r2 - l * ml * c * r1) / (l * l * ml * delta)
    return xdd, add


@njit(cache=True)
def _rhs_batch(z, force, u, p, out):
    crane = p[P_MODEL] == CRANE
    for i in range(z.shape[0]):
        if crane:
            f = force[i] + u[i, 0]
            xdd, add = crane_accel(z[i, 0], z[i, 1], z[i, 2], z[i, 3], f, u[i, 1], p)
            out[i, 0], out[i, 1], out[i, 2], out[i, 3] = z[i, 2], z[i, 3], xdd, add
        else:
            out[i, 0] = z[i, 1]
            out[i, 1] = barge_accel(z[i, 0], z[i, 1], force[i] + u[i, 0], p)


@njit(cache=True)
def _jac_batch(z, force, u, p, jac, bmat):
    """Analytic d f / d z (jac, (N, n, n)) and d f / d [f_e, u_T, u_L] (bmat, (N, n, 3))."""
    crane = p[P_MODEL] == CRANE
    for i in range(z.shape[0]):
        if not crane:
            x, v = z[i, 0], z[i, 1]
            m = p[P_M]
            jac[i, 0, 0], jac[i, 0, 1] = 0.0, 1.0
            jac[i, 1, 0] = (-p[P_C1] - 2.0 * p[P_C2] * abs(x) - 3.0 * p[P_C3] * x * x) / m
            jac[i, 1, 1] = (-2.0 * p[P_D] * abs(v) - p[P_BX]) / m
            bmat[i, 0, :] = 0.0
            bmat[i, 1, 0] = 1.0 / m
            bmat[i, 1, 1] = 1.0 / m
            bmat[i, 1, 2] = 0.0
            continue
        x, al, v, om = z[i, 0], z[i, 1], z[i, 2], z[i, 3]
        f, tag = force[i] + u[i, 0], u[i, 1]
        ml, l, mp = p[P_ML], p[P_L], p[P_M]
        m0 = mp + ml
        s, c = np.sin(al), np.cos(al)
        r1 = l * ml * om * om * s + surge_force(x, v, p) + f
        r2 = -p[P_G] * l * ml * s - p[P_BA] * om + tag * l * c
        delta = mp + ml * s * s
        d1 = l * delta
        d2 = l * l * ml * delta
        xdd = (l * r1 - c * r2) / d1
        add = (m0 * r2 - l * ml * c * r1) / d2
        # partial derivatives of r1, r2 with respect to (X, alpha, X', alpha')
        r1x = -p[P_C1] - 2.0 * p[P_C2] * abs(x) - 3.0 * p[P_C3] * x * x
        r1a = l * ml * om * om * c
        r1v = -2.0 * p[P_D] * abs(v) - p[P_BX]
        r1o = 2.0 * l * ml * om * s
        r2a = -p[P_G] * l * ml * c - tag * l * s
        r2o = -p[P_BA]
        ddelta = 2.0 * ml * s * c
        jac[i, :2, :] = 0.0
        jac[i, 0, 2] = 1.0
        jac[i, 1, 3] = 1.0
        jac[i, 2, 0] = l * r1x / d1
        jac[i, 2, 1] = (l * r1a + s * r2 - c * r2a) / d1 - xdd * ddelta / delta
        jac[i, 2, 2] = l * r1v / d1
        jac[i, 2, 3] = (l * r1o - c * r2o) / d1
        jac[i, 3, 0] = -l * ml * c * r1x / d2
        jac[i, 3, 1] = (m0 * r2a + l * ml * s * r1 - l * ml * c * r1a) / d2 - add * ddelta / delta
        jac[i, 3, 2] = -l * ml * c * r1v / d2
        jac[i, 3, 3] = (m0 * r2o - l * ml * c * r1o) / d2
        # inputs: surge force (waves or thruster) enters r1; the tagline enters r2 as u_L l cos
        bmat[i, :2, :] = 0.0
        bmat[i, 2, 0] = l / d1
        bmat[i, 3, 0] = -l * ml * c / d2
        bmat[i, 2, 1] = l / d1
        bmat[i, 3, 1] = -l * ml * c / d2
        bmat[i, 2, 2] = -c * l * c / d1
        bmat[i, 3, 2] = m0 * l * c / d2


# --- Python wrappers --------------------------------------------------------------------------
def _as_batch(params: BargeParams, z, force, u):
    n = 2 * n_dof(params)
    z = np.asarray(z, dtype=np.float64)
    single = z.ndim == 1
    zb = np.ascontiguousarray(np.atleast_2d(z))
    if zb.ndim != 2 or zb.shape[1] != n:
        raise ValueError(f"z must have shape ({n},) or (N, {n}), got {z.shape}")
    nb = zb.shape[0]
    fb = np.ascontiguousarray(np.broadcast_to(np.asarray(force, dtype=np.float64), (nb,)))
    ub = np.zeros((nb, 2)) if u is None else np.ascontiguousarray(
        np.broadcast_to(np.asarray(u, dtype=np.float64), (nb, 2))
    )
    return zb, fb, ub, single


def rhs(params: BargeParams, z: np.ndarray, force: float | np.ndarray = 0.0,
        u: np.ndarray | None = None) -> np.ndarray:
    """Time derivative f(z) of the state under an external surge force.

    Parameters
    ----------
    params : BargeParams or CraneParams
    z : array, shape (n,) or (N, n)
        State(s), n = 2 (barge) or 4 (crane).
    force : float or array (N,)
        Wave force f_e on the barge, N.
    u : array, shape (2,) or (N, 2), optional
        Control (u_T thruster force, u_L tagline force), N; u_L is ignored by the barge.
    """
    zb, fb, ub, single = _as_batch(params, z, force, u)
    out = np.empty_like(zb)
    _rhs_batch(zb, fb, ub, pack_params(params), out)
    return out[0] if single else out


def jacobian(params: BargeParams, z: np.ndarray, force: float | np.ndarray = 0.0,
             u: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Analytic Jacobians (A, B) of :func:`rhs`: A = df/dz, B = df/d(f_e, u_T, u_L).

    Returns arrays of shape (n, n) and (n, 3), or (N, n, n) and (N, n, 3) for a batch.
    """
    zb, fb, ub, single = _as_batch(params, z, force, u)
    n = zb.shape[1]
    jac = np.empty((zb.shape[0], n, n))
    bmat = np.empty((zb.shape[0], n, 3))
    _jac_batch(zb, fb, ub, pack_params(params), jac, bmat)
    return (jac[0], bmat[0]) if single else (jac, bmat)


def input_matrix(params: BargeParams, z: np.ndarray) -> np.ndarray:
    """df/d(f_e, u_T, u_L) at z (the B of :func:`jacobian`)."""
    return jacobian(params, z)[1]


def energy(params: BargeParams, z: np.ndarray) -> np.ndarray:
    """Mechanical energy H = T + V_moor(X) - m_l g l cos(alpha), J (conserved without
    damping, forcing and control)."""
    z = np.asarray(z, dtype=np.float64)
    x = z[..., 0]
    v_moor = params.mooring_potential(x)
    if not isinstance(params, CraneParams):
        return 0.5 * params.surge_mass * z[..., 1] ** 2 + v_moor
    al, v, om = z[..., 1], z[..., 2], z[..., 3]
    ml, l = params.load_mass, params.rope_length
    m0 = params.surge_mass + ml
    kin = 0.5 * (m0 * v**2 + 2.0 * l * ml * np.cos(al) * v * om + l**2 * ml * om**2)
    return kin + v_moor - ml * params.gravity * l * np.cos(al)


def equilibrium(params: BargeParams, mean_force: float = 0.0) -> np.ndarray:
    """Static equilibrium under a constant surge force (e.g. the mean wave drift).

    Solves c1 X + c2 X|X| + c3 X^3 = mean_force (monotone for c3 >= 0 and |c2| small);
    the load hangs straight down (alpha = 0).  A zero force gives exactly X = 0 (the
    restoring force vanishes only there; bisection alone would stop at ~1e-60).
    """
    x = 0.0 if mean_force == 0.0 else _bisect_equilibrium(params, mean_force)
    return np.array([x, 0.0, 0.0, 0.0]) if isinstance(params, CraneParams) else np.array([x, 0.0])


def _bisect_equilibrium(params: BargeParams, mean_force: float) -> float:
    lo, hi = -1.0, 1.0
    g = lambda x: -float(params.mooring_force(x)) - mean_force  # noqa: E731
    while g(lo) > 0.0:
        lo *= 2.0
    while g(hi) < 0.0:
        hi *= 2.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if g(mid) < 0.0:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)
