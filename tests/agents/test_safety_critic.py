"""Safety critic: the future-exceedance labels, a calibrated fit of a known probability,
save / load."""

from __future__ import annotations

import numpy as np
import pytest

from agents.safety_critic import SafetyCritic, future_exceedance_labels


def test_labels_by_hand():
    # one env, 8 steps, cost at row 5, truncation at row 7; window of 3 rows
    cost = np.zeros((8, 1))
    cost[5] = 1
    trunc = np.zeros((8, 1), dtype=bool)
    trunc[7] = True
    lab = future_exceedance_labels(cost, np.zeros((8, 1), bool), trunc, 3)[:, 0]
    # rows 3, 4, 5 see the cost within 3 rows; rows 0-2 see 3 clean rows; row 6: window
    # [6, 7, 8) complete at the truncation row 7? no: row 8 is beyond the episode -> censored
    np.testing.assert_array_equal(lab, [0, 0, 0, 1, 1, 1, -1, -1])
    # a termination counts as a cost, and windows do not cross episode ends
    term = np.zeros((6, 1), bool)
    term[2] = True
    lab = future_exceedance_labels(np.zeros((6, 1)), term, np.zeros((6, 1), bool), 2)[:, 0]
    np.testing.assert_array_equal(lab[:3], [0, 1, 1])
    np.testing.assert_array_equal(lab[3:], [0, 0, -1])  # row 5: the window runs past the data


def test_fit_recovers_a_known_probability():
    rng = np.random.default_rng(0)
    n = 20000
    obs = rng.normal(size=(n, 2))
    p = 1.0 / (1.0 + np.exp(-(2.0 * obs[:, 0] - 1.0)))
    y = (rng.uniform(size=n) < p).astype(float)
    critic = SafetyCritic([1.0, 1.0], hidden=(16,), seed=0)
    critic.fit(obs, y, epochs=10)
    test = rng.normal(size=(2000, 2))
    truth = 1.0 / (1.0 + np.exp(-(2.0 * test[:, 0] - 1.0)))
    pred = critic(test)
    # 16k Bernoulli samples: the fitted probability within 0.05 RMS of the truth
    assert np.sqrt(np.mean((pred - truth) ** 2)) < 0.05
    # calibrated on average: mean forecast vs mean truth
    assert abs(pred.mean() - truth.mean()) < 0.02


def test_save_load_roundtrip(tmp_path):
    critic = SafetyCritic([2.0, 3.0], hidden=(4,), seed=1)
    critic.platt = (1.5, -0.2)
    critic.save(tmp_path / "critic")
    back = SafetyCritic.load(tmp_path / "critic")
    x = np.array([[0.1, -0.3], [1.0, 2.0]])
    np.testing.assert_allclose(back(x), critic(x))
    with pytest.raises(FileNotFoundError, match="nothere"):
        SafetyCritic.load(tmp_path / "nothere")
    with pytest.raises(ValueError, match="scale"):
        SafetyCritic([1.0, -1.0])


def test_rollout_dataset_bad_input():
    from agents.safety_critic import rollout_dataset

    def lqr_like(obs):
        return np.zeros((obs.shape[0], 2), np.float32)

    for h in (0.0, -5.0):
        with pytest.raises(ValueError, match="horizon"):
            rollout_dataset("OffshoreCraneLimitedTagline-v1", lqr_like, h, n_envs=2, n_steps=4)

    def nan_policy(obs):
        return np.full((obs.shape[0], 2), np.nan, np.float32)

    with pytest.raises(FloatingPointError, match="non-finite"):
        rollout_dataset("OffshoreCraneLimitedTagline-v1", nan_policy, 2.0, n_envs=2, n_steps=4)
