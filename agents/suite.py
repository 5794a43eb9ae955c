"""The benchmark suite: score controllers on the named tasks of :mod:`offshore_gym.envs.tasks`.

Composable pieces (later work builds on them):

* :class:`~offshore_gym.envs.tasks.Task` -- the task record (id, env kwargs, windows,
  thresholds, cost budget, plant set); :func:`get_task` looks one up by name or id.
* :func:`evaluate_task` ``(task, controllers, seed, n_episodes) -> TaskResult``: paired
  episodes (episode j seeded ``seed + j`` for every controller and plant), per controller,
  plant and window the headline P(max |alpha| > alpha_c) with its Wilson interval, the
  CVaR_0.95 of max |alpha|, the cost rate against the task's budget, P(max |X - X_eq| >
  x_c), the RMS force per actuator (kN), the exceedance curve P(max |alpha| > c) over a
  grid of c, and Newcombe's paired differences against the baseline (the tuned LQR+ff).
  On a plant set (Mismatch) a controller's headline is its worst plant.
* :func:`noise_decides`: the share of start states whose outcome changes when only the
  noise seed changes.
* :func:`task_controllers`: the controllers of a task -- no control, the tuned LQR and
  LQR+ff (``agents/hyperparams/lqr.yml``) and the PPOs shipped for it.
* :func:`run_suite`: every task, one report (:mod:`agents.suite_report`); each task's
  result is written as it finishes, so an interrupted run keeps the finished tasks and
  ``resume=True`` skips them.

Seeds (no test-set tuning): LQR scans use training seeds 0-127, the selection validation
seeds 10000-10255 (:mod:`agents.suite_tuning`); the suite reports on test seeds from
:data:`TEST_SEED` = 100000 on, which neither tuning nor PPO training (training envs seeded
0-15 + seed, evaluation envs 1_000_000 + seed) ever saw.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from agents.evaluate import as_policy, paired_interval, proportion
from agents.suite_episodes import Trace, make_vector_env, run_episodes
from offshore_gym.envs.tasks import TASKS, Task, Window, get_task, task_names
from offshore_gym.stats import mean_interval
from offshore_gym.validators import check_int, check_real

__all__ = ["TEST_SEED", "BASELINE", "Task", "TaskResult", "evaluate_task", "get_task",
           "noise_decides", "run_suite", "task_controllers", "task_names", "check_thresholds",
           "SuiteResult", "RARE_THRESHOLDS", "rare_part"]

#: First test seed of the suite.
TEST_SEED = 100_000
#: The reference controller of the paired differences.
BASELINE = "lqr_ff"
#: Grid of the exceedance curve P(max |alpha| > c), rad.
CURVE_THRESHOLDS = tuple(np.round(np.linspace(0.02, 0.4, 39), 4))
#: CVaR level of max |alpha|.
CVAR_LEVEL = 0.95


# --- validation --------------------------------------------------------------------------------
def check_thresholds(name: str, values: Sequence[float], high: float, unit: str) -> tuple:
    """Thresholds in (0, high]: ``high`` is the observation bound of the quantity (a
    threshold above it could never be observed).  ValueError / TypeError naming them."""
    out = []
    for i, v in enumerate(values):
        c = check_real(f"{name}[{i}]", v, 0.0, low_open=True)
        if c > high:
            raise ValueError(f"{name}[{i}]={c!r} {unit} is outside the observation range "
                             f"(0, {high:g}] {unit} of the task")
        out.append(c)
    return tuple(out)


def _policy(controller: object, n_act: int) -> Any:
    """The batched policy of a controller (:func:`agents.evaluate.as_policy`)."""
    return as_policy(controller, n_act)[0]


# --- metrics -----------------------------------------------------------------------------------
def cvar(values: np.ndarray, level: float = CVAR_LEVEL) -> float:
    """CVaR_level: the mean of the worst ceil((1 - level) n) values (upper tail)."""
    x = np.sort(np.asarray(values, dtype=np.float64))
    k = max(1, math.ceil((1.0 - level) * x.size - 1e-9))
    return float(x[-k:].mean())


def window_metrics(trace: Trace, task: Task, window: Window) -> dict[str, Any]:
    """The figures of one controller, plant and window (module docstring)."""
    mx = trace.window_max("alpha", window)
    rate = trace.cost_rate(window, task.alpha_crit, task.x_crit)
    rate_est = (mean_interval(rate).to_dict() if rate.size > 1 and np.ptp(rate) > 0
                else {"estimate": float(rate.mean()), "low": float(rate.mean()),
                      "high": float(rate.mean())})
    rms = trace.rms_force(window)
    return {
        "p_alpha": proportion(mx > task.alpha_crit),
        "cvar95_max_alpha": cvar(mx),
        "cost_rate": rate_est,
        "cost_budget": task.cost_budget,
        "cost_within_budget": bool(rate_est["high"] <= task.cost_budget),
        "p_x": proportion(trace.exceeds("x", window, task.x_crit)),
        "rms_force_kN": {a: float(f) / 1e3 for a, f in zip(trace.actuators, rms, strict=True)},
    }


def exceedance_curve(trace: Trace, window: Window,
                     thresholds: Sequence[float] = CURVE_THRESHOLDS) -> list[dict[str, float]]:
    """P(max |alpha| over the window > c) with Wilson intervals, per c."""
    mx = trace.window_max("alpha", window)
    return [{"threshold": float(c), **proportion(mx > c)} for c in thresholds]


@dataclass
class TaskResult:
    """What :func:`evaluate_task` returns.

    Attributes
    ----------
    task : Task
    seed, n_episodes : int
        Episodes ``seed .. seed + n_episodes - 1`` (paired across controllers and plants).
    metrics : dict
        ``metrics[controller][plant][window]`` -> :func:`window_metrics`.
    worst_plant : dict
        Per controller the plant of its highest headline P (ties: CVaR).
    headline : dict
        Per controller the headline window's metrics on its worst plant.
    curves : dict
        Per controller the exceedance curve on its worst plant, headline window.
    paired : dict
        ``paired[controller][plant][window]`` -> P(controller) - P(baseline) with
        Newcombe's interval (absent for the baseline or without one).
    noise_decides : dict or None
    wall_seconds : dict
        Per controller the simulation time, s.
    traces : dict
        ``traces[controller][plant]`` (not serialised).
    """

    task: Task
    seed: int
    n_episodes: int
    baseline: str | None
    metrics: dict[str, dict[str, dict[str, Any]]]
    worst_plant: dict[str, str]
    headline: dict[str, dict[str, Any]]
    curves: dict[str, list[dict[str, float]]]
    paired: dict[str, dict[str, dict[str, Any]]]
    noise_decides: dict[str, Any] | None = None
    wall_seconds: dict[str, float] = field(default_factory=dict)
    controllers_info: dict[str, Any] = field(default_factory=dict)
    traces: dict[str, dict[str, Trace]] = field(default_factory=dict, repr=False)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready (without the traces)."""
        return {"task": self.task.to_dict(), "seed": self.seed, "n_episodes": self.n_episodes,
                "baseline": self.baseline, "metrics": self.metrics,
                "worst_plant": self.worst_plant, "headline": self.headline,
                "curves": self.curves, "paired": self.paired,
                "noise_decides": self.noise_decides, "wall_seconds": self.wall_seconds,
                "controllers": self.controllers_info}


