"""PPO-Lagrangian: the budget check, the cost wrapper's Lagrangian reward, the dual step,
a tiny training run with its record, the checked policy file, NaN policies."""

from __future__ import annotations

import json

import gymnasium
import numpy as np
import pytest

from agents.learners import CostPenaltyVecEnv, PPOLagrangian, check_budget, load_policy
from agents.learners.train import train_learner

try:  # tests/agents as a package or as a rootdir-relative folder
    from ._scripted import ScriptedVecEnv
except ImportError:
    from _scripted import ScriptedVecEnv

TASK_ID = "OffshoreCraneLimitedTagline-v1"


class ScriptedCosts(ScriptedVecEnv):
    """Two envs whose step t returns reward -1 and the scripted costs / dones of row t."""

    def __init__(self, costs, dones):
        super().__init__()
        self.costs, self.dones, self.t = np.asarray(costs), np.asarray(dones), 0

    def step_wait(self):
        c, d = self.costs[self.t], self.dones[self.t]
        self.t += 1
        return (np.zeros((2, 1), np.float32), -np.ones(2, np.float32), d.astype(bool),
                [{"cost": float(ci)} for ci in c])


@pytest.mark.parametrize("bad", [0.0, -0.1, 1.5, float("nan")])
def test_budget_must_be_a_probability(bad):
    with pytest.raises(ValueError, match="budget"):
        check_budget(bad)
    assert check_budget(1.0) == 1.0


def test_episode_cost_counts_the_first_exceedance_once():
    costs = [[1, 0], [1, 1], [0, 1], [1, 0]]
    dones = [[0, 0], [1, 0], [0, 0], [0, 1]]
    env = CostPenaltyVecEnv(ScriptedCosts(costs, dones), "episode", window=8)
    env.lam = 3.0
    env.reset()
    rewards = [env.step(np.zeros((2, 1)))[1] for _ in range(4)]
    # env 0: cost at t0 (first: penalised), t1 (same episode: not), ends at t1; new episode
    # cost at t3 (first again).  env 1: first cost at t1, not t2, episode ends at t3.
    first = np.array([[1, 0], [0, 1], [0, 0], [1, 0]])
    np.testing.assert_allclose(np.array(rewards), (-1.0 - 3.0 * first) / 4.0, rtol=1e-6)
    assert list(env.episodes) == [1.0, 1.0]  # both finished episodes had a cost
    assert env.measured_cost() == 1.0


def test_cost_start_skips_the_scored_window_start():
    costs = [[1, 1], [1, 0], [0, 1]]
    dones = [[0, 0], [0, 0], [0, 0]]
    env = CostPenaltyVecEnv(ScriptedCosts(costs, dones), "rate", cost_start=1)
    env.reset()
    for _ in range(3):
        env.step(np.zeros((2, 1)))
    # step 1 of each episode does not count: rate = (1 + 0 + 0 + 1) / 6
    assert env.measured_cost() == pytest.approx(2 / 6)


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("ppol")
    overrides = {"n_envs": 2, "n_steps": 64, "batch_size": 64, "n_epochs": 1,
                 "policy_kwargs": "dict(net_arch=[8])", "lagrangian_lr": 10.0,
                 "budget": 0.5, "cost_start": 0}
    model = train_learner("ppo_lagrangian", TASK_ID, seed=3, timesteps=256, out_dir=out,
                          overrides=overrides, progress=False)
    return model, out


def test_dual_ascent_follows_the_measured_cost(tiny_run):
    model, out = tiny_run
    trace = model.lagrangian_trace
    assert len(trace) == 2  # 256 steps / (2 envs x 64)
    lam = 1.0  # lagrangian_init
    for row in trace:
        if not np.isnan(row["cost"]):
            lam = max(0.0, lam + 10.0 * (row["cost"] - 0.5))
        assert row["lambda"] == pytest.approx(lam)
    record = json.loads((out / "model.json").read_text())
    assert record["env_id"] == TASK_ID and record["seed"] == 3 and record["timesteps"] == 256
    assert 0.0 < record["env_share"] < 1.0
    assert not list(out.glob("*.tmp*"))


