"""Chunks: the unit of work of a campaign, with seeds that do not depend on who runs them.

Every (cell, controller) pair is cut into ``n_chunks`` chunks of ``chunk_size`` episodes.
Chunk k of cell c starts from the seed

.. math::

    s_{c,k} = \\mathrm{SeedSequence}([s, c, k]).\\mathrm{generate\\_state}(1, \\mathrm{uint64})
    \\bmod 2^{63}

(s the campaign seed) and its episodes are seeded s_{c,k} + j, j < chunk_size, the way
:func:`agents.evaluate.evaluate` seeds them.  The controller is not in the key: all
controllers of a cell see the same episodes (common random numbers), which makes the
difference map a *paired* comparison.  A chunk's result is a pure function of (campaign,
cell, controller, chunk), so a campaign gives bitwise the same numbers for any executor,
worker count and completion order; the store concatenates chunks by index.

Seeds overlap between two chunks of one cell with probability about
n_chunks^2 chunk_size / 2^63 (birthday bound): nil for any campaign that fits a cluster.

A rare-event campaign (``method: subset | ams``) has one chunk per (cell, controller),
seeded s_{c,0} like chunk 0 (so its controllers share their random numbers too); the
chunk stores the estimate, not episodes (:data:`RARE_FIELDS`).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np

from agents.campaign.spec import CampaignSpec, Cell

__all__ = ["Task", "FIELDS", "RARE_FIELDS", "RARE_STATUS", "chunk_seed", "tasks",
           "run_chunk"]

#: The per-episode arrays a chunk stores (agents.evaluate.EpisodeData names).
FIELDS: tuple[str, ...] = ("seeds", "length", "terminated", "ret", "max_abs_x",
                           "max_abs_alpha", "max_amplitude", "jump")
#: The arrays of a rare-event chunk: probability = (estimate, low, high), cov, status
#: (an index into RARE_STATUS), level (the last level reached; NaN if none), path_steps,
#: levels, conditional, completed.
RARE_FIELDS: tuple[str, ...] = ("probability", "cov", "status", "level", "path_steps",
                                "levels", "conditional", "completed")
#: agents.rare_eval.describe's statuses (and "not reached": the levels stalled).
RARE_STATUS: tuple[str, ...] = ("estimate", "upper bound", "not reached")


@dataclass(frozen=True, order=True)
class Task:
    """One chunk to compute: (cell index, controller, chunk index), its seed and size."""

    cell: int
    controller: str
    chunk: int
    seed: int
    n_episodes: int

    @property
    def key(self) -> tuple[int, str, int]:
        return (self.cell, self.controller, self.chunk)


def chunk_seed(campaign_seed: int, cell: int, chunk: int) -> int:
    """The first episode seed of chunk ``chunk`` of cell ``cell`` (module docstring)."""
    state = np.random.SeedSequence([campaign_seed, cell, chunk]).generate_state(1, np.uint64)
    return int(state[0]) % (1 << 63)


def tasks(spec: CampaignSpec) -> list[Task]:
    """Every chunk of the campaign, cell by cell, controller by controller, chunk by chunk."""
    out = []
    for cell in spec.cells():
        for controller in spec.controllers:
            for k in range(spec.n_chunks):
                out.append(Task(cell.index, controller, k, chunk_seed(spec.seed, cell.index, k),
                                spec.chunk_episodes(k)))
    return out


@lru_cache(maxsize=8)
def _ppo(path: str) -> Any:
    from stable_baselines3 import PPO

    return PPO.load(path, device="cpu")


def _controller(name: str, env_id: str, kwargs: dict[str, Any]) -> Any:
    """What evaluate() takes for ``name`` at the cell's physics (the LQR is designed for
    the cell's plant and sea; PPO policies are loaded once per process)."""
    from agents import benchmark

    if name == "zero":
        return "zero"
    if name in benchmark.BUILTIN:
        import gymnasium

        from agents.lqr import LQRController

        env = gymnasium.make_vec(env_id, num_envs=1, vectorization_mode="vector_entry_point",
                                 **kwargs)
        try:
            return LQRController.from_env(env, feedforward=name.startswith("lqr_ff"),
                                          sampled=name.endswith("_sampled"))
        finally:
            env.close()
    path = benchmark.shipped_policy(name) if name in benchmark.SHIPPED else name
    if path is None:
        raise ValueError(f"controller {name!r}: the shipped policy is not installed")
    return _ppo(str(path))