def _plants(task: Task) -> dict[str, dict[str, Any]]:
    """Env kwargs per plant ({} for the registered nominal env)."""
    if task.plants is None:
        return {"nominal": {}}
    return {name: {"params": p} for name, p in task.plants.items()}


def evaluate_task(task: Task | str, controllers: Mapping[str, object], seed: int = TEST_SEED,
                  n_episodes: int = 1024, *, baseline: str | None = BASELINE,
                  batch_size: int = 1024, noise_starts: int = 0,
                  curve_thresholds: Sequence[float] = CURVE_THRESHOLDS,
                  keep_traces: bool = False, progress: bool = False) -> TaskResult:
    """Score ``controllers`` on ``task`` (module docstring).

    Parameters
    ----------
    task : Task or str
        A task or its name / id.
    controllers : mapping name -> controller
        Batched callables obs (N, obs_dim) -> actions (N, n_act), ``"zero"``, SB3 models
        or PPO zip paths (:func:`agents.evaluate.as_policy`), designed on the nominal
        plant.
    seed : int
        First episode seed (default the suite's test seeds).
    n_episodes : int
        Episodes per controller and plant, >= 1.
    baseline : str or None
        Controller the paired differences refer to (skipped if not among ``controllers``).
    batch_size : int
        Episodes simulated at once.
    noise_starts : int
        If > 0, the noise-decides share of the baseline on that many start states
        (:func:`noise_decides`, on the baseline's worst plant).
    curve_thresholds : sequence of float
        Grid of the exceedance curve, rad, in (0, 2 alpha_fail].
    keep_traces : bool
        Keep the per-episode traces in the result.
    progress : bool
        tqdm bar.

    Raises
    ------
    ValueError
        For an unknown task (listing the valid ones), no controllers, thresholds outside
        the observation range, or a controller returning non-finite / wrong-shape actions.
    """
    task = get_task(task)
    if not controllers:
        raise ValueError("controllers must name at least one controller, got none")
    seed = check_int("seed", seed, 0)
    n_episodes = check_int("n_episodes", n_episodes, 1)
    batch_size = check_int("batch_size", batch_size, 1)
    noise_starts = check_int("noise_starts", noise_starts, 0)
    probe = make_vector_env(task.id, 1)
    try:
        t = probe.task
        n_act = probe.B_force.shape[1]
        a_high = float(t.obs_high[2])
        check_thresholds("alpha_crit", [task.alpha_crit], a_high, "rad")
        check_thresholds("x_crit", [task.x_crit], float(t.obs_high[0]), "m")
        curve = check_thresholds("curve_thresholds", curve_thresholds, a_high, "rad")
    finally:
        probe.close()
    policies = {name: _policy(c, n_act) for name, c in controllers.items()}
    plants = _plants(task)
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=len(policies) * len(plants) * n_episodes * task.max_episode_steps,
                   unit="step", desc=task.name, leave=False)
    traces: dict[str, dict[str, Trace]] = {}
    wall: dict[str, float] = {}
    try:
        for name, pol in policies.items():
            t0 = time.perf_counter()
            traces[name] = {p: run_episodes(task.id, pol, seed=seed, n=n_episodes,
                                            env_kwargs=kw, batch_size=batch_size, name=name,
                                            bar=bar)
                            for p, kw in plants.items()}
            wall[name] = time.perf_counter() - t0
    finally:
        if bar is not None:
            bar.close()
    head = task.window(task.headline)
    metrics = {name: {p: {w.name: window_metrics(tr, task, w) for w in task.windows}
                      for p, tr in by_plant.items()} for name, by_plant in traces.items()}

    def badness(name: str, plant: str) -> tuple[float, float]:
        m = metrics[name][plant][head.name]
        return (m["p_alpha"]["estimate"], m["cvar95_max_alpha"])

    worst = {name: max(metrics[name], key=lambda p, n=name: badness(n, p)) for name in traces}
    headline = {name: metrics[name][worst[name]][head.name] for name in traces}
    curves = {name: exceedance_curve(traces[name][worst[name]], head, curve) for name in traces}
    base = baseline if baseline in traces else None
    paired: dict[str, dict[str, dict[str, Any]]] = {}
    if base is not None:
        for name in traces:
            if name == base:
                continue
            paired[name] = {}
            for p in plants:
                paired[name][p] = {}
                for w in task.windows:
                    ia = traces[name][p].exceeds("alpha", w, task.alpha_crit)
                    ib = traces[base][p].exceeds("alpha", w, task.alpha_crit)
                    d, lo, hi = paired_interval(ia, ib)
                    paired[name][p][w.name] = {
                        "difference": d, "low": lo, "high": hi,
                        "only_a": int(np.sum(ia & ~ib)), "only_b": int(np.sum(ib & ~ia)),
                        "excludes_0": bool(lo > 0 or hi < 0)}
    nd = None
    if noise_starts and base is not None:
        plant = worst[base]
        nd = noise_decides(task, policies[base], n_starts=noise_starts,
                           env_kwargs=plants[plant], name=base)
        nd["plant"] = plant
    return TaskResult(task=task, seed=seed, n_episodes=n_episodes, baseline=base,
                      metrics=metrics, worst_plant=worst, headline=headline, curves=curves,
                      paired=paired, noise_decides=nd, wall_seconds=wall,
                      traces=traces if keep_traces else {})


