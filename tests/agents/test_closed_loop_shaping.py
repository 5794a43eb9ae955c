"""Closed-loop risk as reward shaping (issue 12): the potential form telescopes and equals
r + gamma Phi(s') - Phi(s) with Phi = -kappa r_pi from ClosedLoopLSL under the task's fixed
tuned LQR+ff; the penalty form is r - kappa r_pi(s); bad settings raise named errors; a
tiny training run through ``run_training`` records the shaping it used; the JONSWAP task
(Irregular) is shaped through its fitted sea filter, no longer refused."""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest
import yaml

import offshore_gym  # noqa: F401
from agents.learners.closed_loop_risk import (
    FixedPolicyRisk,
    PolicyRisk,
    closed_loop_risk,
)
from agents.learners.residual import base_controller
from agents.shaping import RiskShapingVecEnv
from agents.training import TrainingConfig, risk_shaping_options, run_training
from analysis.risk.closed_loop import ClosedLoopLSL, LinearFeedback
from offshore_gym.envs import SB3VecEnvAdapter

TASK_ID = "OffshoreCraneLimitedTagline-v1"
GAMMA, KAPPA, HORIZON = 0.95, 10.0, 15.0
N_ENVS, STEPS = 2, 40


@pytest.fixture(scope="module")
def lqr_ff():
    ctrl, _ = base_controller(TASK_ID, "lqr_ff")
    return ctrl


@pytest.fixture(scope="module")
def reference(lqr_ff):
    """Phi(obs) = -kappa P from ClosedLoopLSL under LinearFeedback(K, K_w) of the tuned
    LQR+ff, built here independently of closed_loop_risk."""
    env = gym.make(TASK_ID)
    est = ClosedLoopLSL(env.unwrapped.task, LinearFeedback(lqr_ff.K, lqr_ff.K_w), HORIZON)
    env.close()

    def phi(obs: np.ndarray) -> np.ndarray:
        return -KAPPA * est(np.atleast_2d(np.asarray(obs, dtype=np.float64)))

    return phi


def rollout(mode: str, lqr_ff, seed: int = 4):
    """Two truncated episodes of STEPS steps of the shaped SB3 VecEnv; the first 15 steps
    uncontrolled (the sway grows: the risk under LQR+ff is not constant), then LQR+ff."""
    risk = closed_loop_risk(TASK_ID, "lqr_ff", HORIZON)
    adapter = SB3VecEnvAdapter(gym.make_vec(TASK_ID, num_envs=N_ENVS, max_episode_steps=STEPS,
                                            vectorization_mode="vector_entry_point"))
    venv = RiskShapingVecEnv(adapter, risk, kappa=KAPPA, gamma=GAMMA, mode=mode)
    venv.seed(seed)
    obs = venv.reset()
    rec = {"s": [], "s_next": [], "r": [], "r0": [], "f": [], "starts": [obs.copy()], "ends": []}
    for k in range(2 * STEPS):
        act = np.zeros((N_ENVS, 2), np.float32) if k % STEPS < 15 else lqr_ff(obs)
        prev = obs.copy()
        obs, r, dones, infos = venv.step(act)
        nxt = obs.copy()
        if dones.any():
            assert dones.all() and all(i["TimeLimit.truncated"] for i in infos)
            nxt = np.array([i["terminal_observation"] for i in infos])
            rec["ends"].append(nxt)
            rec["starts"].append(obs.copy())
        rec["s"].append(prev)
        rec["s_next"].append(nxt)
        rec["r"].append(r)
        rec["r0"].append([i["reward_unshaped"] for i in infos])
        rec["f"].append([i["shaping"] for i in infos])
    venv.close()
    return {k: np.array(v) for k, v in rec.items()}, risk


@pytest.fixture(scope="module")
def potential_run(lqr_ff):
    return rollout("potential", lqr_ff)


def test_potential_form_telescopes_on_a_rollout(potential_run, reference):
    rec, risk = potential_run
    assert isinstance(risk, FixedPolicyRisk)
    disc = GAMMA ** np.arange(STEPS)
    for ep in range(2):
        for i in range(N_ENVS):
            f = rec["f"][ep * STEPS:(ep + 1) * STEPS, i]
            total = np.sum(disc * f)
            expect = (GAMMA**STEPS * reference(rec["ends"][ep][i])[0]
                      - reference(rec["starts"][ep][i])[0])
            assert total == pytest.approx(expect, rel=1e-9, abs=1e-9)
    # the potential varies along the rollout (the check is not 0 = 0)
    p = -reference(rec["s"].reshape(-1, rec["s"].shape[-1])) / KAPPA
    assert np.ptp(p) > 0.1


