"""The online risk of the LSL: tail masses of one Gaussian propagated from a known state
(one compiled kernel, :func:`analysis.lsl._kernels.propagate_single`), or of the Gaussian
mixture of :func:`analysis.lsl.propagate.propagate` (``method="mixture"``)."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping

import numpy as np

from analysis.lsl._kernels import propagate_single
from analysis.lsl.mixture import GaussianMixture
from analysis.lsl.moments import cubature_rule
from analysis.lsl.propagate import (
    EXPECTATIONS,
    LSLOptions,
    check_model,
    control_vector,
    n_rk4_steps,
    propagate,
)
from offshore_gym.forcing import WaveForcing
from offshore_gym.models import pack_params
from offshore_gym.params import BargeParams
from offshore_gym.spec import spec_of
from offshore_gym.validators import check_choice, check_real, check_vector, is_real

__all__ = ["METHODS", "lsl_risk"]

METHODS = ("gaussian", "mixture")


def lsl_risk(params: BargeParams, forcing: WaveForcing, z0: np.ndarray, t0: float, horizon: float,
             thresholds: Mapping[int, float | tuple[float, float]], *,
             cov0: np.ndarray | None = None, eps: float | None = None, u: np.ndarray | None = None,
             dt: float | None = None, expectation: str = "auto", reduce: str = "max",
             method: str = "gaussian", options: LSLOptions | None = None) -> np.ndarray:
    """Probability mass beyond thresholds of a single Gaussian (or a Gaussian mixture)
    propagated from a state.

    A Gaussian N(z0, cov0) (default cov0 = 0: the state is known, the spread comes from the
    noise) is propagated by the moment equations of
    :func:`~analysis.lsl.propagate.propagate` (one component, no splitting; one compiled
    kernel, :func:`analysis.lsl._kernels.propagate_single`) over [t0, t0 + horizon], and at
    every step the mass P(|z_d - c_d| > x_d) is evaluated exactly from the Gaussian's
    marginal.

    Parameters
    ----------
    params, forcing, eps, u, dt
        As :func:`~analysis.lsl.propagate.propagate` (dt default T_w / 64).
    z0 : array (n,)
        Start state.
    t0, horizon : float
        Start time (sets the wave phase) and duration, s.
    thresholds : mapping {coordinate: x_c} or {coordinate: (x_c, center)}
        E.g. ``{1: 0.1}`` for |alpha| > 0.1 rad, ``{0: (3.0, x_eq)}`` for |X - x_eq| > 3 m.
    cov0 : array (n, n) or (n,), optional
        Initial covariance (a vector is taken as standard deviations).
    expectation : {"auto", "closed_form", "unscented", "gauss_hermite"}
        "auto": closed form for the barge, the 9-point unscented rule for the crane (the
        fast choice; :func:`~analysis.lsl.propagate.propagate` defaults to Gauss-Hermite order 3).
    reduce : {"max", "final", "path"}
        Return the largest mass over the horizon (m,), the mass at the end (m,), or the
        whole path (n_steps + 1, m).  These are instantaneous exceedance probabilities;
        the peak over the horizon is a lower bound of the probability of any exceedance
        within it.
    method : {"gaussian", "mixture"}
        "gaussian" (the default, fast: one compiled kernel) propagates the single Gaussian
        described above.  "mixture" propagates ``GaussianMixture.single(z0, cov0)`` with
        :func:`~analysis.lsl.propagate.propagate` (splitting, merging and, for an
        autonomous nonlinear problem, the switch to the stationary mixture,
        :attr:`~analysis.lsl.propagate.LSLOptions.stationary`) and returns the same
        quantities of the mixture: at every step P(|z_d - c_d| > x_d) = sum_i w_i of the
        component's two exact normal tails (:meth:`GaussianMixture.tail_mass`), reduced by
        ``reduce`` as above (the same instantaneous marginals, not a crossing probability).
        Before the stationary switch the mixture is a transient of the local statistical
        linearization, close to the single Gaussian's, so ``reduce="max"`` over a horizon
        that starts far from stationarity takes its value there (measured on the Duffing
        case from rest over 40 s: "max" x4.55 of the stationary 1e-3, "final" x1.00); the
        stationary tail is the ``reduce="final"`` (or late ``"path"``) value.
        Slower (measured on the hardening Duffing oscillator under white noise from rest,
        40 s in 400 steps of 0.1 s, 2 shared cores under load: 0.8 s per call against
        0.45 ms for "gaussian"), but at stationarity it gives the tail of the
        Fokker-Planck law where the single Gaussian's is several times too heavy
        (benchmarks/bench_lsl.py --part duffing; tests/analysis/lsl/test_risk_mixture.py).
    options : LSLOptions, optional
        Options of the mixture propagation (``method="mixture"`` only; default
        ``LSLOptions()``).  An explicit ``dt`` overrides ``options.dt``, and an
        ``expectation`` other than "auto" overrides ``options.expectation``; with "auto"
        the options' own rule is used (LSLOptions' "auto": closed form for the barge,
        Gauss-Hermite order ``gh_order`` for the crane).

    Raises
    ------
    ValueError
        A bad argument (naming it), or ``options`` given with ``method="gaussian"``.
    FloatingPointError
        The Gaussian (or a mixture component) became non-finite.
    KeyboardInterrupt
        Re-raised if the mixture propagation was interrupted (a truncated horizon would
        understate ``reduce="max"``).
    """
    check_choice("method", method, METHODS)
    if method == "gaussian" and options is not None:
        raise ValueError("options is for method='mixture' (the Gaussian kernel has no "
                         f"options), got {options!r}")
    if options is not None and not isinstance(options, LSLOptions):
        raise TypeError(f"options must be LSLOptions, got {type(options).__name__}")
    eps = check_model(params, forcing, eps)
    n_state = spec_of(params).n_state
    z0 = check_vector("z0", z0, n_state)
    p0 = _initial_covariance(cov0, n_state)
    coords, limits, centers = _threshold_arrays(thresholds, n_state)
    check_choice("reduce", reduce, ("max", "final", "path"))
    check_choice("expectation", expectation, EXPECTATIONS)
    if expectation == "auto":
        expectation = "unscented" if n_state == 4 else "closed_form"
    if expectation == "closed_form" and n_state == 4:
        raise ValueError("expectation='closed_form' is for the barge (BargeParams) only")
    nodes, wts = (np.zeros((1, n_state)), np.ones(1)) if expectation == "closed_form" else \
        cubature_rule(expectation, n_state, 3)
    if dt is not None:
        check_real("dt", dt, 0.0, low_open=True)
    if method == "mixture":
        return _mixture_risk(params, forcing, z0, p0, t0, horizon, coords, limits, centers,
                             eps, u, dt, expectation, reduce, options)
    n_steps, h = n_rk4_steps(forcing, horizon, dt)
    wave = np.array([forcing.wave_amplitude * forcing.k_r, forcing.wave_amplitude * forcing.k_i,
                     forcing.omega, forcing.mean_force])
    uu = np.zeros(2) if u is None else control_vector(u)
    out = np.empty((n_steps + 1, len(coords)))
    mu, cov = z0.copy(), 0.5 * (p0 + p0.T)
    bad = propagate_single(mu, cov, float(t0), h, n_steps, pack_params(params), wave, eps, uu,
                           nodes, wts, expectation == "closed_form", np.array(coords),
                           np.array(limits), np.array(centers), out)
    if bad:
        raise FloatingPointError(f"lsl_risk: the Gaussian became non-finite (step {bad - 1})")
    if reduce == "max":
        return out.max(axis=0)
    if reduce == "final":
        return out[-1].copy()
    return out


def _mixture_risk(params, forcing, z0, p0, t0, horizon, coords, limits, centers, eps, u, dt,
                  expectation, reduce, options) -> np.ndarray:
    """The ``method="mixture"`` branch of :func:`lsl_risk` (arguments validated there)."""
    opt = LSLOptions() if options is None else options
    if dt is not None:
        opt = dataclasses.replace(opt, dt=float(dt))
    if expectation != "auto":
        opt = dataclasses.replace(opt, expectation=expectation)
    if opt.expectation == "closed_form" and spec_of(params).is_crane:
        raise ValueError("options.expectation='closed_form' is for the barge (BargeParams) only")
    n_steps, _ = n_rk4_steps(forcing, horizon, opt.dt)
    # record every step for "max" / "path"; for "final" only the start and the end
    every = n_steps if reduce == "final" else 1
    res = propagate(params, forcing, GaussianMixture.single(z0, 0.5 * (p0 + p0.T)), float(t0),
                    horizon, opt, eps=eps, u=u, record_every=every)
    if not res.completed:
        raise KeyboardInterrupt("lsl_risk: the mixture propagation was interrupted")
    if reduce == "final":
        return _mixture_tails(res.mixtures[-1], coords, limits, centers)
    out = np.empty((len(res.mixtures), len(coords)))
    last, row = None, None
    for k, mix in enumerate(res.mixtures):
        if mix is not last:  # a held stationary mixture is recorded as the same object
            last, row = mix, _mixture_tails(mix, coords, limits, centers)
        out[k] = row
    return out.max(axis=0) if reduce == "max" else out


def _mixture_tails(mix: GaussianMixture, coords: list, limits: list, centers: list) -> np.ndarray:
    """P(|z_d - c_d| > x_d) of a mixture for each threshold (exact per component)."""
    return np.array([mix.tail_mass(d, lim, c) for d, lim, c in zip(coords, limits, centers,
                                                                   strict=True)])


def _initial_covariance(cov0: object, n_state: int) -> np.ndarray:
    """cov0 of :func:`lsl_risk` as an (n, n) matrix (a vector means standard deviations)."""
    if cov0 is None:
        return np.zeros((n_state, n_state))
    p0 = np.asarray(cov0, dtype=np.float64)
    if p0.shape == (n_state,):
        p0 = np.diag(p0**2)
    if p0.shape != (n_state, n_state) or not np.all(np.isfinite(p0)):
        raise ValueError(f"cov0 must be ({n_state}, {n_state}) or ({n_state},), got {p0.shape}")
    if np.min(np.linalg.eigvalsh(0.5 * (p0 + p0.T))) < -1e-12 * max(1.0, np.abs(p0).max()):
        raise ValueError("cov0 must be positive semi-definite")
    return p0


def _threshold_arrays(thresholds: object, n_state: int) -> tuple[list, list, list]:
    """(coordinates, limits, centres) of the ``thresholds`` mapping of :func:`lsl_risk`."""
    if not isinstance(thresholds, Mapping) or not thresholds:
        raise ValueError(f"thresholds must be a non-empty mapping, got {thresholds!r}")
    coords, limits, centers = [], [], []
    for d, val in thresholds.items():
        if not is_real(d) or not isinstance(d, (int, np.integer)) or not 0 <= d < n_state:
            raise ValueError(f"threshold coordinate must be in [0, {n_state}), got {d!r}")
        lim, c = (val, 0.0) if is_real(val) else tuple(val)
        if not (is_real(lim) and math.isfinite(lim) and lim >= 0 and is_real(c)):
            raise ValueError(f"threshold for coordinate {d} must be x_c >= 0 or (x_c, center), "
                             f"got {val!r}")
        coords.append(int(d))
        limits.append(float(lim))
        centers.append(float(c))
    return coords, limits, centers