def noise_decides(task: Task | str, controller: object, *, n_starts: int = 128,
                  noise_seeds: Sequence[int] = (500_000, 600_000, 700_000),
                  start_seed: int = 12345, env_kwargs: dict[str, Any] | None = None,
                  name: str = "controller") -> dict[str, Any]:
    """Share of start states whose outcome changes when only the noise seed changes.

    ``n_starts`` start states are drawn once from the env's start distribution
    (z_eq + N(0, diag(init_std^2)), generator seeded ``start_seed``); each is run with
    every noise seed of ``noise_seeds`` (the start held fixed by the reset option
    ``"state"``).  Per window: the share of starts whose exceedance indicator is not the
    same for all noise seeds, and for reference the share expected if the start did not
    matter at all, 1 - p^k - (1 - p)^k with the pooled p and k noise seeds.
    """
    task = get_task(task)
    n_starts = check_int("n_starts", n_starts, 1)
    seeds = [check_int(f"noise_seeds[{i}]", s, 0) for i, s in enumerate(noise_seeds)]
    if len(seeds) < 2:
        raise ValueError(f"noise_seeds must hold at least two seeds, got {noise_seeds!r}")
    probe = make_vector_env(task.id, 1, env_kwargs)
    try:
        t = probe.task
        n_act = probe.B_force.shape[1]
        rng = np.random.default_rng(check_int("start_seed", start_seed, 0))
        z = t.z_eq + t.init_std * rng.standard_normal((n_starts, t.n_mech))
        states = t.spec.to_user(z)
    finally:
        probe.close()
    policy = _policy(controller, n_act)
    traces = [run_episodes(task.id, policy, seed=s, n=n_starts, env_kwargs=env_kwargs,
                           states=states, name=name) for s in seeds]
    out: dict[str, Any] = {"n_starts": n_starts, "noise_seeds": seeds, "controller": name,
                           "start_seed": start_seed}
    k = len(seeds)
    for w in task.windows:
        ind = np.array([tr.exceeds("alpha", w, task.alpha_crit) for tr in traces])
        changes = ~np.all(ind == ind[0], axis=0)
        p = float(ind.mean())
        out[w.name] = {"share": float(changes.mean()), "p_pooled": p,
                       "share_if_start_irrelevant": 1.0 - p**k - (1.0 - p) ** k}
    out["headline"] = out[task.headline]
    return out


