"""Benchmark of the Monte Carlo driver: the barge at the operating point.

Default: 1e5 paths x 200 wave periods at the integrator's default step (T_w / 64, Heun),
with every statistic accumulated (time-averaged density over 16 wave phases, stroboscopic
density, per-period attractor classification and jump bookkeeping, four |X| thresholds
tracked every step), against the same ensemble with the statistics disabled (the bare
simulator, one record per period).  The time average is measured both ways: recording all
16 phases in every period (16 integrator calls per period), and one rotating phase per
period (``time_sampling="rotating"``, 2 calls per period).  Each case runs in its own
subprocess, after a small warm-up run that compiles (or loads) the numba kernels, so its
peak RSS (``resource.getrusage``) and wall time belong to it alone.  On a shared machine
a single wall time says little, so the cases are then timed again on a shorter horizon,
alternating within each of ``--repeats`` rounds, and the minimum per case is reported (as
``timeit`` does): the overhead figure to quote is that ratio.

Targets: wall <= 20 s (issue 16; issue 3 asked <= 30 s) and <= 1 GB on 2 cores; statistics
overhead <= 25 %.  The machine may be shared: the load average is printed beside the
timings.

    .venv/bin/python benchmarks/bench_mc.py [--paths 100000] [--periods 200] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from offshore_gym import SIGMA_PRESETS, BargeParams, Simulator, WaveForcing  # noqa: E402


class _Orbit:
    """A provisional attractor (name, period, points) when the finder is not available."""

    def __init__(self, name: str, period: int, points: np.ndarray) -> None:
        self.name, self.period, self.points = name, period, points


def provisional_attractors(params: BargeParams) -> tuple[list[object], str]:
    """offshore_gym.attractors.finder.find_attractors if importable, else a short deterministic run
    from a grid of initial states, keeping the distinct period-1..6 cycles it settles on."""
    forcing = WaveForcing(noise="none")
    try:
        from offshore_gym.attractors.finder import find_attractors

        return find_attractors(params, forcing), "offshore_gym.attractors.finder.find_attractors"
    except ImportError:
        pass
    sim = Simulator(params, forcing)
    spp = sim.steps_per_period()
    g = np.stack(np.meshgrid(np.linspace(-6, 6, 12), np.linspace(-1.5, 1.5, 8)), -1)
    res = sim.run(g.reshape(-1, 2), n_steps=1500 * spp, record_every=spp, seed=0)
    tail = res.states[-12:]
    found: list[_Orbit] = []
    for i in range(tail.shape[1]):
        s = tail[:, i]
        for k in range(1, 7):
            if np.allclose(s[k:], s[:-k], atol=1e-4):
                pts = s[-k:]
                if not any(o.period == k and np.min(np.abs(o.points[:, 0] - pts[0, 0])) < 1e-3
                           for o in found):
                    found.append(_Orbit(f"P{k}{chr(97 + len(found))}", k, pts))
                break
    return found, "provisional: 1500-period deterministic run from a 12 x 8 grid (no Newton)"


CASES = {
    "plain": "statistics disabled (bare simulator, 1 record/period)",
    "stats": "all statistics, 16 records/period",
    "rotating": "all statistics, 1 rotating time record/period (8 phases)",
}


def _cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def _setup(n_paths: int) -> tuple[Simulator, np.ndarray, list[object], str]:
    params = BargeParams()
    atts, source = provisional_attractors(params)
    sim = Simulator(params, WaveForcing(sigma=SIGMA_PRESETS["large"]))
    pts = np.concatenate([np.asarray(a.points)[:, :2] for a in atts])
    return sim, pts[np.arange(n_paths) % pts.shape[0]], atts, source


def _once(case: str, sim: Simulator, z0: np.ndarray, atts: list[object], n_periods: int,
          seed: int) -> tuple[float, float, object]:
    """Wall and CPU seconds of one run of a case (and its result)."""
    from analysis.montecarlo.ensemble import run_ensemble

    stats = case != "plain"
    kw = dict(seed=seed, densities=stats, attractors=atts if stats else None,
              # rotating: 8 phases, so that 200 (and 24) periods weigh each phase evenly
              samples_per_period=8 if case == "rotating" else 16,
              time_sampling="rotating" if case == "rotating" else "all",
              x_thresholds=[2.0, 4.0, 6.0, 8.0] if stats else (),
              density_ranges=np.array([[-10.0, 10.0], [-3.0, 3.0]]))
    t, c = time.perf_counter(), _cpu()
    if case == "plain":
        # the bare simulator: one record per period, nothing accumulated
        for _ in sim.stream(z0, n_steps=n_periods * sim.steps_per_period(),
                            record_every=sim.steps_per_period(), seed=seed, check_state=False):
            pass
        r = None
    else:
        r = run_ensemble(sim, z0, n_paths=z0.shape[0], n_periods=n_periods, **kw)
    return time.perf_counter() - t, _cpu() - c, r


def interleaved(n_paths: int, n_periods: int, repeats: int, seed: int) -> dict[str, object]:
    """Min over ``repeats`` rounds of each case's wall time, the cases alternating within a
    round, so that a load burst on a shared machine inflates all cases alike."""
    sim, z0, atts, _ = _setup(n_paths)
    for case in CASES:
        _once(case, sim, z0[:64], atts, 8, seed)  # compile / load the caches
    best = {case: math.inf for case in CASES}
    for _ in range(repeats):
        for case in CASES:
            best[case] = min(best[case], _once(case, sim, z0, atts, n_periods, seed)[0])
    return best


def run_case(case: str, n_paths: int, n_periods: int, seed: int) -> dict[str, object]:
    sim, z0, atts, source = _setup(n_paths)
    warm = _once(case, sim, z0[:64], atts, 8, seed)[0]  # compile / load the caches
    wall, cpu, r = _once(case, sim, z0, atts, n_periods, seed)
    summary = None
    if r is not None:
        summary = {
            "attractors": [a.name for a in atts],
            "occupation_final": {k: v["final"].estimate for k, v in r.occupation().items()},
            "jumps": int(r.transitions.sum()),
            f"P(max|X|>x by {n_periods})": {k: v[n_periods].estimate
                                   for k, v in r.exceedance([n_periods]).items()},
        }
    path_steps = n_paths * n_periods * sim.steps_per_period()
    return {
        "case": case, "wall_s": wall, "cpu_s": cpu, "warmup_s": warm,
        "path_steps_per_s": path_steps / wall,
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
        "attractor_source": source, "summary": summary,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--paths", type=int, default=100_000)
    ap.add_argument("--periods", type=int, default=200)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--case", choices=tuple(CASES))
    ap.add_argument("--threads", type=int, help="NUMBA_NUM_THREADS of the cases")
    ap.add_argument("--repeats", type=int, default=5,
                    help="rounds of the interleaved timing (0: skip it)")
    ap.add_argument("--timing-periods", type=int, default=24,
                    help="horizon of each interleaved timing run")
    ap.add_argument("--json", type=Path)
    a = ap.parse_args()
    if a.case:
        print(json.dumps(run_case(a.case, a.paths, a.periods, a.seed)))
        return
    import numba

    env = dict(os.environ)
    if a.threads:
        env["NUMBA_NUM_THREADS"] = str(a.threads)
    out = {"paths": a.paths, "periods": a.periods,
           "threads": a.threads or numba.config.NUMBA_NUM_THREADS, "cpus": os.cpu_count(),
           "load_before": os.getloadavg()}
    for case in CASES:
        proc = subprocess.run([sys.executable, __file__, "--case", case, "--paths", str(a.paths),
                               "--periods", str(a.periods), "--seed", str(a.seed)],
                              capture_output=True, text=True, check=True, env=env)
        out[case] = json.loads(proc.stdout.strip().splitlines()[-1])
    out["load_after"] = os.getloadavg()
    p = out["plain"]
    sim = Simulator(BargeParams(), WaveForcing(sigma=SIGMA_PRESETS["large"]))
    out["scheme"], out["steps_per_period"] = sim.scheme.name, sim.steps_per_period()
    print(f"barge, operating point, sigma={SIGMA_PRESETS['large']}, {a.paths} paths x "
          f"{a.periods} periods x {sim.steps_per_period()} steps ({sim.scheme.name}, the "
          f"default scheme and step), {out['threads']} numba threads, "
          f"load average {out['load_before'][0]:.1f} -> {out['load_after'][0]:.1f}")
    print(f"attractors: {out['stats']['attractor_source']}: "
          f"{out['stats']['summary']['attractors']}")
    for case, name in CASES.items():
        c = out[case]
        c["overhead_wall"] = c["wall_s"] / p["wall_s"] - 1.0
        c["overhead_cpu"] = c["cpu_s"] / p["cpu_s"] - 1.0
        print(f"  {name:55s} wall {c['wall_s']:7.2f} s  cpu {c['cpu_s']:7.2f} s  "
              f"{c['path_steps_per_s'] / 1e6:6.1f} M path-steps/s  "
              f"peak RSS {c['peak_rss_mb']:5.0f} MB  overhead wall "
              f"{100 * c['overhead_wall']:5.1f} % cpu {100 * c['overhead_cpu']:5.1f} %")
    if a.repeats:
        best = interleaved(a.paths, a.timing_periods, a.repeats, a.seed)
        out["interleaved_min_wall_s"] = best
        print(f"  interleaved timing, min of {a.repeats} rounds of {a.paths} paths x "
              f"{a.timing_periods} periods (robust to load bursts):")
        for case, name in CASES.items():
            scale = a.periods / a.timing_periods
            over = 100 * (best[case] / best["plain"] - 1)
            print(f"    {name:53s} {best[case]:7.2f} s  (x{scale:g} = {scale * best[case]:6.1f} s "
                  f"for {a.periods} periods)  overhead {over:5.1f} %")
    print("  targets: wall <= 20 s, peak RSS <= 1024 MB, statistics overhead <= 25 %")
    print(f"  {json.dumps(out['stats']['summary'])}")
    if a.json:
        a.json.write_text(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
