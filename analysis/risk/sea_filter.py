"""The random sea as a linear shaping filter, for the closed-loop LSL.

The closed-loop LSL (:class:`analysis.risk.closed_loop.ClosedLoopLSL`) needs the random
part f_r(t) of the surge force as a Markov (state-space) process so that it can append the
sea's states s to the Gaussian:

.. math::

    \\dot s = F s + G \\xi(t), \\qquad f_r = C^T s, \\qquad
    E[\\xi(t)\\xi(t + \\tau)] = \\delta(\\tau),

with the one-sided force spectrum S(omega) = |C^T (i omega I - F)^{-1} G|^2 / pi (N^2 s /
rad) and the stationary covariance P_s of F P_s + P_s F^T + G G^T = 0.  F is the companion
matrix of the denominator D(s) = s^m + a_{m-1} s^{m-1} + ... + a_0 (controllable canonical
form: s_1' = s_2, ..., s_m' = -sum a_j s_{j+1} + G_m xi).

``"filtered"`` (exact)
    The forcing's own filter (:mod:`offshore_gym.forcing`): m = 2, D = s^2 + 2 lambda
    omega_f s + omega_f^2, G = (0, epsilon), C = (0, K), K = 2 lambda omega_f; P_s =
    diag(epsilon^2 / (4 lambda omega_f^3), epsilon^2 / (4 lambda omega_f)), so the force
    variance is K^2 epsilon^2 / (4 lambda omega_f) = lambda omega_f epsilon^2.
``"jonswap"`` (fitted)
    The sum of n random-phase harmonics F_k cos(omega_k t + theta_k) is, for many
    components, nearly a stationary Gaussian process of variance sum F_k^2 / 2.  It is
    replaced by the rational spectrum of a low-order filter, the usual approximation of
    wave spectra in ship-motion control (Spanos 1983, "ARMA algorithms for ocean wave
    modeling", J. Energy Resour. Technol. 105; Fossen 2011, *Handbook of Marine Craft
    Hydrodynamics and Motion Control*, sec. 8.2.4, the linear wave-response model
    h(s) = K s / (s^2 + 2 lambda omega_0 s + omega_0^2) fitted by nonlinear least squares):

    * order 2: H(s) = K s / (s^2 + 2 l w s + w^2);
    * order 4: H(s) = K s^2 / ((s^2 + 2 l1 w1 s + w1^2)(s^2 + 2 l2 w2 s + w2^2)).

    The target is the continuous force spectrum of the components' band,
    S_F(omega) = |k_FK(omega)|^2 S_eta(omega / 2 pi) / (2 pi) inside [0.5, 3] omega_p and 0
    outside (the band of :meth:`~offshore_gym.forcing.WaveForcing.jonswap_components`,
    k_FK its Froude-Krylov transfer).  K is fixed by the variance -- the filter's force
    variance equals the components' sum F_k^2 / 2 exactly -- and the shape (w, l) minimises
    the squared spectral error on a grid of 600 frequencies over (0.05, 4) omega_p,
    normalised by the peak of S_F (so the fit is weighted to the peak, where the pendulum
    of the suite's tasks sits).  The components' mean drift (``total_mean_force``) is the
    constant part of the force and is not part of the filter.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import solve_continuous_lyapunov
from scipy.optimize import least_squares

from offshore_gym.forcing import WaveForcing, froude_krylov, jonswap_spectrum
from offshore_gym.validators import check_choice, check_int

__all__ = ["SEA_ORDERS", "SeaFilter", "fit_jonswap_filter", "sea_filter"]

#: The orders of the fitted JONSWAP filter.
SEA_ORDERS = (2, 4)
_GRID = (0.05, 4.0, 600)  # fit grid, multiples of the peak frequency, and its size
_BAND = (0.5, 3.0)  # the components' band (offshore_gym.forcing._JONSWAP_BAND)


@dataclass(frozen=True)
class SeaFilter:
    """s' = F s + G xi, f_r = C . s (module docstring).

    Attributes
    ----------
    F : array (m, m)
    G, C : arrays (m,)
    kind : str
        ``"filtered"`` (exact) or ``"jonswap-2"`` / ``"jonswap-4"`` (fitted).
    """

    F: np.ndarray
    G: np.ndarray
    C: np.ndarray
    kind: str

    @property
    def order(self) -> int:
        """m, the number of sea states."""
        return int(self.G.shape[0])

    def stationary_covariance(self) -> np.ndarray:
        """P_s (m, m): F P_s + P_s F^T + G G^T = 0."""
        p = solve_continuous_lyapunov(self.F, -np.outer(self.G, self.G))
        return 0.5 * (p + p.T)

    def force_variance(self) -> float:
        """Stationary variance of f_r = C . s, N^2."""
        return float(self.C @ self.stationary_covariance() @ self.C)

    def spectrum(self, omega: np.ndarray) -> np.ndarray:
        """One-sided PSD of f_r, N^2 s / rad, at angular frequencies ``omega`` (rad/s)."""
        omega = np.atleast_1d(np.asarray(omega, dtype=np.float64))
        res = 1j * omega[:, None, None] * np.eye(self.order) - self.F  # (N, m, m)
        rhs = np.broadcast_to(self.G.astype(np.complex128), (omega.shape[0], self.order))
        h = np.linalg.solve(res, rhs[..., None])[..., 0] @ self.C
        return np.abs(h) ** 2 / math.pi

    def packed(self) -> np.ndarray:
        """(m, m + 2) float64: [F | G | C], the kernel's argument."""
        return np.ascontiguousarray(np.column_stack([self.F, self.G, self.C]),
                                    dtype=np.float64)