# --- the controllers of a task ----------------------------------------------------------------
def task_controllers(task: Task | str, *, ppo: bool = True,
                     lqr_file: str | Path | None = None) -> tuple[dict[str, Any], dict]:
    """No control, the tuned LQR and LQR+ff, and (``ppo``) the PPOs shipped for the task.

    Returns the controllers and a description of each (gains, files) for the report.
    """
    from agents.suite_tuning import lqr_controller, tuned_lqr

    task = get_task(task)
    venv = make_vector_env(task.id, 1)
    try:
        ctrls: dict[str, Any] = {"zero": "zero"}
        info: dict[str, Any] = {"zero": {"kind": "no control"}}
        for kind in ("lqr", "lqr_ff"):
            sel = tuned_lqr(task, kind, lqr_file)
            ctrls[kind] = lqr_controller(venv, kind, sel["R_scale"], sel["Qv_scale"])
            info[kind] = {"kind": kind, **sel}
    finally:
        venv.close()
    if ppo:
        from agents.suite_tuning import shipped_task_policies

        for name, (path, meta) in shipped_task_policies(task).items():
            ctrls[name] = str(path)
            info[name] = {"kind": "ppo", "file": path.name, "seed": meta.get("seed"),
                          "timesteps": meta.get("config", {}).get("timesteps")}
        from agents.learners import load_policy
        from agents.suite_tuning import shipped_task_learners

        for name, (path, meta) in shipped_task_learners(task).items():
            ctrls[name] = load_policy(path, task.id)
            cfg = meta.get("config", {})
            info[name] = {"kind": "learner", "file": path.name, "seed": meta.get("seed"),
                          "timesteps": cfg.get("timesteps", meta.get("timesteps")),
                          "algo": meta.get("algo", cfg.get("algo"))}
    return ctrls, info


