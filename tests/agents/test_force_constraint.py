"""PPO-Lagrangian's extra rate constraints (issue 12): the force and surge costs summed on a
real rollout, the combined Lagrangian reward, the dual step's sign and projection, the
single-constraint arithmetic unchanged bit for bit, and the named errors."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest
from stable_baselines3.common.logger import configure
from stable_baselines3.common.vec_env import VecEnvWrapper

from agents.learners import CostPenaltyVecEnv, PPOLagrangian
from agents.learners.residual import ResidualVecEnv

try:  # tests/agents as a package or as a rootdir-relative folder
    from ._scripted import ScriptedVecEnv
except ImportError:
    from _scripted import ScriptedVecEnv

ENV_ID = "OffshoreCraneMismatch-v1"


class ScriptedForces(ScriptedVecEnv):
    """Two envs: step t returns reward -1, cost ``costs[t]``, thrust ``thrust[t]`` (N) and
    surge ``x[t]`` (m, X_eq = 2 m); no episode ends."""

    X_EQ = 2.0
    ATTRS = {"x_eq": X_EQ}

    def __init__(self, costs, thrust, x):
        super().__init__()
        self.costs, self.thrust, self.x = map(np.asarray, (costs, thrust, x))
        self.t = 0

    def step_wait(self):
        t = self.t % len(self.costs)
        self.t += 1
        infos = [{"cost": float(self.costs[t, j]), "forces": np.array([self.thrust[t, j], 0.0]),
                  "state": np.array([self.x[t, j], 0.0, 0.0, 0.0])} for j in range(2)]
        return np.zeros((2, 1), np.float32), -np.ones(2, np.float32), np.zeros(2, bool), infos


class PassThroughResidual(ResidualVecEnv):
    """An env of ResidualVecEnv's class that passes everything through (the residual check
    looks at the class only)."""

    def __init__(self, venv):
        VecEnvWrapper.__init__(self, venv)

    def reset(self):
        return self.venv.reset()

    def step_wait(self):
        return self.venv.step_wait()


def _scripted(n=6, seed=0):
    rng = np.random.default_rng(seed)
    return (rng.integers(0, 2, (n, 2)), rng.uniform(-6e5, 6e5, (n, 2)),
            2.0 + rng.uniform(-4.0, 4.0, (n, 2)))


def test_force_and_surge_costs_on_a_real_rollout():
    """On the native vector env, the rollout's sums are those of (u_T / F_b)^2 and ((X -
    X_eq) / X_b)^2 over the scored steps, recomputed from the infos."""
    from offshore_gym.envs import SB3VecEnvAdapter

    venv = SB3VecEnvAdapter(gymnasium.make_vec(ENV_ID, num_envs=3,
                                               vectorization_mode="vector_entry_point"))
    venv.seed(7)
    env = CostPenaltyVecEnv(venv, "rate", cost_start=4, extra={"force": 300.0, "surge": 1.5})
    x_eq = venv.get_attr("x_eq")[0]
    env.reset()
    rng = np.random.default_rng(1)
    f2 = x2 = 0.0
    for step in range(1, 13):
        _, _, _, infos = env.step(rng.uniform(-1.0, 1.0, (3, 2)))
        if step > 4:
            f2 += sum((i["forces"][0] / 3e5) ** 2 for i in infos)
            x2 += sum(((i["state"][0] - x_eq) / 1.5) ** 2 for i in infos)
    assert env.extra_n == {"force": 24, "surge": 24}  # 8 scored steps x 3 envs
    assert f2 > 0.0 and x2 > 0.0
    assert env.extra_sum["force"] == pytest.approx(f2, rel=1e-12)
    assert env.extra_sum["surge"] == pytest.approx(x2, rel=1e-12)
    j = env.measured_extra()
    assert j["force"] == pytest.approx(f2 / 24) and j["surge"] == pytest.approx(x2 / 24)


def test_combined_reward_is_the_lagrangian_over_one_plus_the_multipliers():
    costs, thrust, x = _scripted()
    env = CostPenaltyVecEnv(ScriptedForces(costs, thrust, x), "rate",
                            extra={"force": 400.0, "surge": 2.5})
    env.lam, env.extra_lam = 3.0, {"force": 0.5, "surge": 2.0}
    env.reset()
    shaped = np.array([env.step(np.zeros((2, 1)))[1] for _ in range(6)])
    cf = (thrust / 4e5) ** 2
    cx = ((x - ScriptedForces.X_EQ) / 2.5) ** 2
    want = (-1.0 - 3.0 * costs - 0.5 * cf - 2.0 * cx) / (1.0 + 3.0 + 0.5 + 2.0)
    np.testing.assert_allclose(shaped, want, rtol=1e-6)


@pytest.mark.parametrize("constraint", ["episode", "rate"])
def test_without_extra_constraints_the_reward_is_bitwise_unchanged(constraint):
    """No extra constraint (or a multiplier of 0) gives exactly (r - lambda c) / (1 +
    lambda), the float32 of the single-constraint formula."""
    costs, thrust, x = _scripted(8, seed=2)
    plain = CostPenaltyVecEnv(ScriptedForces(costs, thrust, x), constraint)
    zero = CostPenaltyVecEnv(ScriptedForces(costs, thrust, x), constraint,
                             extra={"force": 300.0})
    for env in (plain, zero):
        env.lam = 1.7
        env.reset()
    seen = np.zeros(2, bool)
    for t in range(8):
        a = plain.step(np.zeros((2, 1)))[1]
        b = zero.step(np.zeros((2, 1)))[1]
        c = costs[t].astype(float)
        if constraint == "episode":
            c, seen = c * ~seen, seen | (c > 0)
        want = ((np.full(2, -1.0, np.float32) - 1.7 * c) / (1.0 + 1.7)).astype(np.float32)
        assert a.tobytes() == want.tobytes() and b.tobytes() == want.tobytes()


@pytest.fixture()
def fake_model():
    """A PPOLagrangian on the scripted env with the force constraint (eta 4, F_b 300 kN)."""
    costs, thrust, x = _scripted()
    model = PPOLagrangian("MlpPolicy", ScriptedForces(costs, thrust, x), budget=0.5,
                          constraint="rate", lagrangian_init=0.0, force_budget=300.0,
                          force_lr=4.0, force_lambda_init=1.0, n_steps=4, batch_size=4,
                          device="cpu", policy_kwargs={"net_arch": [4]})
    model.set_logger(configure(None, []))
    return model


@pytest.mark.parametrize(("thrust_kN", "lam_after"), [
    (600.0, 1.0 + 4.0 * (4.0 - 1.0)),  # J = 4 > 1: lambda rises by eta (J - 1)
    (150.0, max(0.0, 1.0 + 4.0 * (0.25 - 1.0))),  # J = 1/4: falls, projected onto 0
    (300.0, 1.0),  # J = 1: on the budget, unchanged
])
def test_dual_step_sign_and_projection(fake_model, thrust_kN, lam_after):
    env = fake_model.cost_env
    assert env.extra_lam == {"force": 1.0}
    env.extra_sum["force"], env.extra_n["force"] = 10 * (thrust_kN / 300.0) ** 2, 10
    fake_model.dual_step()
    row = fake_model.lagrangian_trace[-1]
    assert row["cost_force"] == pytest.approx((thrust_kN / 300.0) ** 2)
    assert env.extra_lam["force"] == pytest.approx(lam_after) == row["lambda_force"]
    assert lam_after >= 0.0
    assert env.extra_sum == {"force": 0.0} and env.extra_n == {"force": 0}  # per rollout
    fake_model.dual_step()  # no scored step in this rollout: lambda kept, cost NaN
    assert np.isnan(fake_model.lagrangian_trace[-1]["cost_force"])
    assert env.extra_lam["force"] == pytest.approx(lam_after)


def test_the_trace_has_no_extra_keys_without_extra_constraints():
    costs, thrust, x = _scripted()
    model = PPOLagrangian("MlpPolicy", ScriptedForces(costs, thrust, x), budget=0.5,
                          constraint="rate", n_steps=4, batch_size=4, device="cpu",
                          policy_kwargs={"net_arch": [4]})
    model.set_logger(configure(None, []))
    assert model.cost_env.extra == {}
    model.dual_step()
    assert set(model.lagrangian_trace[-1]) == {"timesteps", "cost", "lambda", "nu"}


@pytest.mark.parametrize(("key", "value", "exc"), [
    ("force_budget", 0.0, ValueError), ("force_budget", -300.0, ValueError),
    ("force_budget", float("nan"), ValueError), ("force_budget", "300", TypeError),
    ("surge_budget", 0.0, ValueError), ("force_lr", -1.0, ValueError),
    ("surge_lambda_init", -0.5, ValueError), ("force_lambda_init", float("inf"), ValueError),
])
def test_bad_extra_settings_name_the_argument_and_value(key, value, exc):
    costs, thrust, x = _scripted()
    with pytest.raises(exc, match=key) as err:
        PPOLagrangian("MlpPolicy", ScriptedForces(costs, thrust, x), n_steps=4, batch_size=4,
                      device="cpu", **{key: value})
    assert repr(value) in str(err.value) or str(value) in str(err.value)


def test_unknown_extra_constraint_is_named():
    costs, thrust, x = _scripted()
    with pytest.raises(ValueError, match="torque"):
        CostPenaltyVecEnv(ScriptedForces(costs, thrust, x), extra={"torque": 1.0})


def test_surge_margin_counts_only_the_excursion_beyond_it():
    costs, thrust, x = _scripted(8, seed=4)
    env = CostPenaltyVecEnv(ScriptedForces(costs, thrust, x), "rate",
                            extra={"surge": 0.5}, surge_margin=2.0)
    env.reset()
    for _ in range(8):
        env.step(np.zeros((2, 1)))
    beyond = np.maximum(np.abs(x - ScriptedForces.X_EQ) - 2.0, 0.0)
    assert beyond.max() > 0.0 and (beyond == 0.0).any()  # both sides of the hinge seen
    assert env.measured_extra()["surge"] == pytest.approx(np.mean((beyond / 0.5) ** 2))
    with pytest.raises(ValueError, match="surge_margin"):
        CostPenaltyVecEnv(ScriptedForces(costs, thrust, x), extra={"surge": 0.5},
                          surge_margin=-1.0)
    with pytest.raises(ValueError, match="surge_margin"):
        PPOLagrangian("MlpPolicy", ScriptedForces(costs, thrust, x), n_steps=4, batch_size=4,
                      device="cpu", surge_budget=1.0, surge_margin=float("nan"))


class ScriptedSurgeEpisodes(ScriptedForces):
    """ScriptedForces with scripted episode ends (``dones[t]``)."""

    def __init__(self, costs, thrust, x, dones):
        super().__init__(costs, thrust, x)
        self.dones = np.asarray(dones, bool)

    def step_wait(self):
        t = self.t
        obs, rew, _, infos = super().step_wait()
        return obs, rew, self.dones[t].copy(), infos


def test_surge_cvar_cost_telescopes_to_the_episode_excess():
    from agents.learners.lagrangian import empirical_cvar

    costs, thrust, x = _scripted(12, seed=5)
    dones = np.zeros((12, 2))
    dones[5, 0] = dones[11, 0] = dones[11, 1] = 1
    env = CostPenaltyVecEnv(ScriptedSurgeEpisodes(np.zeros((12, 2)), thrust, x, dones),
                            "rate", window=8, cost_start=2, cvar_level=0.75,
                            extra={"surge_cvar": 0.5})
    env.x_nu, env.lam, env.extra_lam = 1.0, 0.0, {"surge_cvar": 1.0}
    env.reset()
    shaped = np.array([env.step(np.zeros((2, 1)))[1] for _ in range(12)])
    cost = 2.0 * shaped + 1.0  # r' = (-1 - 1 c) / (1 + 1)
    dx = np.abs(x - ScriptedForces.X_EQ)
    z = np.array([dx[2:6, 0].max(), dx[8:12, 0].max(), dx[2:12, 1].max()])
    got = [-cost[0:6, 0].sum(), -cost[6:12, 0].sum(), -cost[:, 1].sum()]
    np.testing.assert_allclose(got, np.maximum(z - 1.0, 0.0) / (0.25 * 0.5), rtol=1e-5)
    assert sorted(env.x_episodes) == pytest.approx(sorted(z))
    assert env.measured_extra()["surge_cvar"] == pytest.approx(
        empirical_cvar(z, 0.75)[1] / 0.5)


def _mean_force_model(log_std: float, seed: int = 3):
    """A PPOLagrangian with ``force_measure="mean"`` on three real crane envs (one rollout
    of 12 steps, the first 4 unscored), its policy's log std set to ``log_std``."""
    import torch

    from offshore_gym.envs import SB3VecEnvAdapter

    venv = SB3VecEnvAdapter(gymnasium.make_vec(ENV_ID, num_envs=3,
                                               vectorization_mode="vector_entry_point"))
    model = PPOLagrangian("MlpPolicy", venv, budget=1.0, lagrangian_init=0.0,
                          cost_start=4, force_budget=250.0, force_measure="mean",
                          n_steps=12, batch_size=12, seed=seed, device="cpu",
                          policy_kwargs={"net_arch": [8]})
    model.set_logger(configure(None, []))
    with torch.no_grad():
        model.policy.log_std.fill_(log_std)
        model.policy.action_net.weight.mul_(40.0)  # actions well away from 0, some clipped
    _, callback = model._setup_learn(12, None)
    model.collect_rollouts(model.env, callback, model.rollout_buffer, n_rollout_steps=12)
    return model