def test_policy_file_checks(tiny_run, tmp_path):
    _, out = tiny_run
    model = load_policy(out / "model.zip", TASK_ID)
    assert isinstance(model, PPOLagrangian)
    with pytest.raises(ValueError, match="OffshoreCraneIrregular-v1") as err:
        load_policy(out / "model.zip", "OffshoreCraneIrregular-v1")
    assert TASK_ID in str(err.value) and "model.zip" in str(err.value)
    with pytest.raises(FileNotFoundError, match="missing.zip"):
        load_policy(tmp_path / "missing.zip", TASK_ID)


def test_a_plain_training_run_loads_as_its_sb3_class(tmp_path):
    from stable_baselines3 import PPO

    from agents.training import TrainingConfig, run_training

    out = tmp_path / "plain"
    run_training(TrainingConfig(env_id=TASK_ID, out=out, timesteps=128, seed=1,
                                hyperparams={"n_envs": 2, "n_steps": 64, "batch_size": 64,
                                             "n_epochs": 1}, eval_freq=10_000))
    model = load_policy(out / "model.zip", TASK_ID)
    assert type(model) is PPO
    obs = np.stack([gymnasium.make(TASK_ID).reset(seed=s)[0] for s in range(4)])
    mine, _ = model.predict(obs, deterministic=True)
    theirs, _ = PPO.load(out / "model.zip", device="cpu").predict(obs, deterministic=True)
    np.testing.assert_array_equal(mine, theirs)  # the same weights as SB3's own load
    with pytest.raises(ValueError, match="OffshoreCraneIrregular-v1"):
        load_policy(out / "model.zip", "OffshoreCraneIrregular-v1")


def test_nan_policy_writes_nothing(tmp_path):
    from agents.learners.evaluate import compare_on_task

    def nan_policy(obs):
        return np.full((obs.shape[0], 2), np.nan, np.float32)

    out = tmp_path / "eval.json"
    with pytest.raises(ValueError, match="finite"):
        compare_on_task("LimitedTagline", {"nan": nan_policy}, out, n_episodes=2)
    assert not out.exists() and not list(tmp_path.iterdir())


def test_unknown_algo_and_env():
    with pytest.raises(ValueError, match="algo"):
        train_learner("dqn", TASK_ID)
    with pytest.raises(ValueError, match="no entry"):
        train_learner("ppo_lagrangian", "OffshoreBarge-v0")


