"""Throughput of the offshore-gym core and environments, with baselines from the same run.

Usage::

    python benchmarks/bench_core.py [--quick] [--json]

Simulator part: path-steps per second of the batched numba simulator for each model and
scheme at N = 1e5 paths, next to (a) a plain NumPy-vectorized Euler-Maruyama of the same
model and forcing (written below, one array operation per term, Generator normals) and
(b) ``sdeint`` (itoEuler and itoSRI2) on one path of the same problem, scaled per
path-step.  Environment part: single-env ``step()`` through ``gymnasium.make`` next to
Pendulum-v1, and the native vector env's env-steps/s at num_envs = 1, 64, 1024, 4096 next to
Gymnasium's CartPoleVectorEnv.  Targets (project guide): barge Heun >= 70 M path-steps/s,
crane Heun >= 30 M, simulator >= 5x NumPy and >= 300x sdeint.

All ratios are measured in the same run, so they stay meaningful on a loaded machine;
absolute rates are not (the machine's cores may be shared).  Timings take the best of
``repeats`` runs after a warm-up call (numba compilation and caches excluded).
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numba
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from offshore_gym import BargeParams, CraneParams, Simulator, WaveForcing  # noqa: E402

TARGETS = {"barge/heun": 70e6, "crane/heun": 30e6}
RATIO_TARGETS = {"numpy": 5.0, "sdeint": 300.0}


def best_time(fn: Callable[[], object], repeats: int) -> float:
    """Best wall time of ``repeats`` calls of ``fn`` (seconds), after one warm-up call."""
    fn()
    best = math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


# --- the baselines: the same models in plain NumPy ------------------------------------------
def numpy_rates(params, x, al, v, om, force):
    """(X'', alpha'') of Model A (al is None) or B, vectorized over paths."""
    surge = (-params.drag_factor * np.abs(v) * v - params.radiation_damping * v
             - params.c1 * x - params.c2 * x * np.abs(x) - params.c3 * x**3 + force)
    if al is None:
        return surge / params.surge_mass, None
    ml, l, m = params.load_mass, params.rope_length, params.surge_mass
    s, c = np.sin(al), np.cos(al)
    r1 = l * ml * om * om * s + surge
    r2 = -params.gravity * l * ml * s - params.sway_damping * om
    delta = m + ml * s * s
    xdd = (l * r1 - c * r2) / (l * delta)
    add = ((m + ml) * r2 - l * ml * c * r1) / (l * l * ml * delta)
    return xdd, add


def numpy_euler_maruyama(params, forcing: WaveForcing, z0: np.ndarray, dt: float,
                         n_steps: int, rng: np.random.Generator) -> np.ndarray:
    """Plain NumPy-vectorized Euler-Maruyama of the simulator's problem (N paths)."""
    crane = isinstance(params, CraneParams)
    x = z0[:, 0].copy()
    v = z0[:, 2 if crane else 1].copy()
    al = z0[:, 1].copy() if crane else None
    om = z0[:, 3].copy() if crane else None
    amp, omega = forcing.wave_amplitude, forcing.omega
    scale = forcing.epsilon / math.sqrt(dt)
    n = z0.shape[0]
    for k in range(n_steps):
        t = k * dt
        fw = amp * (forcing.k_r * math.cos(omega * t) + forcing.k_i * math.sin(omega * t))
        force = fw + forcing.mean_force + scale * rng.standard_normal(n)
        xdd, add = numpy_rates(params, x, al, v, om, force)
        x += dt * v
        v += dt * xdd
        if crane:
            al += dt * om
            om += dt * add
    return np.column_stack([x, al, v, om]) if crane else np.column_stack([x, v])


