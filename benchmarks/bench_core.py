"""Throughput of the offshore-gym kernels against today's kernel and peers, idle and loaded.

Usage::

    python benchmarks/bench_core.py [--quick] [--json] [--no-load] [--no-envs] [--only jonswap]

``--only jonswap`` runs the JONSWAP rows of section 1 alone (JONSWAP against white noise,
interleaved, on every thread and on one; without the old JONSWAP kernel, which takes
minutes).  Everything is measured in one run, contenders interleaved, so the ratios hold on a shared
machine where the absolute rates do not.  Sections:

1. Kernels (path-steps/s, white noise): the split kernels (serial/parallel builds picked
   by work) against the old kernel kept in ``tests/core/_reference_kernels.py`` (bitwise
   the same results), for the barge and the crane, Euler-Maruyama, Heun and RK4; and the
   JONSWAP sea against white noise at equal steps.  Targets (issue 16): barge Heun
   >= 2 x old, RK4 >= 2.5 x old, crane >= 1.5 x old; JONSWAP <= 2 x the cost of white.
2. Peers on the barge Heun step: a small C reference written here (scalar xoshiro256+ and
   Box-Muller normals, paths in the inner loop, ``gcc -O3 -march=native -fopenmp``, built
   into a temporary folder when gcc is present, called through ctypes), a naive numba
   ``prange`` kernel (numba's own normals), a NumPy-vectorized Euler-Maruyama and
   ``sdeint`` (itoEuler, one path, if installed).
3. Call sizes: one kernel call (N paths x substeps) idle on one thread, idle on every
   thread and with a competing CPU-bound process (started and stopped by the benchmark).
   Target: loaded <= 1.5 x idle single-thread time for every size.
4. Vector environments (``gym.make_vec("OffshoreCrane-v0", num_envs=...)``) at 64 and 1024
   envs, idle and loaded.  Target >= 0.8 M env-steps/s under the competing process, at
   both sizes.
5. Section 1's old/new ratios again under the competing process.

Timings take the best of ``repeats`` runs after a warm-up call (compilation excluded).
"""

from __future__ import annotations

import argparse
import ctypes
import json
import math
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from contextlib import contextmanager
from pathlib import Path

import numba
import numpy as np
from numba import njit, prange

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests" / "core"))

import _reference_kernels as old_kernels  # noqa: E402

from offshore_gym import BargeParams, CraneParams, Simulator, WaveForcing  # noqa: E402
from offshore_gym.integrators import advance_barge, advance_crane  # noqa: E402
from offshore_gym.rng import path_streams  # noqa: E402

TARGETS = {"heun_vs_old_barge": 2.0, "rk4_vs_old_barge": 2.5, "crane_vs_old": 1.5,
           "jonswap_cost": 2.0, "loaded_vs_idle_1thread": 1.5, "vector_env": 0.8e6}


def best_time(fn: Callable[[], object], repeats: int) -> float:
    """Best wall time of ``repeats`` calls of ``fn`` (seconds), after one warm-up call."""
    fn()
    best = math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def best_times(fns: tuple[Callable[[], object], ...], repeats: int) -> list[float]:
    """Best wall times of the calls ``fns``, interleaved (one call of each per round, so a
    change of the machine's load affects all alike), after one warm-up call each."""
    for fn in fns:
        fn()
    best = [math.inf] * len(fns)
    for _ in range(repeats):
        for i, fn in enumerate(fns):
            t0 = time.perf_counter()
            fn()
            best[i] = min(best[i], time.perf_counter() - t0)
    return best


@contextmanager
def threads(n: int | None):
    old = numba.get_num_threads()
    numba.set_num_threads(old if n is None else n)
    try:
        yield
    finally:
        numba.set_num_threads(old)


@contextmanager
def competing_process():
    """A CPU-bound busy loop in a subprocess for the duration of the block."""
    proc = subprocess.Popen([sys.executable, "-c", "while True: pass"])
    time.sleep(0.3)
    try:
        yield proc
    finally:
        proc.terminate()
        proc.wait()