def test_closed_loop_risk_of_an_sb3_policy(tiny_run):
    import torch

    from agents.learners.closed_loop_risk import PolicyRisk, torch_policy_of
    from agents.shaping import RiskShapingVecEnv

    model, _ = tiny_run
    tp = torch_policy_of(model, analytic=False)
    fast = torch_policy_of(model)  # the analytic MLP Jacobian over the live weights
    assert type(fast).__name__ == "MLPPolicy"
    obs = np.random.default_rng(0).normal(size=(5, 6)) * [1, 0.5, 0.05, 0.03, 1, 1]
    for pol in (tp, fast):
        np.testing.assert_allclose(pol(obs), model.predict(obs.astype(np.float32),
                                                           deterministic=True)[0], atol=1e-6)
    v, jac = tp.linearize(obs)
    v_fast, jac_fast = fast.linearize(obs)
    np.testing.assert_allclose(v_fast, v, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(jac_fast, jac, rtol=1e-4, atol=1e-5)
    h = 1e-3 * np.array([1.0, 0.5, 0.05, 0.03])  # central differences on the float32 net
    for j in range(4):
        d = np.zeros(6)
        d[j] = h[j]
        with torch.no_grad():
            fd = (tp._f(torch.as_tensor(obs + d, dtype=torch.float32)).double().numpy()
                  - tp._f(torch.as_tensor(obs - d, dtype=torch.float32)).double().numpy())
        np.testing.assert_allclose(jac[:, :, j], fd / (2 * h[j]), rtol=2e-2, atol=2e-3)
    env = gymnasium.make(TASK_ID).unwrapped
    risk = PolicyRisk(env, 4.0)
    with pytest.raises(RuntimeError, match="attach"):
        risk(obs)
    p = risk.attach(model)(obs)
    assert p.shape == (5,) and np.all((p >= 0) & (p <= 1))
    # the shaping wrapper takes it as its risk callable
    shaped = RiskShapingVecEnv(model.get_env(), risk, kappa=1.0, mode="potential")
    assert shaped is not None


# --- the residual learner on the tuned LQR+ff ---------------------------------------------------
class FixedResidual:
    """An SB3-like model whose deterministic action is a fixed residual."""

    def __init__(self, r):
        self.r = np.asarray(r, np.float32)

    def predict(self, obs, deterministic=True):
        return np.broadcast_to(self.r, (np.atleast_2d(obs).shape[0], self.r.size)).copy(), None


class Recorder(ScriptedCosts):
    """Two envs with observations set by hand that record the actions they receive."""

    def __init__(self, obs):
        super().__init__(np.zeros((8, 2)), np.zeros((8, 2)))
        box = gymnasium.spaces.Box(-np.inf, np.inf, (obs.shape[1],), np.float32)
        self.observation_space = box
        self.action_space = gymnasium.spaces.Box(-1.0, 1.0, (2,), np.float32)
        self.obs, self.actions = obs.astype(np.float32), []

    def reset(self):
        return self.obs

    def step_async(self, actions):
        self.actions.append(np.array(actions))

    def step_wait(self):
        _, r, d, i = super().step_wait()
        return self.obs, r, d, i


def test_residual_env_adds_the_correction_to_the_base_and_clips():
    from agents.learners.residual import ResidualVecEnv, base_controller

    base, info = base_controller(TASK_ID)
    assert info["kind"] == "lqr_ff" and info["task"] == "LimitedTagline"
    obs = np.array([[0.5, 0.1, 0.02, 0.01, 1.0, 0.0], [-3.0, -0.4, -0.08, -0.05, 0.0, 1.0]])
    inner = Recorder(obs)
    env = ResidualVecEnv(inner, base, scale=0.5)
    env.reset()
    env.step(np.zeros((2, 2), np.float32))  # zero residual: exactly the baseline's action
    # on the observations the env passes on (float32: base(obs) of the float64 ones can
    # differ in the last bit)
    np.testing.assert_array_equal(inner.actions[-1], base(inner.obs))
    r = np.array([[0.4, -3.0], [1.0, 0.2]], np.float32)  # -3 is clipped to -1 first
    env.step(r)
    want = np.clip(base(obs).astype(np.float64) + 0.5 * np.clip(r, -1, 1), -1, 1)
    np.testing.assert_allclose(inner.actions[-1], want, rtol=1e-6)
    assert np.all(np.abs(inner.actions[-1]) <= 1.0)
    with pytest.raises(ValueError, match="non-finite"):
        env.step(np.full((2, 2), np.nan, np.float32))
    with pytest.raises(ValueError, match="scale"):
        ResidualVecEnv(inner, base, scale=0.0)
    from agents.learners.residual import residual_wrapper  # the rl-zoo3 vec_env_wrapper form

    zoo = residual_wrapper(inner, "LimitedTagline", scale=0.5)
    assert zoo.scale == 0.5
    np.testing.assert_array_equal(zoo.base(obs), base(obs))


def test_residual_policy_is_the_base_at_zero_correction():
    from agents.learners.residual import ResidualPolicy, base_controller

    base, _ = base_controller("LimitedTagline")
    obs = np.random.default_rng(1).normal(size=(16, 6)) * [1, 0.3, 0.05, 0.03, 1, 1]
    np.testing.assert_array_equal(ResidualPolicy(base, FixedResidual([0, 0]), 1.0)(obs),
                                  base(obs))
    out = ResidualPolicy(base, FixedResidual([0.25, -0.25]), 0.5)(obs)
    np.testing.assert_allclose(out, np.clip(base(obs) + [0.125, -0.125], -1, 1), atol=1e-6)
    with pytest.raises(ValueError, match="non-finite"):
        ResidualPolicy(base, FixedResidual([np.nan, 0]), 1.0)(obs)
    with pytest.raises(ValueError, match="Nowhere|task"):
        base_controller("Nowhere")


@pytest.fixture(scope="module")
def tiny_residual(tmp_path_factory):
    out = tmp_path_factory.mktemp("residual")
    overrides = {"n_envs": 2, "n_steps": 64, "batch_size": 64, "n_epochs": 1,
                 "policy_kwargs": "dict(net_arch=[8], log_std_init=-3.0)", "cost_start": 0}
    model = train_learner("residual_ppo_lagrangian", TASK_ID, seed=1, timesteps=128,
                          out_dir=out, overrides=overrides, progress=False)
    return model, out


def test_residual_run_starts_at_the_baseline_and_loads_checked(tiny_residual, tmp_path):
    from agents.learners.residual import ResidualPolicy, base_controller

    model, out = tiny_residual
    record = json.loads((out / "model.json").read_text())
    assert record["residual"]["base"]["kind"] == "lqr_ff"
    assert record["residual"]["scale"] == 1.0
    pol = load_policy(out / "model.zip", TASK_ID)
    assert isinstance(pol, ResidualPolicy)
    # the YAML's LimitedTagline entry pins the base the shipped residuals were trained on
    gains = record["residual"]["base"]
    assert (gains["R_scale"], gains["Qv_scale"]) == (3.0, 0.1)
    base, _ = base_controller(TASK_ID, "lqr_ff", {k: gains[k] for k in ("R_scale", "Qv_scale")})
    obs = np.random.default_rng(2).normal(size=(32, 6)) * [1, 0.3, 0.05, 0.03, 1, 1]
    # SB3's orthogonal init gives the action head gain 0.01; after one tiny update the
    # correction stays a small fraction of the action range
    assert np.max(np.abs(pol(obs) - base(obs))) < 0.1
    with pytest.raises(ValueError, match="OffshoreCraneIrregular-v1"):
        load_policy(out / "model.zip", "OffshoreCraneIrregular-v1")
    (tmp_path / "lonely.zip").write_bytes((out / "model.zip").read_bytes())
    with pytest.raises(FileNotFoundError, match="lonely.json"):
        load_policy(tmp_path / "lonely.zip", TASK_ID)


def test_unknown_hyperparameter_is_an_error(tmp_path):
    with pytest.raises(TypeError, match="cost_begin"):
        train_learner("residual_ppo_lagrangian", TASK_ID, timesteps=64, out_dir=tmp_path,
                      overrides={"cost_begin": 10}, progress=False)
    assert not list(tmp_path.iterdir())


def test_horizon_and_budget_of_the_learners_are_checked(tmp_path):
    from agents.learners.closed_loop_risk import PolicyRisk

    for h in (0.0, -2.0):
        with pytest.raises(ValueError, match="horizon"):
            PolicyRisk(gymnasium.make(TASK_ID).unwrapped, h)
    for bad in (0.0, 1.5):
        with pytest.raises(ValueError, match="budget"):
            train_learner("residual_ppo_lagrangian", TASK_ID, timesteps=64, out_dir=tmp_path,
                          overrides={"budget": bad, "n_envs": 2}, progress=False)
    assert not list(tmp_path.glob("model*"))


class ScriptedAlpha(ScriptedCosts):
    """ScriptedCosts whose infos carry a state with the scripted |alpha| of row t."""

    def __init__(self, alphas, dones):
        super().__init__(np.zeros_like(np.asarray(alphas)), dones)
        self.alphas = np.asarray(alphas, dtype=np.float64)

    def step_wait(self):
        a = self.alphas[self.t]
        obs, r, d, infos = super().step_wait()
        for i, ai in zip(infos, a, strict=True):
            i["state"] = np.array([0.0, 0.0, -ai, 0.0])
        return obs, r, d, infos


def test_cvar_cost_telescopes_to_the_episode_excess():
    from agents.learners.lagrangian import empirical_cvar

    rng = np.random.default_rng(3)
    alphas = rng.uniform(0.0, 0.2, size=(12, 2))
    dones = np.zeros((12, 2))
    dones[5, 0] = dones[11, 0] = dones[11, 1] = 1
    env = CostPenaltyVecEnv(ScriptedAlpha(alphas, dones), "cvar", window=8, cost_start=2,
                            cvar_level=0.75)
    env.nu, env.lam = 0.08, 1.0
    env.reset()
    shaped = np.array([env.step(np.zeros((2, 1)))[1] for _ in range(12)])
    cost = 2.0 * shaped + 1.0  # r' = (-1 - lam c) / (1 + lam) with lam = 1
    # env 0: episodes are rows 0-5 and 6-11; steps 1-2 of each are not scored
    z = [alphas[2:6, 0].max(), alphas[8:12, 0].max(), alphas[2:12, 1].max()]
    got = [-cost[0:6, 0].sum(), -cost[6:12, 0].sum(), -cost[:, 1].sum()]
    np.testing.assert_allclose(got, np.maximum(np.array(z) - 0.08, 0.0) / 0.25, rtol=1e-5)
    assert sorted(env.episodes) == pytest.approx(sorted(z))
    sample = np.arange(1.0, 101.0)
    nu, cv = empirical_cvar(sample, 0.9)
    assert nu == pytest.approx(90.1) and cv == pytest.approx(95.5, rel=1e-3)  # top-10 mean
    with pytest.raises(ValueError, match="cvar_level"):
        CostPenaltyVecEnv(ScriptedAlpha(alphas, dones), "cvar", cvar_level=1.0)


@pytest.mark.slow
@pytest.mark.parametrize("task, n", [("LimitedTagline", 6), ("Mismatch", 2)])
def test_zero_residual_scores_as_the_baseline_against_the_ppos(tmp_path, task, n):
    # Mismatch also ships ppo_lagrangian_s<k> learners beside the plain ppo_s<k>: only the
    # plain ones are references of paired_vs_ppo (the learners once matched the "ppo" prefix)
    from agents.learners.evaluate import compare_on_task
    from agents.learners.residual import ResidualPolicy, base_controller

    base, _ = base_controller(task)
    zero = ResidualPolicy(base, FixedResidual([0.0, 0.0]), 1.0)
    data = compare_on_task(task, {"zero_residual": zero}, tmp_path / "e.json",
                           n_episodes=n, with_ppo=True)
    refs = data["paired_vs_ppo"]["zero_residual"]
    assert set(refs) == {"ppo_s0", "ppo_s1", "ppo_s2"}
    met = data["metrics"]
    for plant, windows in data["paired"]["zero_residual"].items():
        # the same actions on the same episodes: the paired difference is exactly zero
        steady = windows["steady"]
        assert steady["difference"] == 0.0 and steady["only_a"] == steady["only_b"] == 0
        p_base = met["lqr_ff"][plant]["steady"]["p_alpha"]["estimate"]
        for ref, by_plant in refs.items():
            want = p_base - met[ref][plant]["steady"]["p_alpha"]["estimate"]
            assert by_plant[plant]["difference"] == pytest.approx(want)
