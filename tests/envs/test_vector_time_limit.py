"""A vector env constructed directly carries the registered time limit (issue 11 / 16)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import offshore_gym
from offshore_gym.envs import OffshoreBargeVectorEnv, OffshoreCraneVectorEnv
from offshore_gym.integrations.sb3 import SB3VecEnvAdapter

LIMIT = offshore_gym.EPISODE_STEPS


def test_registered_limit_is_the_vector_default():
    assert gym.spec("OffshoreCrane-v0").max_episode_steps == LIMIT == 800
    for cls in (OffshoreCraneVectorEnv, OffshoreBargeVectorEnv):
        venv = cls(num_envs=2)
        assert venv.max_episode_steps == LIMIT and venv.default_time_limit
    assert OffshoreCraneVectorEnv(num_envs=2, max_episode_steps=None).max_episode_steps is None
    made = gym.make_vec("OffshoreCrane-v0", num_envs=2)
    assert made.unwrapped.max_episode_steps == LIMIT
    assert not made.unwrapped.default_time_limit  # passed explicitly by make_vec
    with pytest.raises(ValueError, match="max_episode_steps"):
        OffshoreCraneVectorEnv(num_envs=2, max_episode_steps=0)


def test_direct_vector_env_truncates_at_the_800th_step_and_autoresets():
    venv = OffshoreCraneVectorEnv(num_envs=2, sigma=0.0005)
    venv.reset(seed=5)
    zero = np.zeros((2, 2), dtype=np.float32)
    for step in range(1, LIMIT + 2):
        _, reward, terminated, truncated, _ = venv.step(zero)
        assert not terminated.any()
        if step < LIMIT:
            assert not truncated.any()
        elif step == LIMIT:
            assert truncated.all()  # the 800th step ends every episode
        else:  # NEXT_STEP autoreset: reset observation, reward 0, not done
            assert not truncated.any() and np.all(reward == 0.0)
    assert np.all(venv.steps == 0)


def test_sb3_adapter_keeps_the_env_limit_once():
    """The adapter adds no limit of its own: one done per sub-env per 800 steps."""
    adapter = SB3VecEnvAdapter(OffshoreCraneVectorEnv(num_envs=2, sigma=0.0005))
    assert adapter.venv.max_episode_steps == LIMIT
    adapter.seed(1)
    adapter.reset()
    zero = np.zeros((2, 2), dtype=np.float32)
    ends = []
    for step in range(1, 2 * LIMIT + 1):
        adapter.step_async(zero)
        _, _, dones, infos = adapter.step_wait()
        if dones.any():
            assert dones.all()
            assert all(info["TimeLimit.truncated"] for info in infos)
            assert [info["episode"]["l"] for info in infos] == [LIMIT, LIMIT]
            ends.append(step)
    assert ends == [LIMIT, 2 * LIMIT]
    # an adapter asked for another limit replaces the default one, not an explicit one
    short = SB3VecEnvAdapter(OffshoreCraneVectorEnv(num_envs=2), max_episode_steps=25)
    assert short.venv.max_episode_steps == 25
    with pytest.raises(ValueError, match="max_episode_steps"):
        SB3VecEnvAdapter(OffshoreCraneVectorEnv(num_envs=2, max_episode_steps=40),
                         max_episode_steps=25)
