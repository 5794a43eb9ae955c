"""Accuracy vs cost of the Gaussian-mixture propagation against Monte Carlo.

Part 1 (the crane at the operating point, small noise sigma = 0.0005, a Gaussian initial
distribution at the static equilibrium): the L1 distance of the (X, alpha) marginal density
at t = 3 wave periods to a 1e6-path Monte Carlo histogram, against wall time, for Monte
Carlo with 1e3, 1e4, 1e5 paths and for the mixture with the default split limit at
component budgets 4, 8, 16, 32, 64 and with other split limits.

Part 2: the L1 distance between the mixture's (X, X') marginal and the 1e6-path histogram
at t = 1, 2, 3 wave periods, for the barge and for the crane, with wall times.

L1 = sum over the bins of |p_a - p_b| times the bin area, on a 48 x 48 grid covering the
reference sample's 0.05 %-99.95 % range (mass outside is counted).  Histograms are
densities per bin; the mixture is averaged over 4 x 4 points per bin.  The noise floor
of the reference is estimated from its two halves (L1 between two independent 5e5-path
histograms, divided by 2: the error of one 1e6-path histogram against the exact density,
for the Poisson-like bin noise that scales as N^-1/2).

Monte Carlo step: the reference and the 1e3-1e5 path runs use stochastic Heun at
dt = T_w / 256.  At the simulator's default T_w / 64 the mean trajectory itself is off by
~2 cm after three periods (Heun is order 2 for the mean; the LSL's RK4 agrees with the
deterministic RK4 orbit to 1e-8 m), which alone gives an L1 of ~0.1; one row shows it.

Part 3 (``--part speed``): "faster than Monte Carlo at equal L1", measured directly:
Monte Carlo of the crane is run at growing path counts (x2 each) until its L1 against the
reference reaches the default mixture's, and both wall times are printed.

Part 0 (``--part duffing``): convergence at stationarity against an exact law.  The
hardening Duffing oscillator X'' + 0.2 X' + X + X^3 = eps xi with eps^2 = 0.4 (linear
damping, white noise only) has the stationary Fokker-Planck density
p ~ exp[-(2c/eps^2)(V^2/2 + X^2/2 + X^4/4)]; var X, var V = 1 and the thresholds b with
P(|X| > b) = 1e-3, 1e-4 come from quadrature.  The mixture (from N(0, 0.01 I), RK4 at
dt = 0.1, averaged over t in [30, 60] s) is run for component budgets 4 ... 64 with the
default options (the switch to the stationary mixture, :mod:`analysis.lsl.stationary`) and
with the switch off (the plain split/merge propagation, fixed weights, and the two weight
updates of :mod:`analysis.lsl.weights`), and the errors of var X, var V and the two tail
masses are printed with the wall time, the switch time and the cost of the stationary fit.
``--part lattice``: the same errors of the stationary mixture alone for lattice spans 3,
3.5, 4 and widths 0.5, 0.7, 1 (how the defaults were chosen; a few seconds).

Run: ``.venv/bin/python benchmarks/bench_lsl.py`` (parts 1 and 2, about 2-3 minutes on 2
cores); ``--part duffing`` (about 3 minutes), ``--part lattice``, ``--part speed``.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np
from scipy.integrate import quad
from scipy.optimize import brentq

from analysis.lsl.mixture import GaussianMixture
from analysis.lsl.propagate import LSLOptions, propagate
from offshore_gym import SIGMA_PRESETS, BargeParams, CraneParams, Simulator, WaveForcing
from offshore_gym.models import equilibrium

N_BINS = 48
SUB = 4


def _edges(samples: np.ndarray) -> list[np.ndarray]:
    lo = np.quantile(samples, 0.0005, axis=0)
    hi = np.quantile(samples, 0.9995, axis=0)
    pad = 0.05 * (hi - lo)
    return [np.linspace(lo[j] - pad[j], hi[j] + pad[j], N_BINS + 1) for j in range(2)]


def _hist(samples: np.ndarray, edges: list[np.ndarray]) -> np.ndarray:
    """Mass per bin (not density); the mass outside the grid is returned separately."""
    h, _, _ = np.histogram2d(samples[:, 0], samples[:, 1], bins=edges)
    return h / samples.shape[0]


def _l1(mass_a: np.ndarray, mass_b: np.ndarray) -> float:
    # both are masses per bin; the mass outside the grid counts as one more bin
    out_a, out_b = 1.0 - mass_a.sum(), 1.0 - mass_b.sum()
    return float(np.abs(mass_a - mass_b).sum() + abs(out_a - out_b))


def _mixture_mass(mix: GaussianMixture, dims: tuple[int, int],
                  edges: list[np.ndarray]) -> np.ndarray:
    grids = []
    for e in edges:
        w = e[1] - e[0]
        fine = e[0] + (np.arange(N_BINS * SUB) + 0.5) * w / SUB
        grids.append(fine)
    dens = mix.pdf_grid(list(dims), grids)
    area = (edges[0][1] - edges[0][0]) * (edges[1][1] - edges[1][0])
    return dens.reshape(N_BINS, SUB, N_BINS, SUB).mean(axis=(1, 3)) * area


def _monte_carlo(params, forcing, mean, cov, n_paths, n_periods, cols, seed, dt=None):
    """Sample the initial Gaussian, simulate, return the columns ``cols`` at each period."""
    rng = np.random.default_rng(seed)
    z0 = rng.multivariate_normal(mean, cov, size=n_paths)
    sim = Simulator(params, forcing, dt=dt)
    spp = sim.steps_per_period()
    snaps = []
    sim.run(z0, n_steps=spp * n_periods, record_every=spp, seed=rng, record=False,
            callback=lambda t, z: snaps.append(z[:, cols].copy()))
    return snaps  # index k: t = k wave periods


def _duffing():
    """The Duffing problem of part 0: (params, forcing, eps, exact var X, b(1e-3), b(1e-4))."""
    bp = BargeParams(mass=1.0, added_mass=0.0, c1=1.0, c2=0.0, c3=1.0, drag_coefficient=0.0,
                     radiation_damping=0.2)
    forcing = WaveForcing(wave_amplitude=0.0, wave_period=math.pi)
    eps = math.sqrt(0.4)

    def g(x):  # exp(-(2c/eps^2) G(x)) with 2c/eps^2 = 1
        return math.exp(-(0.5 * x * x + 0.25 * x**4))

    z = quad(g, -np.inf, np.inf)[0]
    var_x = quad(lambda x: x * x * g(x), -np.inf, np.inf)[0] / z

    def tail(b):
        return 2.0 * quad(g, b, np.inf)[0] / z

    b3 = brentq(lambda b: tail(b) - 1e-3, 0.5, 5.0)
    b4 = brentq(lambda b: tail(b) - 1e-4, 0.5, 5.0)
    return bp, forcing, eps, var_x, b3, b4


def _errors(mixtures, var_x, b3, b4) -> str:
    c = np.mean([m.covariance() for m in mixtures], axis=0)
    t3 = np.mean([m.tail_mass(0, b3) for m in mixtures]) / 1e-3
    t4 = np.mean([m.tail_mass(0, b4) for m in mixtures]) / 1e-4
    k = np.mean([m.n_components for m in mixtures])
    return (f"{100 * (c[0, 0] / var_x - 1):+8.2f}%{100 * (c[1, 1] - 1):+8.2f}%"
            f"{'x' + format(t3, '.2f'):>10}{'x' + format(t4, '.2f'):>10}{k:7.1f}")


def duffing_convergence(budgets=(4, 8, 16, 32, 64),
                        schemes=(None, "galerkin", "fokker_planck")) -> None:
    """Part 0: the stationary Duffing oscillator against its exact law (module docstring)."""
    from analysis.lsl.stationary import stationary_mixture

    bp, forcing, eps, var_x, b3, b4 = _duffing()
    print(f"Duffing stationarity: exact var X = {var_x:.5f}, var V = 1, "
          f"b(1e-3) = {b3:.4f}, b(1e-4) = {b4:.4f}")
    print(f"{'options':<44}{'var X':>9}{'var V':>9}{'P(>b3)':>10}{'P(>b4)':>10}"
          f"{'K':>7}{'wall [s]':>10}{'switch [s]':>11}{'fit [s]':>9}")
    init = GaussianMixture.single([0.0, 0.0], np.diag([0.01, 0.01]))

    def one(label, opts):
        t = time.perf_counter()
        try:
            res = propagate(bp, forcing, init, 0.0, 60.0, opts, eps=eps, record_every=5)
        except FloatingPointError as err:  # a weight scheme that blows up is a result too
            print(f"{label:<44}diverged: {err}", flush=True)
            return
        wall = time.perf_counter() - t
        sel = [m for tt, m in zip(res.times, res.mixtures, strict=True) if tt >= 30.0]
        fit = ""
        if opts.stationary:  # the cost of the stationary mixture alone, from the switch state
            m = res.mixtures[0]
            t = time.perf_counter()
            stationary_mixture(bp, m.mean(), np.diag([0.4, 1.0]), eps,
                               budget=opts.max_components, expectation="closed_form")
            fit = f"{time.perf_counter() - t:9.3f}"
        print(f"{label:<44}{_errors(sel, var_x, b3, b4)}{wall:10.2f}"
              f"{res.stats['stationary_time']:11.1f}{fit}", flush=True)

    one("single Gaussian", LSLOptions(dt=0.1, split_limit=math.inf, stationary=False))
    for cap in budgets:
        one(f"default options, cap {cap}", LSLOptions(dt=0.1, max_components=cap))
    for cap in budgets:
        for scheme in schemes:
            one(f"no switch, cap {cap}, weights {scheme or 'fixed'}",
                LSLOptions(dt=0.1, max_components=cap, weight_update=scheme, stationary=False))


def lattice_sweep(budgets=(4, 8, 16, 32, 64), spans=(3.0, 3.5, 4.0),
                  widths=(0.5, 0.7, 1.0)) -> None:
    """``--part lattice``: the stationary mixture alone over the lattice parameters."""
    from analysis.lsl.stationary import stationary_mixture

    bp, _, eps, var_x, b3, b4 = _duffing()
    print(f"{'span':>5}{'width':>6}{'K':>4}{'var X':>9}{'var V':>9}{'P(>b3)':>10}{'P(>b4)':>10}"
          f"{'K used':>7}")
    for span in spans:
        for width in widths:
            for cap in budgets:
                st = stationary_mixture(bp, np.zeros(2), np.diag([0.4, 1.0]), eps, budget=cap,
                                        expectation="closed_form", span=span, width=width)
                print(f"{span:5.1f}{width:6.1f}{cap:4d}{_errors([st.mixture], var_x, b3, b4)}")


def speed_at_equal_l1(args) -> None:
    """Part 3: Monte Carlo paths (x2 each run) until its L1 reaches the mixture's.

    On a shared machine the load changes between runs, so from 64 000 paths on the mixture
    is timed again right after each Monte Carlo run and the ratio is taken between the two
    neighbouring runs; wall time and process CPU time (all threads) are both printed.
    """
    forcing = WaveForcing(sigma=SIGMA_PRESETS["small"])
    crane = CraneParams()
    z_eq = equilibrium(crane, forcing.mean_force)
    cov = np.diag(np.array([0.3, 0.02, 0.05, 0.01]) ** 2)
    dt_mc = forcing.wave_period / args.mc_steps
    ref = _monte_carlo(crane, forcing, z_eq, cov, args.n_ref, 3, [0, 1], args.seed, dt_mc)[3]
    edges = _edges(ref)
    m_ref = _hist(ref, edges)
    half = args.n_ref // 2
    floor = 0.5 * _l1(_hist(ref[:half], edges), _hist(ref[half:], edges))

    def mixture():
        t, c = time.perf_counter(), time.process_time()
        res = propagate(crane, forcing, GaussianMixture.single(z_eq, cov), 0.0,
                        3 * forcing.wave_period, LSLOptions(), record_every=64)
        return res, time.perf_counter() - t, time.process_time() - c

    res, wall_lsl, cpu_lsl = mixture()
    l1_lsl = _l1(_mixture_mass(res.mixtures[-1], (0, 1), edges), m_ref)
    print(f"crane (X, alpha) at 3 T_w: mixture (default options) L1 = {l1_lsl:.4f} in "
          f"{wall_lsl:.2f} s wall, {cpu_lsl:.2f} s CPU; reference {args.n_ref} paths, its own "
          f"L1 ~ {floor:.4f}")
    n = 1000
    while n <= args.n_ref:  # independent seeds: up to as many paths as the reference
        t, c = time.perf_counter(), time.process_time()
        snap = _monte_carlo(crane, forcing, z_eq, cov, n, 3, [0, 1], args.seed + n, dt_mc)[3]
        wall, cpu = time.perf_counter() - t, time.process_time() - c
        if n >= 64_000:  # the mixture again, under the same load
            _, wall_lsl, cpu_lsl = mixture()
        l1 = _l1(_hist(snap, edges), m_ref)
        print(f"Monte Carlo {n:>8d} paths: L1 = {l1:.4f} in {wall:.2f} s wall, {cpu:.2f} s CPU; "
              f"mixture {wall_lsl:.2f} s / {cpu_lsl:.2f} s; MC / mixture = {wall / wall_lsl:.2f} "
              f"(wall), {cpu / cpu_lsl:.2f} (CPU)", flush=True)
        if l1 <= l1_lsl:
            break
        n *= 2


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n-ref", type=int, default=1_000_000, help="paths of the reference")
    ap.add_argument("--seed", type=int, default=20261213)
    ap.add_argument("--mc-steps", type=int, default=256, help="Monte Carlo steps per period")
    ap.add_argument("--part", choices=("transient", "duffing", "lattice", "speed"),
                    default="transient",
                    help="transient: parts 1 and 2 (default); duffing: part 0; lattice: the "
                         "stationary mixture's lattice; speed: part 3")
    args = ap.parse_args(argv)
    if args.part == "duffing":
        duffing_convergence()
        return
    if args.part == "lattice":
        lattice_sweep()
        return
    if args.part == "speed":
        speed_at_equal_l1(args)
        return

    forcing = WaveForcing(sigma=SIGMA_PRESETS["small"])
    crane = CraneParams()
    z_eq = equilibrium(crane, forcing.mean_force)
    std = np.array([0.3, 0.02, 0.05, 0.01])  # m, rad, m/s, rad/s
    cov = np.diag(std**2)
    t_end = 3 * forcing.wave_period
    dt_mc = forcing.wave_period / args.mc_steps
    print(f"crane, sigma = {forcing.sigma} (eps = {forcing.epsilon:.4g} N s^1/2), initial "
          f"N(z_eq, diag(std^2)), std = {std.tolist()}, z_eq = {np.round(z_eq, 4).tolist()}")

    # --- reference -------------------------------------------------------------------------
    t = time.perf_counter()
    ref = _monte_carlo(crane, forcing, z_eq, cov, args.n_ref, 3, [0, 1, 2], args.seed, dt_mc)
    t_ref = time.perf_counter() - t
    ref_xa = ref[3][:, :2]
    edges = _edges(ref_xa)
    m_ref = _hist(ref_xa, edges)
    half = args.n_ref // 2
    floor = 0.5 * _l1(_hist(ref_xa[:half], edges), _hist(ref_xa[half:], edges))
    print(f"reference: {args.n_ref} paths, dt = T_w/{args.mc_steps}, {t_ref:.2f} s; "
          f"its own L1 error ~ {floor:.4f}")

    print("\nPart 1: (X, alpha) marginal at t = 3 T_w, L1 vs the reference")
    print(f"{'method':<34}{'L1':>9}{'wall [s]':>10}{'time / ref':>12}{'components':>12}")
    for n, dt in ((1_000, dt_mc), (10_000, dt_mc), (100_000, dt_mc), (100_000, None)):
        t = time.perf_counter()
        snap = _monte_carlo(crane, forcing, z_eq, cov, n, 3, [0, 1], args.seed + n, dt)[3]
        wall = time.perf_counter() - t
        steps = args.mc_steps if dt is not None else 64
        print(f"{'Monte Carlo ' + format(n, '.0e') + f' paths, T_w/{steps}':<34}"
              f"{_l1(_hist(snap, edges), m_ref):9.4f}{wall:10.3f}{wall / t_ref:12.4f}{'':>12}")
    init = GaussianMixture.single(z_eq, cov)
    default_limit = LSLOptions().split_limit
    budgets = tuple((default_limit, cap) for cap in (4, 8, 16, 32, 64))  # the budget study
    for limit, cap in ((math.inf, 1), *budgets, (0.02, 64), (0.005, 64), (0.005, 16),
                       (0.005, 128)):
        opts = LSLOptions(split_limit=limit, max_components=cap)
        t = time.perf_counter()
        res = propagate(crane, forcing, init, 0.0, t_end, opts, record_every=64)
        wall = time.perf_counter() - t
        mix = res.mixtures[-1]
        label = ("single Gaussian (no split)" if math.isinf(limit)
                 else f"mixture, limit {limit}, cap {cap}")
        print(f"{label:<34}{_l1(_mixture_mass(mix, (0, 1), edges), m_ref):9.4f}{wall:10.3f}"
              f"{wall / t_ref:12.4f}{mix.n_components:12d}")

    # --- part 2 ----------------------------------------------------------------------------
    print("\nPart 2: (X, X') marginal, mixture (default options) vs the reference, L1")
    barge = BargeParams()
    zb = equilibrium(barge, forcing.mean_force)
    std_b = np.array([0.3, 0.05])
    t = time.perf_counter()
    ref_b = _monte_carlo(barge, forcing, zb, np.diag(std_b**2), args.n_ref, 3, [0, 1],
                         args.seed + 1, dt_mc)
    t_ref_b = time.perf_counter() - t
    print(f"{'model':<8}{'t/T_w':>6}{'L1':>9}{'ref floor':>11}{'components':>12}"
          f"{'LSL wall [s]':>14}{'MC 1e6 wall [s]':>17}")
    for name, params, mean, c0, snaps, t_mc, dims_ref in (
        ("barge", barge, zb, np.diag(std_b**2), ref_b, t_ref_b, [0, 1]),
        ("crane", crane, z_eq, cov, ref, t_ref, [0, 2]),
    ):
        t = time.perf_counter()
        res = propagate(params, forcing, GaussianMixture.single(mean, c0), 0.0, t_end,
                        LSLOptions(), record_every=64)
        wall = time.perf_counter() - t
        vel = 1 if name == "barge" else 2
        for k in (1, 2, 3):
            samp = snaps[k][:, dims_ref] if name == "crane" else snaps[k]
            e = _edges(samp)
            m = _hist(samp, e)
            fl = 0.5 * _l1(_hist(samp[:half], e), _hist(samp[half:], e))
            mix = res.mixtures[k]
            l1 = _l1(_mixture_mass(mix, (0, vel), e), m)
            print(f"{name:<8}{k:6d}{l1:9.4f}{fl:11.4f}{mix.n_components:12d}{wall:14.3f}"
                  f"{t_mc:17.2f}")


if __name__ == "__main__":
    main()