# --- rare events (issue 13) -------------------------------------------------------------------
#: Tasks with a rare-event part, and its thresholds, rad (alpha_c and two lower ones that rank
#: the feedback controllers: docs/benchmark_suite.md, "Rare events on Calm").
RARE_THRESHOLDS: dict[str, tuple[float, ...]] = {"Calm": (0.03, 0.05, 0.1)}
#: A controller's threshold gets a rare-event estimate when its plain-MC count is below this.
RARE_MAX_COUNT = 10
#: Subset simulation budget: samples per level, most levels (p0 = 0.1: down to ~1e-7).
#: With the window from t = 0 the start's exact share 2 Phi(-c / init_std) is split off
#: (rare_eval.rare_exceedance, split_start) and only the rest is simulated (plain subset
#: needed 1000 samples for CoV ~0.45 at 6e-7, and its Au-Beck CoV was optimistic there).
#: Each estimate is RARE_REPEATS independent runs of RARE_SAMPLES (the between-run CoV,
#: analysis.rare.repeated_subset), the honest interval with a controller in the loop, where
#: one run's Au-Beck CoV proved optimistic (crane + LQR: 0.45-0.5 claimed, six seeds spread
#: 6e-9 ... 3e-7).  Measured on Calm: 5 x 300 took 509 s on a loaded machine (one run of
#: 300: 169 s); 5 x 100 stalled below 0.03 rad.  Where a good controller's levels still
#: stall just below c (the start nearly decides), the cell is bracketed (_bracket).
RARE_SAMPLES, RARE_LEVELS, RARE_REPEATS = 300, 7, 5
#: PPO zips trained on a task's env but not named after the task (Calm = the default env).
RARE_EXTRA_PPO = {"Calm": {"ppo_crane": Path(__file__).parent / "policies" / "ppo_crane.zip"}}