# --- the kernel calls -------------------------------------------------------------------------
class Case:
    """One ensemble and the argument lists of the new and the old kernel."""

    def __init__(self, model: str, scheme: str, noise: str, n: int, steps: int):
        params = CraneParams() if model == "crane" else BargeParams()
        if noise == "jonswap":
            forcing = WaveForcing(noise="jonswap", hs=2.0, tp=8.0)
        else:
            forcing = WaveForcing(sigma=0.01, noise=noise)
        dt = None if scheme != "euler_maruyama" else 0.5 * Simulator(
            params, forcing, dt=0.01, scheme=scheme).max_stable_dt()
        sim = Simulator(params, forcing, scheme=scheme, dt=dt)
        self.sim, self.n, self.steps = sim, n, steps
        z0 = [1.0, 0.05, 0.0, 0.0][: sim.n_mech]
        self.z0 = sim.initial_state(np.asarray(z0), n)
        self.streams = path_streams(np.uint64(1), 0, n)
        self.u = np.zeros((1, 2))
        self.phases = np.ascontiguousarray(sim.phases(np.uint64(1), 0, n))
        # the new kernels take the JONSWAP coefficients the Simulator precomputes per run
        self.coef = sim._coefficients(self.phases)
        self.maxabs = np.zeros((0, sim.n_mech))
        self.bad = np.zeros(n, dtype=np.int64)
        self.crane = model == "crane"

    def _args(self, z, phases=None):
        s = self.sim
        return (z, 0.0, 0, self.steps, s.dt, s._p, s._w, s.scheme.code, self.streams, self.u,
                s._jfreq, s._jamp, self.phases if phases is None else phases, self.maxabs,
                self.bad)

    def new(self) -> Callable[[], object]:
        fn = advance_crane if self.crane else advance_barge
        return lambda: fn(*self._args(self.z0.copy(), self.coef))

    def old(self) -> Callable[[], object]:
        fn = old_kernels.advance_crane if self.crane else old_kernels.advance_barge
        return lambda: fn(*self._args(self.z0.copy()))

    def rate(self, fn: Callable[[], object], repeats: int) -> float:
        return self.n * self.steps / best_time(fn, repeats)


def bench_kernels(quick: bool, repeats: int, jonswap_only: bool = False) -> list[dict]:
    n, steps = (20_000, 64) if quick else (100_000, 128)
    rows = []
    for model in ("barge", "crane"):
        for scheme in () if jonswap_only else ("euler_maruyama", "heun", "rk4"):
            c = Case(model, scheme, "white", n, steps)
            # new and old interleaved (best_times): a core the shared machine loses for a
            # few seconds then slows both, not only the one timed during the pause
            work = n * steps
            t_new, t_old = best_times((c.new(), c.old()), repeats)
            with threads(1):
                t_new1, t_old1 = best_times((c.new(), c.old()), repeats)
            r_new, r_old, r_new1, r_old1 = (work / t for t in (t_new, t_old, t_new1, t_old1))
            rows.append({"model": model, "scheme": scheme, "noise": "white", "new": r_new,
                         "old": r_old, "ratio_old": r_new / r_old, "new_1_thread": r_new1,
                         "old_1_thread": r_old1, "ratio_old_1_thread": r_new1 / r_old1})
    for model in ("barge", "crane"):
        for scheme in ("heun", "rk4"):
            nj = n // 4
            white = Case(model, scheme, "white", nj, steps)
            jons = Case(model, scheme, "jonswap", nj, steps)
            pair = (white.new(), jons.new())
            t_w, t_j = best_times(pair, repeats)
            with threads(1):
                t_w1, t_j1 = best_times(pair, repeats)
            if jonswap_only:  # the old JONSWAP kernel takes minutes: left out
                r_jold = math.nan
            else:
                r_jold = jons.rate(jons.old(), 1) if quick else jons.rate(jons.old(), repeats)
            r_j = nj * steps / t_j
            rows.append({"model": model, "scheme": scheme, "noise": "jonswap", "new": r_j,
                         "old": r_jold, "ratio_old": r_j / r_jold, "white_new": nj * steps / t_w,
                         "cost_vs_white": t_j / t_w, "cost_vs_white_1_thread": t_j1 / t_w1,
                         "harmonics": jons.sim.forcing.n_harmonics})
    return rows