def _cell(spec: CampaignSpec, index: int) -> Cell:
    return spec.cells()[index]


def run_chunk(spec: CampaignSpec, task: Task) -> dict[str, np.ndarray]:
    """Simulate one chunk: its per-episode arrays (:data:`FIELDS`), a pure function of
    (spec, task).  Runs on any worker; numba uses ``spec.numba_threads`` threads (results do
    not depend on the count)."""
    import numba

    from agents.evaluate import evaluate
    from offshore_gym.parallel import set_torch_threads

    numba.set_num_threads(min(spec.numba_threads, numba.config.NUMBA_NUM_THREADS))
    set_torch_threads(1)
    kwargs = spec.env_kwargs(_cell(spec, task.cell))
    controller = _controller(task.controller, spec.env_id, kwargs)
    quantity, threshold = spec.event
    if spec.is_rare:
        return _rare_chunk(spec, task, controller, kwargs)
    report = evaluate(
        controller, spec.env_id, n_episodes=task.n_episodes, seed=task.seed,
        horizon_steps=spec.horizon_steps, transient_steps=spec.transient_steps,
        thresholds_alpha=(threshold,) if quantity == "alpha" else (),
        thresholds_x=(threshold,) if quantity == "x" else (),
        batch_size=task.n_episodes, env_kwargs=kwargs)
    ep = report.episodes
    out = {}
    for name in FIELDS:
        value = getattr(ep, name)
        if value is None:  # the barge has no sway
            value = np.full(task.n_episodes, np.nan)
        out[name] = np.ascontiguousarray(value)
    out["limits"] = np.array([report.config["failure_limits"]["x"],
                              report.config["failure_limits"]["alpha"]])
    return out


def _rare_chunk(spec: CampaignSpec, task: Task, controller: Any,
                kwargs: dict[str, Any]) -> dict[str, np.ndarray]:
    """One rare-event estimate (:func:`agents.rare_eval.rare_exceedance`) as arrays."""
    from agents.rare_eval import describe, rare_exceedance
    from agents.suite_episodes import make_vector_env
    from analysis.rare import ThresholdUnreachableError

    quantity, threshold = spec.event
    rare = dict(spec.rare)
    env_kwargs = {**kwargs, "max_episode_steps": spec.horizon_steps}
    venv = make_vector_env(spec.env_id, 1, kwargs)
    try:  # the transient in control intervals -> the window start in s
        start = spec.transient_steps * float(venv.task.control_interval)
    finally:
        venv.close()
    try:
        res = rare_exceedance(spec.env_id, controller, threshold, method=spec.method,
                              seed=task.seed, window_start=start, n=task.n_episodes,
                              p0=rare["p0"], k=rare["k"], max_levels=rare["max_levels"],
                              env_kwargs=env_kwargs, score=quantity,
                              split_start=bool(rare.get("split_start", False)))
    except ThresholdUnreachableError as exc:
        from agents.rare_eval import _stalled_level

        level = _stalled_level(str(exc))
        return {"probability": np.array([np.nan, np.nan, np.nan]), "cov": np.array([np.inf]),
                "status": np.array([RARE_STATUS.index("not reached")]),
                "level": np.array([np.nan if level is None else level]),
                "path_steps": np.array([0]), "levels": np.zeros(0),
                "conditional": np.zeros(0), "completed": np.array([True])}
    row = describe(res, max_levels=rare["max_levels"])
    level = row.get("level")
    return {"probability": np.array([row["estimate"], row["low"], row["high"]]),
            "cov": np.array([res.cov]), "status": np.array([RARE_STATUS.index(row["status"])]),
            "level": np.array([np.nan if level is None else level]),
            "path_steps": np.array([res.path_steps]),
            "levels": np.asarray(res.levels, dtype=np.float64),
            "conditional": np.asarray(res.conditional, dtype=np.float64),
            "completed": np.array([res.completed])}