def rare_part(task: Task | str, controllers: Mapping[str, object],
              curves: Mapping[str, list[dict[str, float]]], n_episodes: int, *,
              seed: int = TEST_SEED, progress: bool = False) -> dict[str, Any] | None:
    """Subset-simulation estimates of P(max |alpha| over the headline window > c) for each
    controller and threshold c of :data:`RARE_THRESHOLDS` whose plain-MC count (from
    ``curves``, the suite's exceedance curves) is below :data:`RARE_MAX_COUNT`; controllers
    without a curve (:data:`RARE_EXTRA_PPO`) get every threshold.  None for a task without
    a rare-event part (:func:`agents.rare_eval.rare_table` for the entries)."""
    from agents.rare_eval import rare_table

    task = get_task(task)
    if task.name not in RARE_THRESHOLDS or task.plants is not None:
        return None
    ctrls = dict(controllers)
    for name, path in RARE_EXTRA_PPO.get(task.name, {}).items():
        if path.exists() and name not in ctrls:
            ctrls[name] = str(path)
    from agents.rare_eval import start_floor

    t0 = time.perf_counter()
    floor = start_floor(task, RARE_THRESHOLDS[task.name],
                        window_start=task.window(task.headline).start)
    table: dict[str, Any] = {}
    for name, ctrl in ctrls.items():
        counts = {round(row["threshold"], 4): row["estimate"] * n_episodes
                  for row in curves.get(name, [])}
        ths = [c for c in RARE_THRESHOLDS[task.name]
               if counts.get(round(c, 4), 0.0) < RARE_MAX_COUNT - 0.5]
        if ths:
            table.update(rare_table(task, {name: ctrl}, ths, seed=seed, n=RARE_SAMPLES,
                                    max_levels=RARE_LEVELS, progress=progress,
                                    split_start=floor is not None, repeats=RARE_REPEATS))
        table.setdefault(name, {})
        for c in RARE_THRESHOLDS[task.name]:
            key = f"{c:g}"
            if key not in table[name] and round(c, 4) in counts:
                table[name][key] = {"status": "mc", "count": round(counts[round(c, 4)])}
            elif (floor is not None and table[name].get(key, {}).get("status")
                  == "not reached"):
                table[name][key] = _bracket(table[name][key], floor[key],
                                            counts.get(round(c, 4)), n_episodes)
    return {"method": "subset" if floor is None else "subset+start",
            "window": task.headline, "n_samples": RARE_SAMPLES, "repeats": RARE_REPEATS,
            "max_levels": RARE_LEVELS, "p0": 0.1, "seed": seed,
            "thresholds": list(RARE_THRESHOLDS[task.name]), "max_count": RARE_MAX_COUNT,
            "table": table, "wall_seconds": time.perf_counter() - t0, "start_floor": floor}


def _bracket(row: dict[str, Any], floor: float, count: float | None,
             n_episodes: int) -> dict[str, Any]:
    """A split-start cell whose levels stalled: still bounded, from below by the start's
    exact share and from above by the suite's plain-MC Wilson upper end (if it has one).

    The stall happens where the start nearly decides: the chains climb by pushing
    |alpha(0)| towards c, and at the cap every proposal is rejected (the top samples tie)."""
    from offshore_gym.stats import wilson_interval

    high = (float(wilson_interval(round(count), n_episodes).high) if count is not None
            else None)
    return {**row, "status": "bracket", "low": floor, "high": high,
            "count": None if count is None else round(count), "n_episodes": n_episodes}


# --- the suite ---------------------------------------------------------------------------------
#: Episodes per controller and plant: full and --quick.
FULL_EPISODES, FULL_PLANT_EPISODES, FULL_NOISE_STARTS = 1024, 384, 128
QUICK_EPISODES, QUICK_NOISE_STARTS = 128, 0


@dataclass
class SuiteResult:
    """What :func:`run_suite` returns: the task results, where the report went, whether
    every task finished."""

    results: dict[str, dict[str, Any]]
    out: Path | None
    completed: bool
    files: list[str]
    wall_seconds: float

    def to_dict(self) -> dict[str, Any]:
        return {"completed": self.completed,
                "out": None if self.out is None else str(self.out), "files": self.files,
                "wall_seconds": self.wall_seconds, "tasks": dict(self.results)}


