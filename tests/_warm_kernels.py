"""Compile the simulator's kernels into numba's disk cache, in a second process.

On a fresh clone every kernel variant (model x scheme x noise kind x serial/parallel build)
is compiled the first time a test reaches it, one after another, in the pytest process:
most of a cold suite's time on two cores.  ``tests/conftest.py`` starts this script beside
the test session (niced, one thread), so the other core compiles too.  It takes the
variants in about the reverse of the order in which the suite first needs them (the
parallel builds and the filtered and JONSWAP seas first, the env's crane Heun last), so
the two processes rarely compile the same one.  A kernel the tests reach first is compiled
there as before; one already written here is loaded from the cache (numba writes its cache
files atomically).  Nothing here changes a result: the cache holds the code the test
process would have compiled itself.

After the simulator's variants it compiles the other kernels the suite reaches through a
public class (``_OTHER``: the closed-loop LSL's ``closed_loop_run`` and its parallel build,
one signature each for every sea and policy, first needed by ``tests/agents``).

Run directly (``python tests/_warm_kernels.py``) it prints each variant with its time.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np


def _variants() -> list[tuple[int, str, str, bool, bool]]:
    """(model, scheme, noise, parallel, phases as the tests pass them) in warm-up order."""
    out = []
    for parallel in (True, False):
        for noise in ("jonswap", "filtered", "white"):
            for scheme in ("rk4", "euler_maruyama", "heun"):
                for model in (1, 0):
                    out.append((model, scheme, noise, parallel, False))
                    if noise == "jonswap":  # the reference tests pass the raw phases
                        out.append((model, scheme, noise, parallel, True))
    return out


def _warm(model: int, scheme: str, noise: str, parallel: bool, raw_phases: bool) -> None:
    from offshore_gym import BargeParams, CraneParams, Simulator, WaveForcing
    from offshore_gym.integrators import BLOCK, CBLOCK, kernel
    from offshore_gym.rng import path_streams

    if noise == "jonswap":
        forcing = WaveForcing(noise="jonswap", hs=2.0, tp=8.0, n_harmonics=16)
    else:
        forcing = WaveForcing(sigma=0.01, noise=noise)
    sim = Simulator(CraneParams() if model else BargeParams(), forcing, scheme=scheme, dt=0.05)
    n = (CBLOCK if model else BLOCK) + 1
    z = np.zeros((n, sim.n_states))
    phases = sim.phases(np.uint64(1), 0, n)
    if noise == "jonswap" and not raw_phases:
        phases = sim._coefficients(phases)  # what Simulator.advance passes
    fn = kernel(model, sim.scheme.code, sim._w[6], parallel)
    fn(z, 0.0, 0, 1, sim.dt, sim._p, sim._w, path_streams(np.uint64(1), 0, n),
       np.zeros((1, 2)), sim._jfreq, sim._jamp, np.ascontiguousarray(phases),
       np.zeros((0, sim.n_mech)), np.zeros(n, dtype=np.int64))


def _warm_closed_loop() -> None:
    """``analysis.risk.closed_loop_kernels.closed_loop_run`` and its parallel build through
    ClosedLoopLSL (one signature each serves the linear feedback's whole horizon and the
    per-step policies)."""
    import gymnasium

    import offshore_gym  # noqa: F401 (registers the ids)
    from analysis.risk.closed_loop import ClosedLoopLSL, LinearFeedback, policy_observations

    env = gymnasium.make("OffshoreCrane-v0").unwrapped
    task = env.task
    obs = policy_observations(task, task.z_eq[None, :], np.zeros(1))
    for parallel in (False, True):  # the serial and the prange build
        ClosedLoopLSL(env, LinearFeedback(np.zeros((task.n_act, task.n_mech))), 1.0,
                      parallel=parallel)(obs)
    env.close()


#: Kernels other than the simulator's, (name, warm-up), in warm-up order (after those).
_OTHER = (("closed_loop_run", _warm_closed_loop),)


def main() -> int:
    variants = _variants()
    print(f"variants {len(variants) + len(_OTHER)}", flush=True)
    start = time.perf_counter()
    for v in variants:
        t0 = time.perf_counter()
        _warm(*v)
        print(f"{v}: {time.perf_counter() - t0:.1f} s", flush=True)
    for name, warm in _OTHER:  # printed as a tuple too: the session counts lines "(..."
        t0 = time.perf_counter()
        warm()
        print(f"{(name,)}: {time.perf_counter() - t0:.1f} s", flush=True)
    print(f"finished in {time.perf_counter() - start:.1f} s", flush=True)
    return 0


if __name__ == "__main__":
    # the repository before tests/ (whose tests/analysis would shadow the analysis package)
    sys.path[0] = str(Path(__file__).resolve().parents[1])
    sys.exit(main())
