"""Benchmark of the environments: step cost against Pendulum-v1 measured in the same run.

* single env: ``gymnasium.make(id)`` (with its default wrappers) stepping a zero action,
  us per step and the ratio to ``Pendulum-v1`` under the same wrappers (target <= 1);
* native vector env: ``gymnasium.make_vec(id, num_envs=N)`` env-steps per second
  (target >= 1e6 at N = 1024), with the share of the integrator call.

The machine may be shared: the load average is printed beside the timings, and each
figure is the best of ``--repeat`` runs.

    .venv/bin/python benchmarks/bench_envs.py [--num-envs 1024] [--repeat 5]
"""

from __future__ import annotations

import argparse
import os
import time

import gymnasium as gym
import numpy as np

import offshore_gym  # noqa: F401  (registers the ids)


def _best(fn, n: int, repeat: int) -> float:
    for _ in range(max(10, n // 20)):
        fn()
    best = np.inf
    for _ in range(repeat):
        t = time.perf_counter()
        for _ in range(n):
            fn()
        best = min(best, (time.perf_counter() - t) / n)
    return best


def _stepper(env: gym.Env, action: np.ndarray):
    env.reset(seed=0)

    def step() -> None:
        _, _, term, trunc, _ = env.step(action)
        if term or trunc:
            env.reset()

    return step


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--num-envs", type=int, default=1024)
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    print(f"load average {os.getloadavg()[0]:.2f} (1 min), {os.cpu_count()} cpus")
    pend = gym.make("Pendulum-v1")
    t_pend = _best(_stepper(pend, np.zeros(1, np.float32)), 5000, args.repeat)
    print(f"Pendulum-v1 single env: {t_pend * 1e6:.1f} us/step")
    for env_id in ("OffshoreCrane-v0", "OffshoreBarge-v0"):
        env = gym.make(env_id)
        t = _best(_stepper(env, np.zeros(env.action_space.shape, np.float32)), 5000,
                  args.repeat)
        print(f"{env_id} single env: {t * 1e6:.1f} us/step = {t / t_pend:.2f} x Pendulum-v1")
        venv = gym.make_vec(env_id, num_envs=args.num_envs)
        venv.reset(seed=0)
        a = np.zeros(venv.action_space.shape, np.float32)
        t_vec = _best(lambda venv=venv, a=a: venv.step(a), 100, args.repeat)
        t_adv = _best(venv.unwrapped._batch.advance, 100, args.repeat)
        print(f"{env_id} vector env N={args.num_envs}: {args.num_envs / t_vec / 1e6:.2f} M "
              f"env-steps/s ({t_vec * 1e6:.0f} us/step, integrator {t_adv / t_vec:.0%})")
    print(f"load average {os.getloadavg()[0]:.2f} (1 min) at the end")


if __name__ == "__main__":
    main()