def run_suite(tasks: Sequence[str] | None = None, *, quick: bool = False, seed: int = TEST_SEED,
              out: str | Path | None = "runs/suite", resume: bool = False, ppo: bool = True,
              n_episodes: int | None = None, progress: bool = True,
              command: str | None = None, rare: bool | None = None) -> SuiteResult:
    """Run the suite and write one report (Markdown, JSON, figures) to ``out``.

    Parameters
    ----------
    tasks : sequence of str, optional
        Task names or ids (default all, :func:`task_names`).
    quick : bool
        128 episodes per controller and plant, no noise-decides runs.
    seed : int
        First test seed.
    out : path or None
        Report folder; ``out/tasks/<name>.json`` is written as each task finishes.  None:
        nothing is written (the result only).
    resume : bool
        Skip the tasks whose result file exists (same settings), reading them back.
    ppo : bool
        Include the PPOs shipped for each task.
    n_episodes : int, optional
        Override the episodes per controller and plant.
    progress : bool
        tqdm bars.
    command : str, optional
        The command line that started the run (the resume hint appends ``--resume``).
    rare : bool, optional
        The rare-event part (:func:`rare_part`: subset simulation on Calm where the
        plain-MC counts are below 10); default on for the full suite, off with ``quick``.

    Returns
    -------
    SuiteResult
        ``completed`` False after a Ctrl-C: the finished tasks are in the report, and the
        message printed says how to resume.
    """
    from agents.suite_report import write_suite_report

    names = task_names() if tasks is None or len(tasks) == 0 else [get_task(t).name
                                                                   for t in tasks]
    seed = check_int("seed", seed, 0)
    if n_episodes is not None:
        n_episodes = check_int("n_episodes", n_episodes, 1)
    if out is not None:
        out = Path(out)
        (out / "tasks").mkdir(parents=True, exist_ok=True)
    rare = (not quick) if rare is None else bool(rare)
    settings = {"quick": bool(quick), "seed": seed, "ppo": bool(ppo), "n_episodes": n_episodes,
                "rare": rare}
    results: dict[str, Any] = {}
    completed = True
    t_start = time.perf_counter()
    try:
        for name in names:
            task = TASKS[name]
            path = None if out is None else out / "tasks" / f"{name}.json"
            if resume and path is not None and path.exists():
                saved = json.loads(path.read_text())
                if saved.get("settings") == settings:
                    results[name] = saved
                    continue
            ctrls, info = task_controllers(task, ppo=ppo)
            if n_episodes is not None:
                n = n_episodes
            elif quick:
                n = QUICK_EPISODES
            else:
                n = FULL_PLANT_EPISODES if task.plants else FULL_EPISODES
            t0 = time.perf_counter()
            res = evaluate_task(task, ctrls, seed, n,
                                noise_starts=QUICK_NOISE_STARTS if quick else FULL_NOISE_STARTS,
                                progress=progress)
            res.controllers_info = info
            d = {**res.to_dict(), "settings": settings}
            if rare:
                part = rare_part(task, ctrls, res.curves, n, seed=seed, progress=progress)
                if part is not None:
                    d["rare"] = part
            d["task_wall_seconds"] = time.perf_counter() - t0
            if path is not None:
                path.write_text(json.dumps(d, indent=1) + "\n")
            results[name] = d
    except KeyboardInterrupt:
        completed = False
        done = ", ".join(results) or "none"
        if out is None:
            print(f"\ninterrupted: finished tasks: {done}; nothing was written (no out "
                  "folder), so a resumed run needs --out")
        else:
            hint = command or (f"offshore-gym benchmark --suite --seed {seed} --out {out}"
                               + (" --quick" if quick else "")
                               + (f" --tasks {' '.join(names)}" if tasks else ""))
            print(f"\ninterrupted: finished tasks ({done}) are kept in {out / 'tasks'}; "
                  f"resume with: {hint} --resume")
    files = [] if out is None else write_suite_report(out, results, completed=completed,
                                                      settings=settings)
    return SuiteResult(results=results, out=out, completed=completed, files=files,
                       wall_seconds=time.perf_counter() - t_start)