def test_shaped_reward_is_r_plus_gamma_phi_next_minus_phi(potential_run, reference):
    rec, _ = potential_run
    obs_dim = rec["s"].shape[-1]
    phi_s = reference(rec["s"].reshape(-1, obs_dim)).reshape(-1, N_ENVS)
    phi_next = reference(rec["s_next"].reshape(-1, obs_dim)).reshape(-1, N_ENVS)
    f = GAMMA * phi_next - phi_s  # truncations only: Phi(s_T) is the last state's own
    np.testing.assert_allclose(rec["f"], f, rtol=1e-9, atol=1e-10)
    # the reward SB3 sees (float32) is the unshaped reward plus that
    np.testing.assert_allclose(rec["r"], rec["r0"] + f, rtol=1e-6, atol=1e-5)
    assert np.any(np.abs(f) > 1e-2)


def test_penalty_form_is_r_minus_kappa_risk_of_the_state_acted_in(lqr_ff, reference):
    rec, _ = rollout("penalty", lqr_ff)
    obs_dim = rec["s"].shape[-1]
    # s is the state the action is taken in (after a reset: the new episode's start)
    penalty = reference(rec["s"].reshape(-1, obs_dim)).reshape(-1, N_ENVS)
    np.testing.assert_allclose(rec["f"], penalty, rtol=1e-9, atol=1e-10)
    np.testing.assert_allclose(rec["r"], rec["r0"] + penalty, rtol=1e-6, atol=1e-5)
    assert np.all(rec["f"] <= 0.0) and np.any(rec["f"] < -1.0)


# --- bad input ---------------------------------------------------------------------------------
@pytest.mark.parametrize("horizon", [0.0, -3.0, float("nan"), "30"])
def test_horizon_must_be_positive(horizon):
    with pytest.raises(ValueError, match="risk_horizon"):
        closed_loop_risk(TASK_ID, "lqr_ff", horizon)


def test_unknown_risk_policy_and_task_without_baseline():
    with pytest.raises(ValueError, match="risk_policy must be one of .*'mpc'"):
        closed_loop_risk(TASK_ID, "mpc")
    with pytest.raises(ValueError, match="risk_policy='lqr_ff'.*'OffshoreCrane-v0' has none"):
        closed_loop_risk("OffshoreCrane-v0", "lqr_ff")
    # the learner's own loop has no baseline to need, only a linearizable learner
    assert isinstance(closed_loop_risk("OffshoreCrane-v0", "self"), PolicyRisk)
    with pytest.raises(ValueError, match="risk_policy='self'.*'sac'"):
        risk_shaping_options(TrainingConfig(algo="sac", env_id=TASK_ID, risk="closed_loop",
                                            risk_policy="self"))


def test_run_training_refuses_bad_settings_before_writing(tmp_path):
    out = tmp_path / "run"
    for kw, match in [({"risk_horizon": 0.0}, "risk_horizon"),
                      ({"risk_policy": "lqr_fff"}, "risk_policy"),
                      ({"kappa": -1.0}, "kappa"),
                      ({"risk_mode": "lagrange"}, "risk_mode")]:
        with pytest.raises(ValueError, match=match):
            run_training(TrainingConfig(env_id=TASK_ID, out=out, risk="closed_loop", **kw))
    with pytest.raises(ValueError, match="risk_shaping: unknown keys"):
        run_training(TrainingConfig(env_id=TASK_ID, out=out, hyperparams={
            "risk_shaping": {"risk": "closed_loop", "horizn": 30}}))
    with pytest.raises(ValueError, match="not both"):
        run_training(TrainingConfig(env_id=TASK_ID, out=out, risk="closed_loop", hyperparams={
            "risk_shaping": {"risk": "closed_loop"}}))
    assert not out.exists()


def test_cli_needs_closed_loop_for_its_options(tmp_path):
    from offshore_gym.cli.app import main

    code = main(["train", "--task", "LimitedTagline", "--risk", "lsl", "--risk-horizon", "5",
                 "--out", str(tmp_path / "x"), "-q"])
    assert code == 2 and not (tmp_path / "x").exists()


# --- a tiny training run ------------------------------------------------------------------------
TINY = {"n_envs": 4, "n_steps": 64, "batch_size": 64, "n_epochs": 1}


IRREGULAR = "OffshoreCraneIrregular-v1"  # the JONSWAP task: the sea's fitted filter


@pytest.mark.parametrize(("env_id", "timesteps", "seed", "horizon", "sea"),
                         [(TASK_ID, 512, 1, 10.0, "white"), (IRREGULAR, 256, 3, 5.0, "jonswap-4")])
