"""Closed-loop risk estimators against Monte Carlo truth on held-out states of a suite task.

Task: ``--task`` (default LimitedTagline: ``OffshoreCrane-v0`` with its 250 kN tagline and
white noise sigma = 0.08, as the README's first calibration; Irregular and Swell: their
registered ids, a JONSWAP sea, for which the closed-loop LSL is run with both orders of its
fitted sea filter, :mod:`analysis.risk.sea_filter`).
Policy: the tuned LQR + feedforward (LimitedTagline: R x 3, velocity weights of Q x 0.1, the
first suite selection; other tasks: :func:`agents.learners.residual.base_controller`, the
selection in lqr.yml; ``--lqr-gains R QV``: those scales), or a PPO zip (``--ppo``).
Event: info["cost"] = 1 at one of the next ceil(h / T_c) control steps, h = ``--horizon``
(default 30 s, a wave group).

Estimators: the closed-loop LSL (:class:`analysis.risk.closed_loop.ClosedLoopLSL`, Rice
and peak forms), the safety critic (:class:`agents.safety_critic.SafetyCritic`) trained on
rollouts of the same policy from other seeds (``--critic-envs 0`` skips it), and today's
uncontrolled estimators: the shipped :class:`analysis.risk.RiskTable` (2 s, default sea) and
:class:`analysis.risk.LSLRiskEstimator` (2 s, the task's sea; white-noise seas only).

Truth: :func:`analysis.risk.closed_loop.closed_loop_monte_carlo`, ``--clones`` clones per
state.  Metrics: Brier score on all states and on the uncertain ones (0.05 < q < 0.95) -- against
a Bernoulli(q) outcome, mean(p^2 - 2 p q + q) as in :mod:`analysis.risk.calibration`, and
its excess over the irreducible mean q (1 - q), i.e. mean (p - q)^2 --,
AUC (label q > 1/2, and on the uncertain states label q > median), cost per state in a
batch of 256 (process CPU time and wall time; the machine is shared), and for the
closed-loop LSL the median CPU per state over 7 interleaved rounds in calls of 256 and
of 16 states.  On a JONSWAP task
the closed-loop LSL's CPU is also given as a ratio to the same policy's LSL on the
white-noise LimitedTagline sea, all timed interleaved (medians of 7 rounds of one batch).

A PPO policy is linearized by the analytic batched MLP Jacobian
(:class:`analysis.risk.closed_loop_mlp.MLPPolicy` over the live torch weights,
:func:`agents.learners.closed_loop_risk.torch_policy_of`); ``--jacobian torch-func`` uses
``torch.func.vmap(jacrev)`` instead (the earlier path, for the cost comparison).

Usage: ``python benchmarks/bench_closed_loop_risk.py --out results/closed_loop_risk``;
``--task Irregular --ppo agents/policies/ppo_Irregular_s2.zip`` for a shipped PPO on the
JONSWAP task.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import gymnasium
import numpy as np

import offshore_gym  # noqa: F401 (registers the ids)
from agents.ppo import observation_scale
from agents.safety_critic import SafetyCritic, rollout_dataset
from analysis.risk import TABLE_PATH, LSLRiskEstimator, RiskTable, auc
from analysis.risk.calibration import held_out_observations, reliability_curve
from analysis.risk.closed_loop import ClosedLoopLSL, LinearFeedback, closed_loop_monte_carlo

# LimitedTagline (offshore_gym/envs/tasks.py): 250 kN tagline, white noise sigma = 0.08
LIMITED = ("OffshoreCrane-v0", {"max_tagline": 2.5e5, "sigma": 0.08})


def cost_per_state(fn: object, obs: np.ndarray, repeat: int) -> dict[str, float]:
    fn(obs[:2])
    batch = obs[:256]
    c0, w0 = time.process_time(), time.perf_counter()
    for _ in range(repeat):
        fn(batch)
    n = repeat * batch.shape[0]
    return {"cpu_s_per_state": (time.process_time() - c0) / n,
            "wall_s_per_state": (time.perf_counter() - w0) / n}


def interleaved_cpu(fns: dict[str, object], obs: np.ndarray, rounds: int = 7,
                    batch: int = 256) -> dict[str, float]:
    """Median CPU seconds per state of each of ``fns`` on the first 256 states, given in
    calls of ``batch`` states (256: one call; 16: sixteen, as the shaping wrappers call it
    with 16 envs), the functions timed in turn within each of ``rounds`` rounds, so that a
    change of the machine's load in between hits all of them alike."""
    states = obs[:256]
    chunks = [states[i:i + batch] for i in range(0, states.shape[0], batch)]
    for fn in fns.values():
        fn(obs[:2])
    times: dict[str, list[float]] = {k: [] for k in fns}
    for _ in range(rounds):
        for k, fn in fns.items():
            c0 = time.process_time()
            for chunk in chunks:
                fn(chunk)
            times[k].append((time.process_time() - c0) / states.shape[0])
    return {k: float(np.median(v)) for k, v in times.items()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--task", default="LimitedTagline",
                    help="suite task name (LimitedTagline, Irregular, Swell, ...)")
    ap.add_argument("--horizon", type=float, default=30.0)
    ap.add_argument("--clones", type=int, default=256)
    ap.add_argument("--held-out-envs", type=int, default=24)
    ap.add_argument("--every", type=int, default=20)
    ap.add_argument("--critic-envs", type=int, default=48)
    ap.add_argument("--ppo", type=Path, default=None,
                    help="an SB3 PPO zip: study its closed loop instead of the LQR+ff's")
    ap.add_argument("--jacobian", choices=("analytic", "torch-func"), default="analytic",
                    help="how an MLP policy is linearized (PPO only)")
    ap.add_argument("--lqr-gains", type=float, nargs=2, default=None,
                    metavar=("R_SCALE", "QV_SCALE"),
                    help="the LQR+ff designed with these scales (agents.suite_tuning."
                         "lqr_controller) instead of the default one, e.g. 5 0.3 for "
                         "LimitedTagline's re-tuned selection")
    ap.add_argument("--out", type=Path, default=Path("results/closed_loop_risk"))
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    if args.task == "LimitedTagline":
        env_id, task_kwargs = LIMITED
    else:
        from offshore_gym.envs.tasks import get_task

        env_id, task_kwargs = get_task(args.task).id, {}
    env = gymnasium.make(env_id, **task_kwargs)
    task = env.unwrapped.task
    jonswap = task.forcing.noise == "jonswap"
    if args.ppo is None:
        from agents.suite_tuning import lqr_controller

        if args.lqr_gains is not None:
            ctrl = lqr_controller(env, "lqr_ff", *args.lqr_gains)
        elif args.task == "LimitedTagline":  # the first suite selection, R x 3, Qv x 0.1
            ctrl = lqr_controller(env, "lqr_ff", 3.0, 0.1)
        else:
            from agents.learners.residual import base_controller

            ctrl = base_controller(env_id, "lqr_ff")[0]
        policy = LinearFeedback(ctrl.K, ctrl.K_w if ctrl.feedforward else None)
        label = "LQR+ff"
    else:
        from stable_baselines3 import PPO

        from agents.learners.closed_loop_risk import torch_policy_of

        policy = ctrl = torch_policy_of(PPO.load(args.ppo, device="cpu"),
                                        analytic=args.jacobian == "analytic")
        label = f"PPO {args.ppo.stem}"

    critic, fit, t_critic = None, None, 0.0
    if args.critic_envs > 0:
        t0 = time.perf_counter()
        data = rollout_dataset(env_id, ctrl, args.horizon, n_envs=args.critic_envs,
                               n_steps=800, seed=1000, **task_kwargs)
        critic = SafetyCritic(observation_scale(task), seed=0)
        fit = critic.fit(data["obs"], data["label"], data["episode"])
        t_critic = time.perf_counter() - t0
        print(f"critic: {fit} ({data['label'].mean():.3f} positive, {t_critic:.0f} s)",
              flush=True)

    obs = held_out_observations(env_id, {"lqr_ff": ctrl}, n_envs=args.held_out_envs,
                                n_steps=800, every=args.every, skip=100, seed=424242,
                                **task_kwargs)["lqr_ff"]
    tag = ("" if args.task == "LimitedTagline" else f"_{args.task}") + (
        "" if args.ppo is None else f"_{args.ppo.stem}")
    truth_file = args.out / f"truth_h{args.horizon:g}_m{args.clones}{tag}.npz"
    if truth_file.is_file() and np.load(truth_file)["obs"].shape == obs.shape:
        q = np.load(truth_file)["q"]
    else:
        t0 = time.perf_counter()
        q, _ = closed_loop_monte_carlo(env, obs, policy, args.horizon, args.clones, seed=7)
        print(f"truth: {obs.shape[0]} states x {args.clones} clones, "
              f"{time.perf_counter() - t0:.0f} s", flush=True)
        np.savez(truth_file, obs=obs, q=q)

    estimators: dict[str, object] = {}
    for order in (4, 2) if jonswap else (4,):
        sfx = f", sea order {order}" if jonswap else ""
        for crossing in ("rice", "peak"):
            estimators[f"closed-loop LSL ({crossing}{sfx})"] = ClosedLoopLSL(
                env, policy, args.horizon, crossing=crossing, sea_order=order)
    if critic is not None:
        estimators["safety critic"] = critic
    estimators["uncontrolled table (shipped, 2 s)"] = RiskTable.load(TABLE_PATH)
    if task.forcing.noise in ("none", "white"):
        estimators["uncontrolled LSL (2 s)"] = LSLRiskEstimator(env)
    unc = (q > 0.05) & (q < 0.95)
    rows = {}
    for name, est in estimators.items():
        pred = np.clip(np.asarray(est(obs), dtype=np.float64), 0.0, 1.0)
        brier = np.mean(pred**2 - 2 * pred * q + q)  # vs a Bernoulli(q) outcome
        brier_unc = np.mean(pred[unc] ** 2 - 2 * pred[unc] * q[unc] + q[unc])
        cost = cost_per_state(est, obs, 1 if "LSL" in name else 50)
        # the part of the Brier score a forecast can remove: BS - mean q (1 - q) = mean (p - q)^2
        excess_unc = float(np.mean((pred[unc] - q[unc]) ** 2))
        rows[name] = {"brier": float(brier), "brier_uncertain": float(brier_unc),
                      "excess_brier_uncertain": excess_unc,
                      "mae_uncertain": float(np.mean(np.abs(pred[unc] - q[unc]))),
                      "auc_q>0.5": auc(pred, q > 0.5),
                      "auc_uncertain_q>median": auc(pred[unc], q[unc] > np.median(q[unc])),
                      "share_pred_uncertain": float(np.mean((pred > 0.05) & (pred < 0.95))),
                      **cost, "pred": pred.tolist()}
        print(f"{name:36s} Brier {brier:.4f} unc {brier_unc:.4f} (excess {excess_unc:.4f}) "
              f"MAE_unc "
              f"{rows[name]['mae_uncertain']:.3f} AUC {rows[name]['auc_q>0.5']:.3f} "
              f"cpu/state {cost['cpu_s_per_state'] * 1e3:.3f} ms wall "
              f"{cost['wall_s_per_state'] * 1e3:.3f} ms", flush=True)
    # the closed-loop LSL's CPU per state in calls of 256 and of 16 states (the shaping
    # wrappers' n_envs), interleaved, medians of 7 rounds
    lsl_names = [k for k in estimators if k.startswith("closed-loop LSL")]
    for b in (256, 16):
        med = interleaved_cpu({k: estimators[k] for k in lsl_names}, obs, batch=b)
        for name, c in med.items():
            rows[name][f"cpu_s_per_state_median_batch{b}"] = c
            print(f"{name:36s} CPU {c * 1e3:.3f} ms per state in calls of {b} states "
                  f"(median of 7 rounds)", flush=True)
    ref_cost = None
    if jonswap:  # CPU against the same policy's LSL on the white-noise LimitedTagline sea,
        # timed interleaved with it (medians of 7 rounds of one batch of 256 each)
        white = gymnasium.make(LIMITED[0], **LIMITED[1])
        lsl = {k: est for k, est in estimators.items() if k.startswith("closed-loop LSL")}
        med = interleaved_cpu({"white": ClosedLoopLSL(white, policy, args.horizon), **lsl}, obs)
        white.close()
        ref_cost = {"cpu_s_per_state_median": med.pop("white"), "rounds": 7, "batch": 256}
        for name, c in med.items():
            rows[name]["cpu_s_per_state_median"] = c
            rows[name]["cpu_ratio_to_white_sea"] = c / ref_cost["cpu_s_per_state_median"]
            print(f"{name:36s} CPU x{rows[name]['cpu_ratio_to_white_sea']:.2f} of the "
                  f"white-noise sea's LSL (medians {c * 1e3:.3f} against "
                  f"{ref_cost['cpu_s_per_state_median'] * 1e3:.3f} ms per state)")
    summary = {"task": args.task, "env_id": env_id, "policy": label,
               "cost_reference_white_sea": ref_cost,
               "horizon": args.horizon, "clones": args.clones,
               "n_states": int(obs.shape[0]),
               "n_uncertain": int(unc.sum()), "truth_mean": float(q.mean()),
               "critic_fit": fit, "critic_seconds": t_critic, "estimators": rows,
               "truth": q.tolist()}
    (args.out / f"closed_loop_risk_h{args.horizon:g}{tag}.json").write_text(
        json.dumps(summary, indent=1))
    print(f"{unc.sum()} uncertain of {obs.shape[0]} states; truth mean {q.mean():.3f}")

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 2, figsize=(10, 4.5))
    for name, row in rows.items():
        pred = np.asarray(row["pred"])
        for k, sel in enumerate((np.ones_like(unc), unc)):
            rc = reliability_curve(pred[sel], q[sel], 10)
            ok = rc["count"] > 0
            ax[k].plot(rc["mean_pred"][ok], rc["mean_obs"][ok], "o-", label=name)
    for k, title in enumerate(("all held-out states", "uncertain states (0.05 < q < 0.95)")):
        ax[k].plot([0, 1], [0, 1], "k:", lw=1)
        ax[k].set(xlabel="forecast probability", ylabel="Monte Carlo truth (bin mean)",
                  title=title)
    ax[0].legend(fontsize=7)
    fig.suptitle(f"Closed-loop risk, {args.task}, {label}, h = {args.horizon:g} s")
    fig.tight_layout()
    fig.savefig(args.out / f"reliability_h{args.horizon:g}{tag}.png", dpi=120)


if __name__ == "__main__":
    main()
