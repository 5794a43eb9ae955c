"""Subset simulation and splitting agree with plain Monte Carlo on the project models."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import offshore_gym  # noqa: F401  (registers the environments)
from agents.lqr import LQRController
from analysis.rare import SeaProblem, monte_carlo, multilevel_splitting, subset_simulation
from analysis.rare.montecarlo import path_scores
from offshore_gym import BargeParams, CraneParams, WaveForcing
from offshore_gym.rng import key_from_seed

FORCING = WaveForcing(sigma=0.01)


def _lqr_crane() -> SeaProblem:
    """The environment's LQR design (its Q, R, actuators) on the same sea."""
    env = gym.make("OffshoreCrane-v0", sigma="large")
    base = env.unwrapped
    ctrl = LQRController.from_env(env)
    return SeaProblem(base.params, base.forcing, horizon=80.0, policy=ctrl,
                      b_force=base.B_force, skip=24.0)


CASES = {
    "barge-zero": lambda: SeaProblem(BargeParams(), FORCING, horizon=80.0, skip=24.0),
    "crane-zero": lambda: SeaProblem(CraneParams(), FORCING, horizon=80.0, skip=24.0),
    "crane-lqr": _lqr_crane,
    "crane-filtered": lambda: SeaProblem(CraneParams(), WaveForcing(sigma=0.01,
                                                                     noise="filtered"),
                                         horizon=80.0, skip=24.0),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_rare_event_methods_agree_with_monte_carlo(case):
    prob = CASES[case]()
    # a threshold at p ~ 1e-2 from an independent pilot run
    pilot = path_scores(prob, key_from_seed(1000), 0, 1000)
    b = float(np.quantile(pilot, 0.99))
    n_mc = 6000
    mc = monte_carlo(prob, b, n_paths=n_mc, seed=1)
    p = mc.estimate.estimate
    assert 0.002 < p < 0.03
    runs = [subset_simulation(prob, b, n_samples=500, seed=2)]
    if prob.forcing.noise != "filtered":
        # with the smooth filtered noise the running max of a clone is often the value
        # copied at its branch step, and n = 100 particles can tie (extinction, estimate
        # 0, unbiased but useless at this size): splitting needs a finer score there
        runs.append(multilevel_splitting(prob, b, n_particles=20, k=2, batches=10, seed=3))
    for res in runs:
        # AMS's CoV is the between-batch one (10 batches: itself uncertain by a factor
        # [0.55, 1.45], analysis.rare.ams.cov_ratio_interval, hence the 1.5)
        cov = res.cov * (1.5 if res.method == "ams" else 1.0)
        sd = math.sqrt(p * (1 - p) / n_mc + (cov * res.estimate.estimate) ** 2)
        assert abs(res.estimate.estimate - p) <= 3.5 * sd, (res.method, res.estimate, p)
        assert res.path_steps > 0


def test_lqr_lowers_the_sway_exceedance():
    """|alpha| > 0.024 rad: certain without control, rare with the env's LQR."""
    zero, lqr = CASES["crane-zero"](), _lqr_crane()
    p_zero = monte_carlo(zero, 0.024, n_paths=500, seed=6).estimate
    p_lqr = subset_simulation(lqr, 0.024, n_samples=500, seed=7)
    assert p_lqr.n_levels >= 2 and p_lqr.estimate.estimate > 0.0
    assert p_lqr.estimate.high < 0.1 < p_zero.low
