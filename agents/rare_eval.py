"""Rare-event exceedance probabilities of a controller on an environment (issue 13).

:func:`rare_exceedance` is the rare-event sibling of :func:`agents.evaluate.evaluate`:
P(max |alpha| over a window > threshold) of one controller on one environment (a suite
task or any registered crane / barge id), estimated by subset simulation (Au & Beck
2001), adaptive multilevel splitting or plain Monte Carlo (:mod:`analysis.rare`), with
the controller in the loop as a batch policy.  ``evaluate()`` itself is unchanged: its
episode loop (vector env, terminations, jump counts) has no place for a method switch.

The path is the environment's: its plant, sea, actuators (``B_force``), control interval,
substeps and scheme; the horizon is the episode (``max_episode_steps`` control
intervals), the score is the running max of |alpha| (crane) or |X - X_eq| (barge) over
the control instants from the window's start on.  The start is the environment's:
z_eq + N(0, diag(init_std^2)) (kernel order), its standard normals the first inputs of
a path (subset simulation moves them like the noise).  Differences from the env, by
design: an episode the env terminates at the failure limit is continued here (its
running max has already passed alpha_c < alpha_fail, so the event is the same); the
observation is not clipped to the observation bounds (the bounds lie at twice the
failure limits).

:func:`rare_table` runs a set of controllers at several thresholds and words what a
budget cannot resolve (:func:`describe`).
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from agents.evaluate import as_policy
from offshore_gym.validators import check_choice, check_int, check_real

__all__ = ["METHODS", "StartProblem", "rare_exceedance", "rare_table", "describe",
           "env_problem", "start_floor"]

#: The estimators (:mod:`analysis.rare`).
METHODS = ("subset", "ams", "mc")
#: An estimate with a larger CoV is flagged "unresolved" (:func:`fmt`).
RESOLVED_COV = 0.5


class StartProblem:
    """A :class:`~analysis.rare.problems.SeaProblem` with the env's random start.

    The start of a path is z_eq + init_std * u_0 (kernel order, u_0 ~ N(0, I_n_mech));
    for subset simulation u_0 is the first ``n_mech`` entries of the input vector, for
    Monte Carlo and splitting it is drawn from ``seed`` (one Generator, paths in order).
    Everything else is delegated to the wrapped problem.

    ``start_cap`` (None: off) zeroes the score of every path whose start already has
    |c(z(0))| > start_cap: subset simulation then estimates P(score > b, |c(z(0))| <= b),
    the part of P(score > b) the start alone does not decide (:func:`rare_exceedance`,
    ``split_start``).
    """

    def __init__(self, sea: Any, init_std: np.ndarray, seed: int) -> None:
        self.sea = sea
        self.start_cap: float | None = None
        self.init_std = np.asarray(init_std, dtype=np.float64)
        self.n_mech = self.init_std.size
        self.dim = sea.dim + self.n_mech
        self._gen = np.random.default_rng(np.random.SeedSequence([int(seed), 13]))

    def __getattr__(self, name: str) -> Any:
        return getattr(self.sea, name)

    def _starts(self, u0: np.ndarray) -> np.ndarray:
        z = self.sea.initial_states(u0.shape[0])
        z[:, : self.n_mech] += u0 * self.init_std
        return z

    def initial_states(self, n: int) -> np.ndarray:
        return self._starts(self._gen.standard_normal((n, self.n_mech)))

    def scores_given(self, u: np.ndarray) -> np.ndarray:
        sea = self.sea
        u = np.asarray(u, dtype=np.float64)
        noise, phases = sea.split_normals(u[:, self.n_mech:])
        z = self._starts(u[:, : self.n_mech])
        started_above = None
        if self.start_cap is not None:
            started_above = np.abs(z[:, sea._col] - sea._ref) > self.start_cap
        m = sea.coordinate(z, 0)
        for k in range(sea.n_control):
            sl = np.ascontiguousarray(noise[:, k * sea.n_sub:(k + 1) * sea.n_sub])
            sea.advance_given(z, k, sl, phases)
            np.maximum(m, sea.coordinate(z, k + 1), out=m)
        if started_above is not None:
            m[started_above] = 0.0
        return m


def _checked_policy(policy: Any, n_act: int) -> Any:
    """``policy`` with its actions checked: finite, (N, n_act) -- else ValueError."""

    def checked(obs: np.ndarray) -> np.ndarray:
        a = np.asarray(policy(obs), dtype=np.float64).reshape(obs.shape[0], -1)
        if a.shape[1] != n_act:
            raise ValueError(f"controller must return actions of shape (N, {n_act}), got "
                             f"{a.shape}")
        if not np.all(np.isfinite(a)):
            bad = int(np.flatnonzero(~np.all(np.isfinite(a), axis=1))[0])
            raise ValueError(f"controller returned a non-finite action {a[bad].tolist()} for "
                             f"the observation {obs[bad].tolist()}")
        return a

    return checked


def _batch_actor(controller: object, trust_pickle: bool) -> Any:
    """The deterministic actor of an SB3 policy (a zip path or a loaded policy) called on a
    batch directly: ``policy._predict`` under ``no_grad``, clipped to the action box --
    what ``predict(obs, deterministic=True)`` returns, without its per-call conversions
    (measured 0.2 ms against 0.9 ms per call on a batch of 100; equal actions:
    tests/agents/test_rare_eval.py).  None for anything else (:func:`as_policy` then)."""
    import os

    if isinstance(controller, (str, os.PathLike)) and os.path.isfile(os.fspath(controller)):
        from agents.loading import load_policy

        controller = load_policy(os.fspath(controller), trust_pickle=trust_pickle)
    policy = getattr(controller, "policy", controller)  # an SB3 model or its policy
    space = getattr(policy, "action_space", None)
    if not hasattr(policy, "_predict") or getattr(policy, "squash_output", True) or \
            not hasattr(space, "low"):
        return None
    import torch

    low, high = np.asarray(space.low, np.float64), np.asarray(space.high, np.float64)

    def actor(obs: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            a = policy._predict(torch.as_tensor(obs, dtype=torch.float32), deterministic=True)
        return np.clip(a.numpy().astype(np.float64), low, high)

    return actor


def env_problem(env: Any, controller: object = "zero", *, window_start: float = 0.0,
                env_kwargs: Mapping[str, Any] | None = None, seed: int = 0,
                trust_pickle: bool = False, score: str = "auto") -> StartProblem:
    """The rare-event problem of a controller on a registered env id or suite task.

    Parameters
    ----------
    env : str or Task
        A suite task (object, name or id) or a registered env id (``OffshoreCrane-v0``).
    controller : object
        Anything :func:`agents.evaluate.as_policy` accepts ("zero", a PPO zip path, an SB3
        model, a batched callable obs -> action).
    window_start : float
        Time, s, before which the score does not count.
    env_kwargs : mapping, optional
        EnvConfig fields passed to the env (a plant of a plant set, ...).
    seed : int
        Seed of the start states of Monte Carlo and splitting.
    score : {"auto", "alpha", "x"}
        The coordinate (:class:`~analysis.rare.problems.SeaProblem`): auto is |alpha| for
        the crane, |X - X_eq| for the barge.
    """
    from agents.suite_episodes import make_vector_env
    from analysis.rare import SeaProblem

    env_id = env.id if hasattr(env, "id") else str(env)
    venv = make_vector_env(env_id, 1, dict(env_kwargs or {}))
    try:
        t = venv.task
        horizon_steps = getattr(venv, "max_episode_steps", None) or venv.spec.max_episode_steps
        if horizon_steps is None:
            raise ValueError(f"env={env_id!r} has no episode length (max_episode_steps)")
        horizon_steps = int(horizon_steps)
        n_act = t.n_act
        raw = _batch_actor(controller, trust_pickle)
        if raw is None:
            raw, _ = as_policy(controller, n_act, trust_pickle=trust_pickle)
        policy = None if controller is None or (isinstance(controller, str)
                                                and controller == "zero") \
            else _checked_policy(raw, n_act)
        sea = SeaProblem(t.params, t.forcing, horizon=horizon_steps * t.control_interval,
                         policy=policy, b_force=np.array(t.B_force),
                         control_interval=t.control_interval, substeps=t.substeps,
                         skip=window_start, scheme=t.scheme, score=score)
        return StartProblem(sea, t.init_std, seed)
    finally:
        venv.close()


def rare_exceedance(env: Any, controller: object, threshold: float, *,
                    method: str = "subset", seed: int = 0, window: str | None = None,
                    window_start: float | None = None, n: int = 500, p0: float = 0.1,
                    k: int | None = None, max_levels: int = 20,
                    env_kwargs: Mapping[str, Any] | None = None,
                    trust_pickle: bool = False, lower: Sequence[float] = (),
                    score: str = "auto", split_start: bool = False,
                    repeats: int = 1) -> Any:
    """P(max |alpha| over the window > threshold) of ``controller`` on ``env``.

    Parameters
    ----------
    env : str or Task
        A suite task (name, id or :class:`~offshore_gym.envs.tasks.Task`) or a registered
        env id.
    controller : object
        As :func:`agents.evaluate.as_policy` (a controller returning non-finite actions
        raises ValueError while running).
    threshold : float
        alpha threshold, rad (> 0; barge: |X - X_eq| in m).
    method : {"subset", "ams", "mc"}
        Subset simulation (pCN, Au-Beck CoV), generalized AMS in 10 independent batches
        (between-batch CoV; a start-dominated event, as on Calm, defeats it: the clones
        inherit the start) or plain Monte Carlo (Wilson interval).
    seed : int
        Seeds every draw.
    window : str, optional
        A window of the task (its start is skipped); default the task's headline.
    window_start : float, optional
        The window start in s, overriding ``window`` (for a plain env id; default 0).
    n : int
        Samples per level (subset), particles in all (ams: 10 batches of n // 10,
        :func:`analysis.rare.ams.batch_sizes`) or paths (mc).
    p0 : float
        Subset simulation's conditional probability per level.
    k : int, optional
        AMS particles killed per iteration in all batches (default n // 10).
    max_levels : int
        Subset simulation's most levels: with p0 = 0.1 the smallest probability resolved
        is about 10^-max_levels; past it the result is an upper bound (:func:`describe`).
    env_kwargs : mapping, optional
        EnvConfig fields (e.g. a plant).
    lower : sequence of float
        Subset simulation: lower thresholds estimated from the same run
        (``result.lower``; with ``repeats`` > 1 from each run, combined with the between-run
        CoV); ignored by the other methods.
    score : {"auto", "alpha", "x"}
        The coordinate whose running max is thresholded (auto: alpha for the crane).
    split_start : bool
        Subset simulation, crane, window from t = 0: write P(score > b) = P(|alpha(0)| > b)
        + P(score > b, |alpha(0)| <= b), the first term exact (2 Phi(-b / init_std),
        :func:`start_floor`), the second by subset simulation on the capped score
        (:class:`StartProblem`).  When the start decides most of the probability (a good
        controller on a calm sea) the result's CoV is the remainder's times its share.
        ``lower`` is then ignored.

    Returns
    -------
    analysis.rare.RareResult
        Raises :class:`analysis.rare.ThresholdUnreachableError` when the levels stall
        below the threshold.
    """
    from analysis.rare import (
        monte_carlo,
        multilevel_splitting,
        repeated_subset,
        subset_simulation,
    )
    from analysis.rare.ams import batch_sizes
    from offshore_gym.envs.tasks import TASKS, get_task

    method = check_choice("method", method, METHODS)
    threshold = check_real("threshold", threshold, 0.0, low_open=True)
    seed = check_int("seed", seed, 0)
    n = check_int("n", n, 2)
    repeats = check_int("repeats", repeats, 1)
    if repeats > 1 and method != "subset":
        raise ValueError(f"repeats={repeats} is for method='subset', got method={method!r}")

    def subset(**kw: Any) -> Any:
        # one run (the Au-Beck CoV) or `repeats` independent ones (the between-run CoV,
        # analysis.rare.repeated_subset: one run's CoV is optimistic with a controller in
        # the loop)
        if repeats > 1:
            return repeated_subset(problem, threshold, repeats=repeats, n_samples=n, p0=p0,
                                   max_levels=max_levels, seed=seed, **kw)
        return subset_simulation(problem, threshold, n_samples=n, p0=p0,
                                 max_levels=max_levels, seed=seed, **kw)

    task = None
    if hasattr(env, "headline"):
        task = env
    elif isinstance(env, str) and (env in TASKS or any(t.id == env for t in TASKS.values())):
        task = get_task(env)
    if window_start is None:
        if task is not None:
            start = task.window(window or task.headline).start
        elif window is not None:
            raise ValueError(f"window={window!r} needs a suite task, got env={env!r}")
        else:
            start = 0.0
    else:
        start = check_real("window_start", window_start, 0.0)
    problem = env_problem(task if task is not None else env, controller, window_start=start,
                          env_kwargs=env_kwargs, seed=seed, trust_pickle=trust_pickle,
                          score=score)
    if split_start:
        if method != "subset":
            raise ValueError(f"split_start needs method='subset', got method={method!r}")
        floor = _floor(problem, [threshold])
        if floor is None:
            raise ValueError("split_start needs the crane's alpha score counted from t = 0 "
                             f"(window_start=0), got window_start={start}")
        problem.start_cap = threshold
        return _plus_floor(subset(), floor[f"{threshold:g}"])
    if method == "mc":
        return monte_carlo(problem, threshold, n_paths=n, batch=min(n, 1024), seed=seed)
    if method == "subset":
        return subset(lower=lower)
    # AMS: 10 independent batches (the between-batch CoV), n and k cut among them
    n_b, k_b, r = batch_sizes(n, max(1, n // 10) if k is None else k)
    return multilevel_splitting(problem, threshold, n_particles=n_b, k=k_b, batches=r,
                                seed=seed)


def start_floor(env: Any, thresholds: Sequence[float], *, window_start: float = 0.0,
                env_kwargs: Mapping[str, Any] | None = None) -> dict[str, float] | None:
    """P(|alpha(0)| > c) = 2 Phi(-c / s) of the env's random start (s its alpha standard
    deviation, init_std): a lower bound of P(max |alpha| > c) for every controller when
    the window starts at t = 0 (the score counts alpha(0)); None otherwise or for the
    barge.  On Calm s = 0.01 rad: 2.7e-3 at 0.03, 5.7e-7 at 0.05."""
    prob = env_problem(env, "zero", window_start=window_start, env_kwargs=env_kwargs)
    return _floor(prob, thresholds)


def _floor(prob: StartProblem, thresholds: Sequence[float]) -> dict[str, float] | None:
    if prob.first_scored > 0 or prob.score_name != "alpha":
        return None
    s = float(prob.init_std[prob.sea._col])
    return {f"{c:g}": float(2.0 * _ndtr(-float(c) / s)) for c in thresholds}


def _ndtr(x: float) -> float:
    """The standard normal CDF."""
    from scipy.special import ndtr

    return float(ndtr(x))


def _plus_floor(rest: Any, floor: float) -> Any:
    """floor + the remainder's estimate: the interval shifted by the exact floor, the CoV
    the remainder's standard deviation over the sum (for a remainder of 0, the upper end's
    half-width over 1.96 stands for it)."""
    import dataclasses

    from offshore_gym.stats import Estimate

    e = rest.estimate
    p = floor + e.estimate
    if e.estimate > 0.0 and math.isfinite(rest.cov):
        cov = e.estimate * rest.cov / p
    else:
        cov = (e.high - e.low) / (2.0 * 1.96 * p)
    return dataclasses.replace(rest, method="subset+start",
                               estimate=Estimate(p, floor + e.low, floor + e.high,
                                                 e.confidence),
                               cov=cov, start_floor=floor, remainder=e)


def describe(result: Any, *, max_levels: int) -> dict[str, Any]:
    """A result as the suite reports it: ``status`` and the numbers.

    * ``"estimate"``: the threshold was reached; estimate, interval, CoV;
    * ``"upper bound"``: the last allowed level (``max_levels``) found no sample above the
      threshold; ``high`` is prod(conditional[:-1]) times the Wilson upper bound of 0 of N
      (a bound at the budget's resolution, not a rigorous one) and ``level`` the last
      intermediate level reached;
    * ``"not reached"`` (from :func:`rare_table`): the levels stalled at ``level``.

    With ``split_start`` (a start floor and a simulated rest) a rest of 0 whose bound
    exceeds the floor is an ``"upper bound"`` (floor + the rest's bound); one below the
    floor leaves an ``"estimate"`` fixed by the exact floor.
    """
    d = result.to_dict()
    p = d["probability"]
    positive = p["estimate"] > 0
    if d.get("start_floor") is not None and d["remainder"]["estimate"] == 0.0:
        positive = d["start_floor"] >= d["remainder"]["high"]
    out = {"status": "estimate" if positive else "upper bound",
           "estimate": p["estimate"], "low": p["low"], "high": p["high"], "cov": d["cov"],
           "levels": d["levels"], "n_levels": d["n_levels"], "path_steps": d["path_steps"],
           "completed": d["completed"], "method": d["method"]}
    if out["status"] == "upper bound":
        out["level"] = d["levels"][-2] if len(d["levels"]) > 1 else None
        out["estimate"], out["low"] = 0.0, 0.0
    if d.get("start_floor") is not None:
        out["start_floor"], out["remainder"] = d["start_floor"], d["remainder"]
    return out


def rare_table(env: Any, controllers: Mapping[str, object], thresholds: Sequence[float], *,
               method: str = "subset", seed: int = 0, n: int = 500, max_levels: int = 6,
               window: str | None = None, progress: bool = False,
               split_start: bool = False, repeats: int = 1) -> dict[str, Any]:
    """:func:`rare_exceedance` of every controller at every threshold, as plain types.

    Subset simulation runs once per controller, at the highest threshold, and reads the
    lower ones off the same run (``lower``, Au & Beck's CCDF; the rows say
    ``"from_run"``); if the levels cannot reach the highest, it is reported "not reached"
    and the next lower one is run instead.  Other methods run each threshold, a higher
    threshold being bounded by monotonicity (P(score > c) is non-increasing in c) once a
    lower one's upper end is below the budget's resolution p0^(max_levels - 1).
    ``repeats`` > 1 makes each run R independent ones (the between-run CoV), the lower
    thresholds read off each of them; ``split_start`` (:func:`rare_exceedance`) runs each
    threshold, its score being capped per threshold.

    Returns ``{controller: {str(threshold): describe(...) + {"wall_seconds"}}}``; a
    threshold the levels cannot reach is ``{"status": "not reached", "level": L,
    "message"}``.  A KeyboardInterrupt returns the entries finished.
    """
    method = check_choice("method", method, METHODS)
    ths = sorted(check_real(f"thresholds[{i}]", c, 0.0, low_open=True)
                 for i, c in enumerate(thresholds))
    if not ths:
        raise ValueError("thresholds must hold at least one threshold, got none")
    out: dict[str, Any] = {}
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=len(controllers), desc="rare events", unit="controller",
                   leave=False)
    try:
        for name, ctrl in controllers.items():
            out[name] = {}
            one = method == "subset" and not split_start
            run = _one_run if one else _each_threshold
            kw = {"split_start": True} if split_start else {}
            if repeats > 1:
                kw["repeats"] = repeats
            run(out[name], env, ctrl, ths, method=method, seed=seed, n=n,
                max_levels=max_levels, window=window, **kw)
            if bar is not None:
                bar.update()
    except KeyboardInterrupt:
        pass
    finally:
        if bar is not None:
            bar.close()
    return out


def _run(env: Any, ctrl: object, c: float, lower: Sequence[float], **kw: Any
         ) -> tuple[Any, dict[str, Any]]:
    """One :func:`rare_exceedance` as (result or None, its row)."""
    from analysis.rare import ThresholdUnreachableError

    t0 = time.perf_counter()
    try:
        r = rare_exceedance(env, ctrl, c, lower=lower, **kw)
        row = describe(r, max_levels=kw["max_levels"])
    except ThresholdUnreachableError as exc:
        r, row = None, {"status": "not reached", "level": _stalled_level(str(exc)),
                        "message": str(exc)}
    row["wall_seconds"] = time.perf_counter() - t0
    return r, row


def _one_run(rows: dict[str, Any], env: Any, ctrl: object, ths: list[float],
             **kw: Any) -> None:
    """Subset simulation at the highest reachable threshold; the lower ones from it."""
    todo = list(ths)
    while todo:
        top = todo.pop()
        r, row = _run(env, ctrl, top, todo, **kw)
        rows[f"{top:g}"] = row
        if r is None:
            continue
        for low in r.lower:
            rows[f"{low['threshold']:g}"] = {
                "status": "estimate" if low["estimate"] > 0 else "upper bound",
                "estimate": low["estimate"], "low": low["low"], "high": low["high"],
                "cov": low["cov"], "from_run": top, "path_steps": 0, "wall_seconds": 0.0,
                "method": r.method}
        return


def _each_threshold(rows: dict[str, Any], env: Any, ctrl: object, ths: list[float],
                    **kw: Any) -> None:
    """Every threshold its own run, higher ones bounded by monotonicity."""
    floor = 0.1 ** (kw["max_levels"] - 1)
    bound: tuple[float, float] | None = None
    for c in ths:
        if bound is not None:
            rows[f"{c:g}"] = {"status": "upper bound", "estimate": 0.0, "low": 0.0,
                              "high": bound[1], "cov": math.inf, "from_threshold": bound[0],
                              "path_steps": 0, "wall_seconds": 0.0}
            continue
        _, row = _run(env, ctrl, c, (), **kw)
        if row["status"] != "not reached" and row["high"] < floor:
            bound = (c, row["high"])
        rows[f"{c:g}"] = row


def _stalled_level(message: str) -> float | None:
    """The score level a ThresholdUnreachableError message names ('... score 0.0123 ...')."""
    import re

    m = re.search(r"score (?:of )?([0-9.eE+-]+)", message) or re.search(
        r"level stayed at ([0-9.eE+-]+)", message)
    try:
        return float(m.group(1)) if m else None
    except ValueError:
        return None


def fmt(row: Mapping[str, Any]) -> str:
    """One cell: ``1.2e-04 [6.1e-05, 2.4e-04] CoV 0.35``, ``< 3.1e-07`` or
    ``not reached (levels stall at 0.031)``."""
    if row["status"] == "estimate":
        # CoV > 0.5: the budget does not resolve the probability (the interval spans more
        # than a factor 7, and a subset run's small-sample skew is large)
        flag = " (unresolved: CoV > 0.5)" if row["cov"] > RESOLVED_COV else ""
        rest = ""
        if row.get("remainder") is not None:  # split_start: the simulated part
            r = row["remainder"]
            rest = (f"; rest {r['estimate']:.2g} [{r['low']:.2g}, {r['high']:.2g}]"
                    if r["estimate"] > 0 else f"; rest < {r['high']:.2g}")
        return (f"{row['estimate']:.2g} [{row['low']:.2g}, {row['high']:.2g}] "
                f"CoV {row['cov']:.2f}{rest}{flag}")
    if row["status"] == "upper bound":
        if row.get("from_threshold") is not None:
            return f"< {row['high']:.2g} (<= P(> {row['from_threshold']:g}): not run)"
        lv = row.get("level")
        return f"< {row['high']:.1g}" + ("" if lv is None else f" (levels reached {lv:.3g})")
    lv = row.get("level")
    stall = "" if lv is None else f"levels stall at {lv:.3g}"
    if row["status"] == "bracket":  # agents.suite._bracket
        if row.get("high") is None:
            return f">= {row['low']:.2g} (start alone; {stall or 'levels stall'})"
        return (f"[{row['low']:.2g}, {row['high']:.2g}] (start alone to MC "
                f"{row['count']}/{row['n_episodes']}; {stall or 'levels stall'})")
    return "not reached" + ("" if lv is None else f" ({stall})")