def test_tiny_run_through_closed_loop_shaping_records_it(tmp_path, env_id, timesteps, seed,
                                                         horizon, sea):
    out = tmp_path / "fixed"
    res = run_training(TrainingConfig(env_id=env_id, out=out, timesteps=timesteps, seed=seed,
                                      hyperparams=TINY, risk="closed_loop", kappa=5.0,
                                      risk_horizon=horizon, eval_freq=10_000))
    assert res.completed and res.timesteps == timesteps
    cfg = yaml.safe_load((out / "config.yml").read_text())
    rec = cfg["risk_shaping"]
    assert rec["kappa"] == 5.0 and rec["mode"] == "potential" and rec["gamma"] == 0.99
    assert rec["closed_loop"]["policy"] == "lqr_ff" and rec["closed_loop"]["horizon"] == horizon
    assert rec["closed_loop"]["sea"] == sea  # the sea model the LSL used
    assert rec["closed_loop"]["R_scale"] > 0  # the tuned baseline's record
    timing = json.loads((out / "timing.json").read_text())[-1]
    # every training step evaluated the risk of its N next states (+ the first reset)
    assert timing["risk_calls"] >= timesteps // TINY["n_envs"]
    assert timing["risk_states"] >= timesteps


def test_tiny_run_with_the_learners_own_loop_from_the_yaml_mapping(tmp_path):
    out = tmp_path / "self"
    shaping = {"risk": "closed_loop", "policy": "self", "horizon": 5.0, "kappa": 2.0,
               "mode": "penalty"}
    res = run_training(TrainingConfig(env_id=TASK_ID, out=out, timesteps=256, seed=2,
                                      hyperparams={**TINY, "risk_shaping": shaping},
                                      eval_freq=10_000))
    assert res.completed
    cfg = yaml.safe_load((out / "config.yml").read_text())
    assert cfg["hyperparams"]["risk_shaping"] == shaping
    rec = cfg["risk_shaping"]
    assert rec["mode"] == "penalty" and rec["kappa"] == 2.0
    assert rec["closed_loop"] == {"risk": "closed_loop", "policy": "self", "horizon": 5.0,
                                    "sea": "white"}
    assert json.loads((out / "timing.json").read_text())[-1]["risk_calls"] > 0


# --- the JONSWAP task (Irregular): the sea's fitted filter, no longer refused --------------------


def test_jonswap_task_gets_the_closed_loop_risk_of_its_fitted_sea():
    risk = closed_loop_risk(IRREGULAR, "lqr_ff", 10.0)
    assert isinstance(risk, FixedPolicyRisk) and risk.settings["task"] == "Irregular"
    assert risk.settings["sea"] == "jonswap-4"
    ctrl, _ = base_controller(IRREGULAR, "lqr_ff")
    env = gym.make(IRREGULAR)
    task = env.unwrapped.task
    est = ClosedLoopLSL(task, LinearFeedback(ctrl.K, ctrl.K_w), 10.0)
    env.close()
    assert est.sea is not None and est.sea.kind == "jonswap-4"
    obs, _ = gym.make(IRREGULAR).reset(seed=3)
    obs = np.repeat(np.asarray(obs, np.float64)[None, :], 3, axis=0)
    obs[:, 2] = [0.0, 0.06, 0.09]  # alpha: at rest, swinging, near the 0.1 rad limit
    # the same estimator as one built here
    np.testing.assert_array_equal(risk(obs), est(obs))
    assert np.all(np.isfinite(risk(obs))) and np.all((risk(obs) >= 0) & (risk(obs) <= 1))
    # the risk grows with the sway: asserted for an LQR+ff that keeps the thruster mostly
    # off its clip (R x 1, Qv x 1, 755 kN RMS).  For the re-tuned one (R x 30, Qv x 3000,
    # 894 kN RMS of the 1 MN limit) the closed-loop LSL is not monotone here: 20000 Monte
    # Carlo clones give 0.0018 / 0.0042 / 0.0070 at alpha 0 / 0.06 / 0.09, the LSL
    # 0.0010 / 0.0009 / 0.0012 (README, "Closed-loop risk on the JONSWAP seas")
    from agents.suite_tuning import lqr_controller

    env = gym.make(IRREGULAR)
    soft = lqr_controller(env, "lqr_ff", 1.0, 1.0)
    est_soft = ClosedLoopLSL(env.unwrapped.task, LinearFeedback(soft.K, soft.K_w), 10.0)
    env.close()
    assert np.all(np.diff(est_soft(obs)) > 0)
    own = closed_loop_risk(IRREGULAR, "self", 10.0)
    assert isinstance(own, PolicyRisk) and own.settings["sea"] == "jonswap-4"