# --- peers ------------------------------------------------------------------------------------
C_SOURCE = r"""
#include <math.h>
#include <stdint.h>
/* The barge Heun step of offshore_gym with white noise, written plainly in C: per-path
   xoshiro256+ and Box-Muller normals, paths in the inner loop. */
static inline uint64_t rotl(uint64_t x, int k) { return (x << k) | (x >> (64 - k)); }
static inline double next_u(uint64_t *s) {
    uint64_t r = s[0] + s[3], t = s[1] << 17;
    s[2] ^= s[0]; s[3] ^= s[1]; s[1] ^= s[2]; s[0] ^= s[3]; s[2] ^= t; s[3] = rotl(s[3], 45);
    return ((r >> 11) + 0.5) * 0x1.0p-53;
}
static inline double accel(double x, double v, double f, const double *p) {
    /* p: m, D, bx, c1, c2, c3 */
    return (-p[1] * fabs(v) * v - p[2] * v - p[3] * x - p[4] * x * fabs(x) - p[5] * x * x * x
            + f) / p[0];
}
void heun(double *x, double *v, uint64_t *rng, double *spare, int n, int steps, double dt,
          const double *table, const double *p, double scale) {
    const int B = 256;
    #pragma omp parallel for schedule(static)
    for (int lo = 0; lo < n; lo += B) {
        int hi = lo + B < n ? lo + B : n;
        for (int k = 0; k < steps; k++) {
            double f0 = table[2 * k], f2 = table[2 * k + 2];
            for (int i = lo; i < hi; i++) {
                double g;
                if (spare[i] == spare[i]) { g = spare[i]; spare[i] = NAN; }
                else {
                    double u1 = next_u(rng + 4 * i), u2 = next_u(rng + 4 * i);
                    double r = sqrt(-2.0 * log(u1));
                    g = r * cos(6.283185307179586 * u2);
                    spare[i] = r * sin(6.283185307179586 * u2);
                }
                double s = scale * g, xi = x[i], vi = v[i];
                double a1 = accel(xi, vi, f0 + s, p);
                double xp = xi + dt * vi, vp = vi + dt * a1;
                double a2 = accel(xp, vp, f2 + s, p);
                x[i] = xi + 0.5 * dt * (vi + vp);
                v[i] = vi + 0.5 * dt * (a1 + a2);
            }
        }
    }
}
"""


def build_c(tmp: Path):
    gcc = shutil.which("gcc")
    if gcc is None:
        return None, "gcc not found"
    src, lib = tmp / "heun.c", tmp / "heun.so"
    src.write_text(C_SOURCE)
    cmd = [gcc, "-O3", "-march=native", "-fopenmp", "-shared", "-fPIC", str(src), "-o",
           str(lib), "-lm"]
    res = subprocess.run(cmd, capture_output=True, text=True)
    if res.returncode:
        return None, res.stderr.strip()[:200]
    return ctypes.CDLL(str(lib)), " ".join(cmd[:4])


