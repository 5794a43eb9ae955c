"""Cost per state of the closed-loop LSL risk (issue 12's target: <= 1 ms in batches of 256).

Four cases: the Irregular (JONSWAP, order-4 sea filter) and LimitedTagline (white noise)
suite tasks, each with its tuned LQR+ff (:class:`analysis.risk.closed_loop.LinearFeedback`,
the one-call horizon of the numba kernel) and its shipped PPO s2 (the analytic MLP Jacobian,
linearized per control step).  States: 256 from an LQR+ff rollout
(:func:`analysis.risk.calibration.held_out_observations`, 5 envs, seed 424242, every 5th step
after 100), horizon 30 s.

Timing: every case is called on its batch in turns within each of ``--rounds`` rounds, so
that a change of the machine's speed hits all of them alike; medians of wall and process CPU
time per state.  The reference measured in the same run is the NumPy implementation of the
same equations (``ClosedLoopLSL(kernel=False)``, fewer rounds: it is slow); the script prints
the kernel's speed-up over it and the risks' largest difference (float rounding only).

The kernel runs its parallel build when numba has more than one thread (``ClosedLoopLSL(
parallel=None)``, the same bits): ``NUMBA_NUM_THREADS=1`` measures one core, the default all
of them (torch is held at one thread, :func:`offshore_gym.parallel.set_torch_threads`).  The
CPU column is the process's, summed over its threads.

Usage: ``python benchmarks/bench_closed_loop_cost.py [--rounds 12] [--batch 256] [--json]``.
"""

from __future__ import annotations

import argparse
import json
import time

import gymnasium
import numpy as np

import offshore_gym  # noqa: F401 (registers the ids)
from agents.learners.closed_loop_risk import torch_policy_of
from agents.learners.residual import base_controller
from analysis.risk.calibration import held_out_observations
from analysis.risk.closed_loop import ClosedLoopLSL, LinearFeedback
from offshore_gym.envs.tasks import get_task
from offshore_gym.parallel import set_torch_threads
from offshore_gym.validators import check_int


def cases(batch: int) -> dict[str, tuple[ClosedLoopLSL, ClosedLoopLSL, np.ndarray]]:
    """name -> (kernel estimator, NumPy reference estimator, observations)."""
    from stable_baselines3 import PPO

    out = {}
    for task in ("Irregular", "LimitedTagline"):
        env_id = get_task(task).id
        env = gymnasium.make(env_id)
        ctrl = base_controller(env_id, "lqr_ff")[0]
        obs = held_out_observations(env_id, {"lqr_ff": ctrl}, n_envs=5, n_steps=400, every=5,
                                    skip=100, seed=424242)["lqr_ff"][:batch]
        lin = LinearFeedback(ctrl.K, ctrl.K_w if ctrl.feedforward else None)
        ppo = torch_policy_of(PPO.load(f"agents/policies/ppo_{task}_s2.zip", device="cpu"),
                              analytic=True)
        for name, pol in (("LQR+ff", lin), ("PPO s2", ppo)):
            fast = ClosedLoopLSL(env, pol, 30.0)
            ref = ClosedLoopLSL(env, pol, 30.0, kernel=False)
            fast(obs)  # compile / load the build the timed calls use (serial or parallel)
            out[f"{task} {name}"] = (fast, ref, obs)
    return out


def timed(fn: object, obs: np.ndarray) -> tuple[float, float]:
    c0, w0 = time.process_time(), time.perf_counter()
    fn(obs)
    n = obs.shape[0]
    return (time.perf_counter() - w0) / n, (time.process_time() - c0) / n


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=12)
    ap.add_argument("--ref-rounds", type=int, default=3)
    ap.add_argument("--batch", type=int, default=256)
    ap.add_argument("--json", action="store_true", help="print the results as JSON")
    args = ap.parse_args()
    rounds = check_int("rounds", args.rounds, 1)
    ref_rounds = check_int("ref_rounds", args.ref_rounds, 1)
    batch = check_int("batch", args.batch, 1)
    set_torch_threads(1)  # numba's pool first: its start would reset torch's count
    todo = cases(batch)
    wall: dict[str, list[float]] = {k: [] for k in todo}
    cpu: dict[str, list[float]] = {k: [] for k in todo}
    for _ in range(rounds):
        for k, (fast, _, obs) in todo.items():
            w, c = timed(fast, obs)
            wall[k].append(w)
            cpu[k].append(c)
    ref_wall: dict[str, list[float]] = {k: [] for k in todo}
    diff = {}
    for r in range(ref_rounds):
        for k, (fast, ref, obs) in todo.items():
            ref_wall[k].append(timed(ref, obs)[0])
            if r == 0:
                diff[k] = float(np.max(np.abs(fast(obs) - ref(obs))))
    rows = {}
    for k in todo:
        w = np.array(wall[k])
        rows[k] = {"wall_ms_median": 1e3 * float(np.median(w)), "wall_ms_min": 1e3 * float(w.min()),
                   "wall_ms_max": 1e3 * float(w.max()),
                   "cpu_ms_median": 1e3 * float(np.median(cpu[k])),
                   "numpy_reference_wall_ms_median": 1e3 * float(np.median(ref_wall[k])),
                   "speedup_vs_numpy": float(np.median(ref_wall[k]) / np.median(w)),
                   "max_abs_risk_difference": diff[k]}
    load = open("/proc/loadavg").read().split()[:3]
    if args.json:
        import numba

        print(json.dumps({"batch": batch, "rounds": rounds, "load": load,
                          "numba_threads": numba.get_num_threads(), "cases": rows}, indent=1))
        return
    import numba

    print(f"closed-loop LSL, batch {batch}, {rounds} interleaved rounds, numba threads "
          f"{numba.get_num_threads()}, load {' '.join(load)}")
    for k, v in rows.items():
        print(f"{k:24s} {v['wall_ms_median']:.3f} ms/state (min {v['wall_ms_min']:.3f}, max "
              f"{v['wall_ms_max']:.3f}; cpu {v['cpu_ms_median']:.3f})  "
              f"x{v['speedup_vs_numpy']:.1f} vs NumPy "
              f"{v['numpy_reference_wall_ms_median']:.3f} ms  "
              f"|dp| {v['max_abs_risk_difference']:.1e}  target <= 1 ms: "
              f"{'met' if v['wall_ms_median'] <= 1.0 else 'MISSED'}")


if __name__ == "__main__":
    main()