def test_mean_force_measure_equals_the_applied_thrust_of_a_deterministic_policy():
    """With the exploration noise off (log std -30) the sampled action is the mean, so the
    dual step's J at the deterministic action must equal the J of the applied thrust summed
    from the infos, step for step aligned with the rollout buffer (a shift by one step
    would compare different forces)."""
    model = _mean_force_model(-30.0)
    env = model.cost_env
    assert len(env.scored_log) == 12 and env.extra_n["force"] == 8 * 3
    sampled = env.measured_extra()["force"]
    mean = model._mean_force_cost(env)
    assert sampled > 0.05  # the 40x head gives hundreds of kN
    assert mean == pytest.approx(sampled, rel=1e-5)  # float32 actions
    model.dual_step()
    row = model.lagrangian_trace[-1]
    assert row["cost_force"] == pytest.approx(sampled, rel=1e-5)
    assert row["lambda_force"] == pytest.approx(max(0.0, sampled - 1.0), rel=1e-5, abs=1e-9)
    assert env.scored_log == []  # per rollout


def test_mean_force_measure_leaves_out_the_exploration_noise():
    """With log std 0 (noise std 1, the action space's width) the applied thrust carries
    the noise and the sampled J exceeds the J at the mean action, which is the policy's
    own: recomputed here from the buffer's scored observations."""
    model = _mean_force_model(0.0)
    env = model.cost_env
    sampled, mean = env.measured_extra()["force"], model._mean_force_cost(env)
    obs = model.rollout_buffer.observations[4:].reshape(-1, *model.observation_space.shape)
    act, _ = model.policy.predict(obs, deterministic=True)
    want = np.mean((np.clip(act, -1, 1) @ env.get_attr("B_force")[0][0] / 2.5e5) ** 2)
    assert mean == pytest.approx(want, rel=1e-6)
    assert sampled > mean * 1.2