def c_rate(lib, sim: Simulator, n: int, steps: int, repeats: int) -> float:
    from offshore_gym.integrators import _harmonic_table

    pr = sim.params
    p = np.array([pr.surge_mass, pr.drag_factor, pr.radiation_damping, pr.c1, pr.c2, pr.c3])
    table = _harmonic_table(0.0, 0, sim.dt, steps, sim._w)
    rng = np.random.default_rng(0).integers(1, 2**63, size=4 * n, dtype=np.uint64)
    spare = np.full(n, np.nan)
    dptr = ctypes.POINTER(ctypes.c_double)
    lib.heun.argtypes = [dptr, dptr, ctypes.POINTER(ctypes.c_uint64), dptr, ctypes.c_int,
                         ctypes.c_int, ctypes.c_double, dptr, dptr, ctypes.c_double]

    def call():
        x, v = np.ones(n), np.zeros(n)
        lib.heun(x.ctypes.data_as(dptr), v.ctypes.data_as(dptr),
                 rng.ctypes.data_as(ctypes.POINTER(ctypes.c_uint64)), spare.ctypes.data_as(dptr),
                 n, steps, sim.dt, table.ctypes.data_as(dptr), p.ctypes.data_as(dptr),
                 sim._w[5] / math.sqrt(sim.dt))

    return n * steps / best_time(call, repeats)


@njit(parallel=True, cache=True)
def naive_heun(x, v, steps, dt, table, p, scale):
    """A naive numba kernel: prange over paths, numba's normals, one path at a time."""
    for i in prange(x.shape[0]):
        xi, vi = x[i], v[i]
        for k in range(steps):
            s = scale * np.random.standard_normal()  # noqa: NPY002  (numba: per-thread state)
            a1 = (-p[1] * abs(vi) * vi - p[2] * vi - p[3] * xi - p[4] * xi * abs(xi)
                  - p[5] * xi ** 3 + table[2 * k] + s) / p[0]
            xp, vp = xi + dt * vi, vi + dt * a1
            a2 = (-p[1] * abs(vp) * vp - p[2] * vp - p[3] * xp - p[4] * xp * abs(xp)
                  - p[5] * xp ** 3 + table[2 * k + 2] + s) / p[0]
            xi, vi = xi + 0.5 * dt * (vi + vp), vi + 0.5 * dt * (a1 + a2)
        x[i], v[i] = xi, vi


def numpy_heun(sim: Simulator, n: int, steps: int, rng: np.random.Generator) -> None:
    """The same Heun step NumPy-vectorized over paths (one array operation per term)."""
    pr = sim.params
    x, v, dt = np.ones(n), np.zeros(n), sim.dt
    scale = sim._w[5] / math.sqrt(dt)
    om, a, kr, ki, mean = sim._w[1], sim._w[0], sim._w[2], sim._w[3], sim._w[4]

    def acc(x, v, f):
        return (-pr.drag_factor * np.abs(v) * v - pr.radiation_damping * v - pr.c1 * x
                - pr.c2 * x * np.abs(x) - pr.c3 * x**3 + f) / pr.surge_mass

    for k in range(steps):
        t0, t1 = k * dt, (k + 1) * dt
        f0 = a * (kr * math.cos(om * t0) + ki * math.sin(om * t0)) + mean
        f2 = a * (kr * math.cos(om * t1) + ki * math.sin(om * t1)) + mean
        s = scale * rng.standard_normal(n)
        a1 = acc(x, v, f0 + s)
        xp, vp = x + dt * v, v + dt * a1
        a2 = acc(xp, vp, f2 + s)
        x, v = x + 0.5 * dt * (v + vp), v + 0.5 * dt * (a1 + a2)