def sdeint_problem(params, forcing: WaveForcing):
    """Drift f(y, t) and diffusion G(y, t) of the same SDE for :mod:`sdeint` (one path)."""
    crane = isinstance(params, CraneParams)
    amp, omega, eps = forcing.wave_amplitude, forcing.omega, forcing.epsilon

    def wave(t):
        return amp * (forcing.k_r * math.cos(omega * t) + forcing.k_i * math.sin(omega * t)) + \
            forcing.mean_force

    if not crane:
        def f(y, t):
            xdd, _ = numpy_rates(params, y[0], None, y[1], None, wave(t))
            return np.array([y[1], xdd])

        def g(y, t):
            return np.array([[0.0], [eps / params.surge_mass]])
        return f, g

    def f(y, t):
        xdd, add = numpy_rates(params, y[0], y[1], y[2], y[3], wave(t))
        return np.array([y[2], y[3], xdd, add])

    def g(y, t):
        # the force noise through M^-1(alpha): the first column of the inverse mass matrix
        ml, l, m = params.load_mass, params.rope_length, params.surge_mass
        s, c = math.sin(y[1]), math.cos(y[1])
        delta = m + ml * s * s
        return np.array([[0.0], [0.0], [eps / delta], [-eps * c / (l * delta)]])
    return f, g


# --- the simulator part -----------------------------------------------------------------------
def baselines(params, forcing: WaveForcing, z0: np.ndarray, dt: float, n_paths: int,
              quick: bool, repeats: int) -> dict[str, float]:
    """Path-steps/s of the NumPy Euler-Maruyama (n_paths paths) and of sdeint (one path)."""
    import sdeint

    out = {}
    start = np.tile(z0, (n_paths, 1))
    n_np = 8 if quick else 40
    rng = np.random.default_rng(0)
    t_np = best_time(lambda: numpy_euler_maruyama(params, forcing, start, dt, n_np, rng),
                     repeats)
    out["numpy"] = n_paths * n_np / t_np
    f, g = sdeint_problem(params, forcing)
    n_sde = 200 if quick else 2000
    tspan = np.linspace(0.0, n_sde * dt, n_sde + 1)
    gen = np.random.default_rng(1)
    for method in ("itoEuler", "itoSRI2"):
        fn = getattr(sdeint, method)
        t_sd = best_time(lambda fn=fn: fn(f, g, z0, tspan, generator=gen), max(1, repeats - 1))
        out[method] = n_sde / t_sd
    return out


def bench_simulator(quick: bool, repeats: int) -> list[dict]:
    n_paths = 10_000 if quick else 100_000
    rows = []
    noisy = WaveForcing(sigma=0.01)
    for name, params, z0 in (("barge", BargeParams(), [1.0, 0.0]),
                             ("crane", CraneParams(), [1.0, 0.05, 0.0, 0.0])):
        # Euler needs a smaller step than the default (stability of the light damping); the
        # baselines run at it too (their cost per step does not depend on the step, and at
        # the Heun step an explicit Euler would overflow)
        dt_em = 0.5 * Simulator(params, noisy, dt=0.01, scheme="euler_maruyama").max_stable_dt()
        base = baselines(params, noisy, np.asarray(z0, dtype=float), dt_em, n_paths, quick,
                         repeats)
        for scheme in ("heun", "euler_maruyama", "rk4"):
            forcing = noisy
            dt = dt_em if scheme == "euler_maruyama" else None
            sim = Simulator(params, forcing, dt=dt, scheme=scheme)
            n_steps = (64 if quick else 320)
            start = sim.initial_state(np.asarray(z0), n_paths)
            sim.run(start[:64], n_steps=4, seed=0, record=False)  # compile / load cache
            t_sim = best_time(lambda s=sim, z=start, n=n_steps: s.run(
                z, n_steps=n, seed=1, record=False), repeats)
            rate = n_paths * n_steps / t_sim
            threads = numba.get_num_threads()
            try:  # the same on one thread: the per-core comparison with single-threaded NumPy
                numba.set_num_threads(1)
                t_one = best_time(lambda s=sim, z=start, n=n_steps: s.run(
                    z, n_steps=n, seed=1, record=False), max(1, repeats - 1))
            finally:
                numba.set_num_threads(threads)
            row = {"model": name, "scheme": scheme, "dt": sim.dt, "paths": n_paths,
                   "steps": n_steps, "path_steps_per_s": rate,
                   "path_steps_per_s_1_thread": n_paths * n_steps / t_one}
            row["numpy_em_path_steps_per_s"] = base["numpy"]
            row["baseline_dt"] = dt_em
            row["ratio_numpy"] = rate / base["numpy"]
            row["ratio_numpy_1_thread"] = row["path_steps_per_s_1_thread"] / base["numpy"]
            for method in ("itoEuler", "itoSRI2"):
                row[f"sdeint_{method}_path_steps_per_s"] = base[method]
                row[f"ratio_sdeint_{method}"] = rate / base[method]
            target = TARGETS.get(f"{name}/{scheme}")
            if target is not None:
                row["target_path_steps_per_s"] = target
            rows.append(row)
    return rows