def _companion(den: np.ndarray) -> np.ndarray:
    """Companion matrix of the monic polynomial with coefficients ``den`` (highest first)."""
    m = den.shape[0] - 1
    f = np.zeros((m, m))
    f[:-1, 1:] = np.eye(m - 1)
    f[-1, :] = -den[::-1][:m]
    return f


def _shape_filter(x: np.ndarray, order: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(F, G = e_m, C) of unit gain K = 1 from the log-parameters (ln w_i, ln l_i)."""
    den = np.array([1.0])
    for i in range(order // 2):
        w, lam = math.exp(x[2 * i]), math.exp(x[2 * i + 1])
        den = np.convolve(den, [1.0, 2.0 * lam * w, w * w])
    g = np.zeros(order)
    g[-1] = 1.0
    c = np.zeros(order)
    c[order // 2] = 1.0  # numerator s (order 2) or s^2 (order 4)
    return _companion(den), g, c


def _target(forcing: WaveForcing, params: object,
            omega: np.ndarray) -> np.ndarray:
    """S_F(omega), N^2 s / rad, of the components' band (zero outside it)."""
    wp = 2.0 * math.pi / forcing.tp
    _, ki = froude_krylov(params, omega)
    s = jonswap_spectrum(omega / (2.0 * math.pi), forcing.hs, forcing.tp, forcing.gamma)
    inside = (omega >= _BAND[0] * wp) & (omega <= _BAND[1] * wp)
    return np.where(inside, ki**2 * s / (2.0 * math.pi), 0.0)


def fit_jonswap_filter(forcing: WaveForcing, params: object, order: int = 2) -> SeaFilter:
    """The order-2 or order-4 shaping filter of a JONSWAP forcing's surge force (module
    docstring): variance exact, spectral shape by least squares.

    Raises
    ------
    TypeError
        If ``order`` is not an integer.
    ValueError
        If ``forcing.noise`` is not ``"jonswap"`` or ``order`` is not 2 or 4.
    """
    if forcing.noise != "jonswap":
        raise ValueError(f"forcing.noise must be 'jonswap', got {forcing.noise!r}")
    order = check_choice("order", check_int("order", order, None), SEA_ORDERS)
    _, amp, _ = forcing.jonswap_components(params)
    var = 0.5 * float(np.sum(amp**2))
    wp = 2.0 * math.pi / forcing.tp
    omega = wp * np.linspace(*_GRID)
    target = _target(forcing, params, omega)
    top = float(target.max())
    w_peak = float(omega[np.argmax(target)])

    def model(x: np.ndarray) -> tuple[SeaFilter, float]:
        f, g, c = _shape_filter(x, order)
        unit = SeaFilter(f, g, c, "unit")
        k = math.sqrt(var / unit.force_variance())
        return SeaFilter(f, k * g, c, f"jonswap-{order}"), k

    def resid(x: np.ndarray) -> np.ndarray:
        return (model(x)[0].spectrum(omega) - target) / top

    if order == 2:
        x0 = np.array([math.log(w_peak), math.log(0.1)])
    else:  # two sections straddling the peak
        x0 = np.array([math.log(0.95 * w_peak), math.log(0.1), math.log(1.05 * w_peak),
                       math.log(0.1)])
    lo = np.tile([math.log(0.2 * wp), math.log(1e-3)], order // 2)
    hi = np.tile([math.log(5.0 * wp), math.log(2.0)], order // 2)
    sol = least_squares(resid, x0, bounds=(lo, hi), x_scale=1.0)
    return model(sol.x)[0]


def sea_filter(forcing: WaveForcing, params: object, order: int = 2) -> SeaFilter | None:
    """The sea's filter of a forcing: None for ``"none"`` / ``"white"`` (white noise enters
    the mechanics directly), the exact filter for ``"filtered"``, the fitted one of
    ``order`` for ``"jonswap"``."""
    if forcing.noise in ("none", "white"):
        return None
    if forcing.noise == "filtered":
        wf, lam, eps = forcing.filter_omega, forcing.filter_damping, forcing.epsilon
        f = np.array([[0.0, 1.0], [-wf * wf, -2.0 * lam * wf]])
        return SeaFilter(f, np.array([0.0, eps]), np.array([0.0, 2.0 * lam * wf]), "filtered")
    return fit_jonswap_filter(forcing, params, order)
