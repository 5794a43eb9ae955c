"""The PPOs shipped per benchmark task (agents/policies/ppo_<task>_s<seed>.zip): each has its
record (command, seed, config) and reproduces its recorded evaluation on the task's env.

Tolerances as in test_shipped_policies.py (float32 rounding of torch's kernels only)."""

from __future__ import annotations

import hashlib
import shlex

import numpy as np
import pytest

from agents.suite_tuning import regression_settings, shipped_task_policies
from agents.training import regression_figures
from offshore_gym.envs.tasks import TASKS

SHIPPED = [(t.name, name, path, meta) for t in TASKS.values()
           for name, (path, meta) in shipped_task_policies(t).items()]
IDS = [f"{task}-{name}" for task, name, _, _ in SHIPPED]


def test_every_task_has_three_training_seeds():
    # issue 9, item 3: plain PPO per task, 3 training seeds or more (Mismatch's are trained
    # on its nominal plant, the task's env id, and scored on the plant set)
    for task in TASKS:
        seeds = sorted(meta["seed"] for _, meta in shipped_task_policies(task).values())
        assert len(seeds) >= 3 and seeds[:3] == [0, 1, 2], (task, seeds)


@pytest.mark.parametrize(("task", "name", "path", "meta"), SHIPPED, ids=IDS)
def test_same_hyperparameters_as_every_learned_agent(task, name, path, meta):
    # env_wrapper (ScaleObservation, in ppo.yml since commit 148fe93) is realised by the
    # native trainer as the policy's first layer, ScaledObservation, which the earlier
    # policies had already: the training is the same with or without the key.
    def hp(m):
        return {k: v for k, v in m["config"]["hyperparams"].items() if k != "env_wrapper"}

    assert hp(meta) == hp(shipped_task_policies("LimitedTagline")["ppo_s0"][1])
    assert "agents.ppo.ScaledObservation" in meta["config"]["resolved_policy_kwargs"]
    assert meta["config"]["env_kwargs"] == {} and meta["config"]["risk_shaping"] is None


@pytest.mark.parametrize(("task", "name", "path", "meta"), SHIPPED, ids=IDS)
def test_record_checksum_and_command(task, name, path, meta):
    data = path.read_bytes()
    assert len(data) == meta["zip_bytes"] and hashlib.sha256(data).hexdigest() == meta["sha256"]
    assert meta["config"]["env_id"] == TASKS[task].id
    argv = shlex.split(meta["command"])
    assert "train" in argv and argv[argv.index("--env") + 1] == TASKS[task].id
    assert argv[argv.index("--seed") + 1] == str(meta["seed"]) == name.rsplit("_s", 1)[1]
    # the same budget for every learned agent of the suite
    assert meta["config"]["timesteps"] == 200_000


@pytest.mark.parametrize(("task", "name", "path", "meta"), SHIPPED, ids=IDS)
def test_policy_reproduces_its_recorded_evaluation(task, name, path, meta):
    rec = meta["evaluation"]
    assert rec["settings"] == regression_settings(task)
    got = regression_figures(path, regression_settings(task))
    np.testing.assert_allclose(got["episode_return"], rec["episode_return"], rtol=1e-4)
    np.testing.assert_allclose(got["episode_max_abs_alpha"], rec["episode_max_abs_alpha"],
                               rtol=0, atol=1e-6)
    np.testing.assert_allclose(got["rms_force"], rec["rms_force"], rtol=1e-4)


def test_suite_evaluates_the_shipped_risk_aware_learners():
    # issue 12: the residual PPO-Lagrangian policies shipped for LimitedTagline are in the
    # suite's controller set, loaded weights-only for the task's env, and act like their
    # base (LQR+ff) plus a small bounded correction
    from agents.learners.residual import ResidualPolicy
    from agents.suite import task_controllers
    from agents.suite_tuning import shipped_task_learners

    found = shipped_task_learners("LimitedTagline")
    assert sorted(found) == ["residual_s0", "residual_s1", "residual_s2"]
    assert sorted(m["seed"] for _, m in found.values()) == [0, 1, 2]
    ctrls, info = task_controllers("LimitedTagline")
    for name in found:
        assert isinstance(ctrls[name], ResidualPolicy)
        assert info[name]["kind"] == "learner" and info[name]["timesteps"] == 200_000
    obs = np.zeros((4, 6))
    obs[:, 4] = 1.0                      # cos phi = 1, sin phi = 0: at the equilibrium
    u = ctrls["residual_s0"](obs)
    assert u.shape == (4, 2) and np.all(np.isfinite(u)) and np.all(np.abs(u) <= 1.0)
    assert shipped_task_learners("Calm") == {}