# --- the environment part ---------------------------------------------------------------------
def bench_envs(quick: bool, repeats: int) -> dict:
    import gymnasium as gym

    import offshore_gym  # noqa: F401  (registers the environments)

    out: dict = {"single": [], "vector": []}
    ids = [i for i in ("OffshoreCrane-v0", "OffshoreBarge-v0") if i in gym.registry]
    if not ids:
        out["note"] = "offshore environments are not registered yet: env part skipped"
        return out

    def single_rate(env_id: str, n: int) -> float:
        try:
            env = gym.make(env_id)
        except Exception as exc:  # environment not importable yet
            out.setdefault("errors", {})[env_id] = f"{type(exc).__name__}: {exc}"
            return math.nan
        env.reset(seed=0)
        acts = [env.action_space.sample() for _ in range(64)]

        def loop():
            for k in range(n):
                _, _, term, trunc, _ = env.step(acts[k % 64])
                if term or trunc:
                    env.reset()

        rate = n / best_time(loop, repeats)
        env.close()
        return rate

    n_single = 2000 if quick else 20000
    pend = single_rate("Pendulum-v1", n_single)
    for env_id in ids:
        r = single_rate(env_id, n_single)
        out["single"].append({"env": env_id, "steps_per_s": r, "pendulum_steps_per_s": pend,
                              "ratio_pendulum": r / pend})

    def vector_rate(env_id: str, num_envs: int, n: int) -> float:
        try:
            envs = gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="vector_entry_point")
        except Exception as exc:
            out.setdefault("errors", {})[f"{env_id}[{num_envs}]"] = f"{type(exc).__name__}: {exc}"
            return math.nan
        envs.reset(seed=0)
        acts = [envs.action_space.sample() for _ in range(16)]

        def loop():
            for k in range(n):
                envs.step(acts[k % 16])

        rate = num_envs * n / best_time(loop, repeats)
        envs.close()
        return rate

    sizes = (1, 64, 1024) if quick else (1, 64, 1024, 4096)
    for num_envs in sizes:
        n = max(20, (4000 if quick else 40000) // num_envs)
        cart = vector_rate("CartPole-v1", num_envs, n)
        for env_id in ids:
            r = vector_rate(env_id, num_envs, n)
            threads = numba.get_num_threads()
            try:  # one numba thread: no fork-join per step (which a loaded machine makes slow)
                numba.set_num_threads(1)
                r1 = vector_rate(env_id, num_envs, n)
            finally:
                numba.set_num_threads(threads)
            out["vector"].append({"env": env_id, "num_envs": num_envs, "env_steps_per_s": r,
                                  "env_steps_per_s_1_thread": r1,
                                  "cartpole_env_steps_per_s": cart, "ratio_cartpole": r / cart,
                                  "ratio_cartpole_1_thread": r1 / cart})
    return out


# --- report -----------------------------------------------------------------------------------
def fmt(x: float) -> str:
    if not math.isfinite(x):
        return "n/a"
    for unit, div in (("G", 1e9), ("M", 1e6), ("k", 1e3)):
        if abs(x) >= div:
            return f"{x / div:.3g} {unit}"
    return f"{x:.3g}"


def print_table(result: dict) -> None:
    print(f"offshore-gym core benchmark  ({result['machine']})")
    print("Simulator, path-steps/s (ratios measured in this run)")
    head = (f"{'model':6} {'scheme':15} {'dt [s]':>8} {'simulator':>10} {'1 thread':>9} "
            f"{'target':>7} {'NumPy EM':>9} {'x NumPy':>8} {'(1 thr)':>7} {'sdeint EM':>10} "
            f"{'x sdeint':>9} {'x SRI2':>7}")
    print(head)
    print("-" * len(head))
    for r in result["simulator"]:
        tgt = r.get("target_path_steps_per_s")
        print(f"{r['model']:6} {r['scheme']:15} {r['dt']:8.4g} {fmt(r['path_steps_per_s']):>10} "
              f"{fmt(r['path_steps_per_s_1_thread']):>9} {fmt(tgt) if tgt else '':>7} "
              f"{fmt(r.get('numpy_em_path_steps_per_s', math.nan)):>9} "
              f"{r.get('ratio_numpy', math.nan):8.1f} "
              f"{r.get('ratio_numpy_1_thread', math.nan):7.1f} "
              f"{fmt(r.get('sdeint_itoEuler_path_steps_per_s', math.nan)):>10} "
              f"{r.get('ratio_sdeint_itoEuler', math.nan):9.0f} "
              f"{r.get('ratio_sdeint_itoSRI2', math.nan):7.0f}")
    print("(NumPy and sdeint run Euler-Maruyama / SRI2 at the Euler step of the model; x = "
          "simulator rate / baseline rate.  Absolute rates depend on the machine's load.)")
    env = result.get("envs")
    if env is None:
        return
    print()
    if "note" in env:
        print(f"Environments: {env['note']}")
        return
    print("Single environment through gymnasium.make, steps/s")
    for r in env["single"]:
        print(f"  {r['env']:18} {fmt(r['steps_per_s']):>10}   Pendulum-v1 "
              f"{fmt(r['pendulum_steps_per_s']):>10}   ratio {r['ratio_pendulum']:.2f}")
    print("Native vector environment, env-steps/s")
    for r in env["vector"]:
        print(f"  {r['env']:18} num_envs={r['num_envs']:5d} {fmt(r['env_steps_per_s']):>10}   "
              f"(1 thread {fmt(r['env_steps_per_s_1_thread']):>8})   CartPoleVectorEnv "
              f"{fmt(r['cartpole_env_steps_per_s']):>10}   ratio {r['ratio_cartpole']:.2f} "
              f"(1 thread {r['ratio_cartpole_1_thread']:.2f})")
    for k, v in env.get("errors", {}).items():
        print(f"  note: {k} could not be benchmarked: {v}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="small sizes (smoke run, ~1 min)")
    ap.add_argument("--json", action="store_true", help="print the results as JSON")
    ap.add_argument("--no-envs", action="store_true", help="skip the environment part")
    ap.add_argument("--repeats", type=int, default=None, help="timed repetitions (best of)")
    args = ap.parse_args(argv)
    repeats = args.repeats or (2 if args.quick else 3)
    result = {
        "machine": f"{platform.processor() or platform.machine()}, "
                   f"{numba.get_num_threads()} numba threads, numpy {np.__version__}, "
                   f"numba {numba.__version__}",
        "quick": args.quick,
        "simulator": bench_simulator(args.quick, repeats),
    }
    if not args.no_envs:
        result["envs"] = bench_envs(args.quick, repeats)
    if args.json:
        print(json.dumps(result, indent=2, allow_nan=True))
    else:
        print_table(result)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
