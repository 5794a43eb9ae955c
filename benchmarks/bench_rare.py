"""Rare-event benchmark: the Au & Beck (2001) oscillator down to p ~ 1e-6.

Prints (1) subset simulation and splitting against the ISEE reference (exact for the
discretized linear problem, see ``analysis.rare.reference``) and the Poisson / Vanmarcke
approximations across thresholds; (2) the path-steps subset simulation spends at
p ~ 1e-6 for CoV <= 0.3 against plain Monte Carlo's 1 / (p delta^2) paths at the same
delta; (3) the bias and the calibration of each estimator's own CoV over repeated
independent runs; (4) OpenTURNS' SubsetSampling on the same limit state, if installed
(``pip install openturns``: the benchmark-only extra).

Run: ``.venv/bin/python benchmarks/bench_rare.py [--reps 50] [--quick]``.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from analysis.rare import OscillatorProblem, multilevel_splitting, subset_simulation
from analysis.rare.reference import (
    isee_probability,
    poisson_probability,
    vanmarcke_probability,
)

PROB = OscillatorProblem()
B_1E6 = 2.35  # ISEE: p = 1.0e-6 (printed below)


def _fmt(res) -> str:
    e = res.estimate
    return f"{e.estimate:9.3g} [{e.low:8.3g}, {e.high:8.3g}] cov {res.cov:5.2f}"


def table_thresholds(quick: bool) -> None:
    print("== 1. Au-Beck oscillator: P(max|x| > b over 30 s), sigma_x = "
          f"{PROB.stationary_std:.4f}")
    print(f"{'b':>5} {'b/sig':>5} {'ISEE ref':>10} {'Poisson':>9} {'Vanmarcke':>9}  "
          f"{'subset N=1000':<42} {'AMS 10 x (n=20 k=2)':<42}")
    bs = [1.0, 1.6, 2.0, 2.35] if quick else [1.0, 1.4, 1.8, 2.0, 2.2, 2.35, 2.6]
    for i, b in enumerate(bs):
        ref, rcov = isee_probability(PROB, b, n_samples=2000, seed=i)
        ss = subset_simulation(PROB, b, n_samples=1000, seed=100 + i)
        am = multilevel_splitting(PROB, b, n_particles=20, k=2, batches=10, seed=200 + i)
        print(f"{b:5.2f} {b / PROB.stationary_std:5.2f} {ref:10.3g} "
              f"{poisson_probability(PROB, b):9.3g} {vanmarcke_probability(PROB, b):9.3g}  "
              f"{_fmt(ss):<42} {_fmt(am):<42}")


def table_cost() -> None:
    print(f"\n== 2. cost at b = {B_1E6} (p ~ 1e-6), target CoV <= 0.3")
    ref, _ = isee_probability(PROB, B_1E6, n_samples=4000, seed=7)
    t0 = time.perf_counter()
    res = subset_simulation(PROB, B_1E6, n_samples=2500, seed=11)
    wall = time.perf_counter() - t0
    steps = PROB.n_control
    for delta, label in ((res.cov, "at the achieved CoV"), (0.3, "at CoV 0.3")):
        mc = steps / (ref * delta * delta)
        print(f"subset N=2500: {_fmt(res)} (ref {ref:.3g}), {res.path_steps:.3g} path-steps "
              f"in {wall:.1f} s; plain MC {label}: {mc:.3g} path-steps; ratio "
              f"{res.path_steps / mc:.2%}")


def table_repetitions(reps: int) -> None:
    print(f"\n== 3. {reps} independent repetitions")
    print(f"{'method':<24} {'b':>5} {'reference':>10} {'mean':>10} {'bias/SE':>8} "
          f"{'CoV est':>8} {'CoV emp':>8} {'est/emp':>8} [bootstrap 95 %]")
    cases = [
        ("subset N=1000", B_1E6, lambda s: subset_simulation(PROB, B_1E6, n_samples=1000,
                                                             seed=1000 + s)),
        ("subset N=500", 2.0, lambda s: subset_simulation(PROB, 2.0, n_samples=500,
                                                          seed=2000 + s)),
        ("AMS 10 x (n=20 k=2)", 2.0,
         lambda s: multilevel_splitting(PROB, 2.0, n_particles=20, k=2, batches=10,
                                        seed=3000 + s)),
    ]
    for name, b, run in cases:
        ref, _ = isee_probability(PROB, b, n_samples=4000, seed=17)
        runs = [run(s) for s in range(reps)]
        est = np.array([r.estimate.estimate for r in runs])
        se = est.std(ddof=1) / math.sqrt(reps)
        cov_emp = est.std(ddof=1) / est.mean()
        covs = np.array([r.cov for r in runs])
        cov_est = float(np.mean(covs))
        # the ratio's own uncertainty: a bootstrap over the repetitions
        gen = np.random.default_rng(0)
        boot = []
        for _ in range(2000):
            i = gen.integers(0, reps, reps)
            boot.append(covs[i].mean() / (est[i].std(ddof=1) / est[i].mean()))
        lo, hi = np.quantile(boot, [0.025, 0.975])
        print(f"{name:<24} {b:5.2f} {ref:10.3g} {est.mean():10.3g} "
              f"{(est.mean() - ref) / se:8.2f} {cov_est:8.2f} {cov_emp:8.2f} "
              f"{cov_est / cov_emp:8.2f} [{lo:.2f}, {hi:.2f}]")


def table_openturns(reps: int) -> None:
    print(f"\n== 4. OpenTURNS SubsetSampling at b = {B_1E6} (same limit state, N = 1000)")
    try:
        import openturns as ot
    except ImportError:
        print("openturns is not installed (pip install openturns): skipped")
        return
    calls = [0]

    def scores(sample):
        u = np.asarray(sample)
        calls[0] += u.shape[0]
        return PROB.scores_given(u).reshape(-1, 1)

    f = ot.PythonFunction(PROB.dim, 1, func_sample=scores)
    # a JointDistribution of 1500 independent normals (ot.Normal(1500) exhausts memory in
    # SubsetSampling: it carries a dense 1500 x 1500 correlation)
    normals = ot.RandomVector(ot.JointDistribution([ot.Normal()] * PROB.dim))
    event = ot.ThresholdEvent(ot.CompositeRandomVector(f, normals), ot.Greater(), B_1E6)
    est = []
    for s in range(reps):
        ot.RandomGenerator.SetSeed(s)
        calls[0] = 0
        algo = ot.SubsetSampling(event)
        algo.setMaximumOuterSampling(10)
        algo.setBlockSize(100)
        algo.setConditionalProbability(0.1)
        t0 = time.perf_counter()
        algo.run()
        r = algo.getResult()
        est.append(r.getProbabilityEstimate())
        if s == 0:
            print(f"run 0: {r.getProbabilityEstimate():.3g}, its CoV "
                  f"{r.getCoefficientOfVariation():.2f}, {algo.getStepsNumber()} levels, "
                  f"{calls[0] * PROB.n_control:.3g} path-steps, "
                  f"{time.perf_counter() - t0:.1f} s")
    est = np.array(est)
    print(f"{reps} runs: mean {est.mean():.3g}, empirical CoV "
          f"{est.std(ddof=1) / est.mean():.2f}")
    t0 = time.perf_counter()
    ours = subset_simulation(PROB, B_1E6, n_samples=1000, seed=0)
    print(f"analysis.rare.subset_simulation, same N: {_fmt(ours)}, {ours.path_steps:.3g} "
          f"path-steps, {time.perf_counter() - t0:.1f} s")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=50)
    ap.add_argument("--quick", action="store_true", help="fewer thresholds")
    args = ap.parse_args()
    table_thresholds(args.quick)
    table_cost()
    table_repetitions(args.reps)
    table_openturns(min(args.reps, 5))


if __name__ == "__main__":
    main()