def bench_peers(quick: bool, repeats: int) -> dict:
    n, steps = (20_000, 64) if quick else (100_000, 128)
    case = Case("barge", "heun", "white", n, steps)
    sim = case.sim
    out: dict = {"paths": n, "steps": steps}
    out["project"] = case.rate(case.new(), repeats)
    with threads(1):
        out["project_1_thread"] = case.rate(case.new(), repeats)
    from offshore_gym.integrators import _harmonic_table

    table = _harmonic_table(0.0, 0, sim.dt, steps, sim._w)
    pr = sim.params
    p = np.array([pr.surge_mass, pr.drag_factor, pr.radiation_damping, pr.c1, pr.c2, pr.c3])
    scale = sim._w[5] / math.sqrt(sim.dt)
    out["naive_numba"] = n * steps / best_time(
        lambda: naive_heun(np.ones(n), np.zeros(n), steps, sim.dt, table, p, scale), repeats)
    rng = np.random.default_rng(0)
    n_np = 8 if quick else 32
    out["numpy"] = n * n_np / best_time(lambda: numpy_heun(sim, n, n_np, rng), repeats)
    with tempfile.TemporaryDirectory() as tmp:
        lib, how = build_c(Path(tmp))
        out["c_build"] = how
        if lib is not None:
            out["c_reference"] = c_rate(lib, sim, n, steps, repeats)
    try:
        import sdeint
    except ImportError:  # the "bench" extra
        sdeint = None
    if sdeint is not None:
        f, g = _sdeint_problem(sim)
        n_sde = 200 if quick else 1000
        tspan = np.linspace(0.0, n_sde * sim.dt, n_sde + 1)
        gen = np.random.default_rng(1)
        out["sdeint_itoEuler_one_path"] = n_sde / best_time(
            lambda: sdeint.itoEuler(f, g, np.array([1.0, 0.0]), tspan, generator=gen), 1)
    for k in ("naive_numba", "numpy", "c_reference", "sdeint_itoEuler_one_path"):
        if k in out and isinstance(out[k], float) and math.isfinite(out[k]):
            out[f"ratio_{k}"] = out["project"] / out[k]
    return out


def _sdeint_problem(sim: Simulator):
    pr, w = sim.params, sim._w
    eps = w[5]

    def f(y, t):
        fw = w[0] * (w[2] * math.cos(w[1] * t) + w[3] * math.sin(w[1] * t)) + w[4]
        a = (-pr.drag_factor * abs(y[1]) * y[1] - pr.radiation_damping * y[1] - pr.c1 * y[0]
             - pr.c2 * y[0] * abs(y[0]) - pr.c3 * y[0] ** 3 + fw) / pr.surge_mass
        return np.array([y[1], a])

    def g(y, t):
        return np.array([[0.0], [eps / pr.surge_mass]])

    return f, g


# --- call sizes and environments, idle and loaded -------------------------------------------------
CALL_SIZES = ((64, 8), (1024, 8), (4096, 8), (16384, 8), (100_000, 16))


def bench_calls(repeats: int, loaded: bool) -> list[dict]:
    rows = []
    for n, steps in CALL_SIZES:
        c = Case("crane", "rk4", "white", n, steps)
        fn = c.new()
        reps = max(repeats, 200 if n * steps < 10**5 else repeats)
        row = {"paths": n, "steps": steps}
        with threads(1):
            row["idle_1_thread_s"] = best_time(fn, reps)
        row["idle_s"] = best_time(fn, reps)
        if loaded:
            with competing_process():
                row["loaded_s"] = best_time(fn, reps)
            row["loaded_vs_idle_1_thread"] = row["loaded_s"] / row["idle_1_thread_s"]
        rows.append(row)
    return rows


def bench_cutoff(repeats: int) -> list[dict]:
    """Serial against parallel build per call size: where the parallel build starts to pay."""
    from offshore_gym.integrators import kernel

    rows = []
    for model, scheme in (("barge", "heun"), ("crane", "rk4")):
        for n in (1024, 4096, 8192, 16384):
            c = Case(model, scheme, "white", n, 8)
            m = 1 if c.crane else 0
            ser, par = (kernel(m, c.sim.scheme.code, 1, flag) for flag in (False, True))

            def call(fn, c=c):
                args = list(c._args(c.z0.copy()))
                del args[7]
                return lambda: fn(*args)

            t_s, t_p = best_time(call(ser), 3 * repeats), best_time(call(par), 3 * repeats)
            rows.append({"model": model, "scheme": scheme, "path_steps": n * 8,
                         "serial_s": t_s, "parallel_s": t_p, "speedup": t_s / t_p})
    return rows