def test_mean_force_measure_is_named_when_bad_and_refused_on_a_residual_env():
    costs, thrust, x = _scripted()
    with pytest.raises(ValueError, match="force_measure.*'det'"):
        PPOLagrangian("MlpPolicy", ScriptedForces(costs, thrust, x), n_steps=4, batch_size=4,
                      device="cpu", force_budget=300.0, force_measure="det")
    with pytest.raises(ValueError, match="ResidualVecEnv"):
        PPOLagrangian("MlpPolicy", PassThroughResidual(ScriptedForces(costs, thrust, x)), n_steps=4,
                      batch_size=4, device="cpu", force_budget=300.0, force_measure="mean")


def _saved_mean_force_model(tmp_path):
    """A ``force_measure="mean"`` model after one dual step, its last trace row given
    recognisable multipliers, saved; and the settings a reloaded model must keep."""
    model = _mean_force_model(-30.0)
    model.dual_step()
    model.lagrangian_trace[-1].update({"lambda": 0.25, "lambda_force": 0.7, "nu": 0.04})
    path = tmp_path / "ppol.zip"
    model.save(path)
    return model, path


def test_resume_restores_every_multiplier_of_the_checkpoint(tmp_path):
    """``--resume`` builds the model afresh and restores the trace from the checkpoint: the
    force constraint's lambda must go on from the last row too (it restarted from
    force_lambda_init, 0, while lambda and nu were restored)."""
    from agents.training import _restore_multiplier

    old, path = _saved_mean_force_model(tmp_path)
    new = PPOLagrangian("MlpPolicy", old.env.venv, budget=1.0, lagrangian_init=0.0,
                        cost_start=4, force_budget=250.0, force_measure="mean", n_steps=12,
                        batch_size=12, seed=3, device="cpu", policy_kwargs={"net_arch": [8]})
    assert new.cost_env.extra_lam["force"] == 0.0
    _restore_multiplier(new, path)
    env = new.cost_env
    assert (env.lam, env.extra_lam["force"], env.nu) == (0.25, 0.7, 0.04)
    assert repr(new.lagrangian_trace) == repr(old.lagrangian_trace)  # NaN cost: no episode


def test_load_with_an_env_keeps_the_saved_constraints(tmp_path):
    """SB3's load builds the model with the constructor's defaults and then restores the
    saved attributes: the cost env must be wrapped again with the saved ones (it had
    cost_start 0 and no force constraint, so force_measure had nothing to measure)."""
    old, path = _saved_mean_force_model(tmp_path)
    new = PPOLagrangian.load(path, env=old.env.venv, device="cpu")
    env = new.cost_env
    assert new.force_measure == "mean"
    assert env.extra == {"force": 250.0} and env.cost_start == 4
    assert (env.lam, env.extra_lam["force"], env.nu) == (0.25, 0.7, 0.04)
    assert PPOLagrangian.load(path, device="cpu").force_measure == "mean"


def test_mean_force_measure_refuses_a_residual_env_given_later(tmp_path):
    """The residual check runs where an env comes in: the constructor, set_env and load."""
    old, path = _saved_mean_force_model(tmp_path)
    with pytest.raises(ValueError, match="ResidualVecEnv"):
        old.set_env(PassThroughResidual(old.env.venv))
    with pytest.raises(ValueError, match="ResidualVecEnv"):
        PPOLagrangian.load(path, env=PassThroughResidual(old.env.venv), device="cpu")