def bench_vector_envs(quick: bool, repeats: int, loaded: bool) -> list[dict]:
    import gymnasium as gym

    rows = []
    for num_envs in (64, 1024):
        try:
            envs = gym.make_vec("OffshoreCrane-v0", num_envs=num_envs,
                                vectorization_mode="vector_entry_point")
        except Exception as exc:  # the env is being restructured
            rows.append({"num_envs": num_envs, "error": f"{type(exc).__name__}: {exc}"})
            continue
        envs.reset(seed=0)
        acts = [envs.action_space.sample() for _ in range(16)]
        n = max(50, (2000 if quick else 20000) // num_envs * 8)

        def loop(envs=envs, acts=acts, n=n):
            for k in range(n):
                envs.step(acts[k % 16])

        row = {"num_envs": num_envs, "idle": num_envs * n / best_time(loop, repeats)}
        if loaded:
            with competing_process():
                row["loaded"] = num_envs * n / best_time(loop, repeats)
        envs.close()
        rows.append(row)
    return rows


def bench_loaded_kernels(quick: bool, repeats: int) -> list[dict]:
    n, steps = (20_000, 64) if quick else (100_000, 128)
    rows = []
    with competing_process():
        for model, scheme in (("barge", "heun"), ("barge", "rk4"), ("crane", "rk4")):
            c = Case(model, scheme, "white", n, steps)
            r_new, r_old = c.rate(c.new(), repeats), c.rate(c.old(), repeats)
            rows.append({"model": model, "scheme": scheme, "new": r_new, "old": r_old,
                         "ratio_old": r_new / r_old})
    return rows


# --- report -----------------------------------------------------------------------------------
def fmt(x: float) -> str:
    if not isinstance(x, float) or not math.isfinite(x):
        return "n/a"
    for unit, div in (("G", 1e9), ("M", 1e6), ("k", 1e3)):
        if abs(x) >= div:
            return f"{x / div:.3g} {unit}"
    return f"{x:.3g}"


#: new / old kernel ratios issue 16 asks for (white noise, every thread)
OLD_RATIO_TARGETS = {("barge", "heun"): 2.0, ("barge", "rk4"): 2.5,
                     ("crane", "euler_maruyama"): 1.5, ("crane", "heun"): 1.5,
                     ("crane", "rk4"): 1.5}


def print_report(r: dict) -> None:
    print(f"offshore-gym core benchmark ({r['machine']})")
    print("\n1. kernels, path-steps/s: new (split) vs old (tests/core/_reference_kernels.py)")
    for k in r["kernels"]:
        if k["noise"] == "white":
            target = OLD_RATIO_TARGETS.get((k["model"], k["scheme"]))
            goal = f"  (target >= {target})" if target else ""
            print(f"  {k['model']:5} {k['scheme']:14} new {fmt(k['new']):>8}  old "
                  f"{fmt(k['old']):>8}  x{k['ratio_old']:.2f}   1 thread: new "
                  f"{fmt(k['new_1_thread']):>8} old {fmt(k['old_1_thread']):>8} "
                  f"x{k['ratio_old_1_thread']:.2f}{goal}")
        else:
            old = (f" old {fmt(k['old']):>8} x{k['ratio_old']:.1f}"
                   if math.isfinite(k["old"]) else "")
            print(f"  {k['model']:5} {k['scheme']:14} JONSWAP ({k['harmonics']} harmonics) "
                  f"new {fmt(k['new']):>8}{old}; "
                  f"cost vs white noise x{k['cost_vs_white']:.2f}, 1 thread "
                  f"x{k['cost_vs_white_1_thread']:.2f} (target <= 2)")
    p = r.get("peers")
    if p:
        print(f"\n2. barge Heun peers ({p['paths']} paths x {p['steps']} steps), path-steps/s")
        print(f"  project {fmt(p['project'])} (1 thread {fmt(p['project_1_thread'])})")
        for k, label in (("c_reference", "C xoshiro256+/Box-Muller"),
                         ("naive_numba", "naive numba prange"), ("numpy", "NumPy vectorized"),
                         ("sdeint_itoEuler_one_path", "sdeint itoEuler (one path)")):
            if k in p:
                print(f"  {label:28} {fmt(p[k]):>8}   project / it = x{p[f'ratio_{k}']:.2f}")
        if "c_reference" not in p:
            print(f"  C reference not built: {p.get('c_build')}")
    if r.get("calls"):
        print("\n3. one crane RK4 kernel call, time [us]: idle 1 thread | idle | loaded")
        for c in r["calls"]:
            ld = c.get("loaded_s", math.nan)
            print(f"  N={c['paths']:6d} x {c['steps']:2d}: {c['idle_1_thread_s'] * 1e6:9.1f} | "
                  f"{c['idle_s'] * 1e6:9.1f} | {ld * 1e6:9.1f}   loaded / idle 1 thread "
                  f"x{c.get('loaded_vs_idle_1_thread', math.nan):.2f} (target <= 1.5)")
    if r.get("cutoff"):
        from offshore_gym.parallel import serial_work

        print(f"\n3b. serial vs parallel build per call (cut-off in use: {serial_work()} "
              "path-steps)")
        for c in r["cutoff"]:
            print(f"  {c['model']:5} {c['scheme']:5} {c['path_steps']:7d} path-steps: serial "
                  f"{c['serial_s'] * 1e6:8.1f} us, parallel {c['parallel_s'] * 1e6:8.1f} us, "
                  f"x{c['speedup']:.2f}")
    if r.get("vector_envs"):
        print("\n4. OffshoreCrane-v0 vector env, env-steps/s: idle | loaded (target: loaded "
              ">= 0.8 M at 64 and at 1024 envs)")
        for v in r["vector_envs"]:
            if "error" in v:
                print(f"  num_envs={v['num_envs']}: {v['error']}")
            else:
                print(f"  num_envs={v['num_envs']:5d}: {fmt(v['idle']):>8} | "
                      f"{fmt(v.get('loaded', math.nan)):>8}")
    if r.get("loaded_kernels"):
        print("\n5. kernels under a competing CPU-bound process, path-steps/s")
        for k in r["loaded_kernels"]:
            print(f"  {k['model']:5} {k['scheme']:5} new {fmt(k['new']):>8} old "
                  f"{fmt(k['old']):>8} x{k['ratio_old']:.2f}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="small sizes (~2-3 min)")
    ap.add_argument("--json", action="store_true", help="print the results as JSON")
    ap.add_argument("--no-load", action="store_true", help="skip the loaded measurements")
    ap.add_argument("--no-envs", action="store_true", help="skip the vector environments")
    ap.add_argument("--repeats", type=int, default=None, help="timed repetitions (best of)")
    ap.add_argument("--only", choices=("jonswap",), default=None,
                    help="only the JONSWAP rows of the kernel table (JONSWAP vs white noise)")
    args = ap.parse_args(argv)
    repeats = args.repeats or (3 if args.quick else 5)
    from offshore_gym.parallel import threading_layer

    layer = threading_layer()
    result = {
        "machine": f"{platform.machine()}, {os.cpu_count()} cpus, {numba.get_num_threads()} "
                   f"numba threads ({layer} layer, OMP_WAIT_POLICY="
                   f"{os.environ.get('OMP_WAIT_POLICY')}), numba {numba.__version__}",
        "kernels": bench_kernels(args.quick, repeats, jonswap_only=args.only == "jonswap"),
    }
    if args.only is None:
        result["peers"] = bench_peers(args.quick, repeats)
        result["calls"] = bench_calls(repeats, not args.no_load)
        result["cutoff"] = bench_cutoff(repeats)
    if args.only is None and not args.no_envs:
        result["vector_envs"] = bench_vector_envs(args.quick, repeats, not args.no_load)
    if args.only is None and not args.no_load:
        result["loaded_kernels"] = bench_loaded_kernels(args.quick, repeats)
    if args.json:
        print(json.dumps(result, indent=2, allow_nan=True))
    else:
        print_report(result)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
