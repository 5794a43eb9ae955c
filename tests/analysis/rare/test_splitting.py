"""Splitting internals: a clone on its parent's stream is its parent; bad input."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from analysis.rare import (
    OscillatorProblem,
    SeaProblem,
    ThresholdUnreachableError,
    multilevel_splitting,
    subset_simulation,
)
from analysis.rare.ams import _Particles
from offshore_gym import BargeParams, CraneParams, WaveForcing
from offshore_gym.rng import key_from_seed, path_streams


@pytest.mark.parametrize("forcing", [WaveForcing(sigma=0.01),
                                     WaveForcing(noise="jonswap", hs=2.0, tp=9.0,
                                                 n_harmonics=8)])
def test_a_branch_on_the_parents_stream_reproduces_the_parent(forcing):
    """The stored path state (z, t, stream position, phases) is the whole Markov state."""
    prob = SeaProblem(CraneParams(), forcing, horizon=40.0)
    key = key_from_seed(0)
    parts = _Particles(prob, key, 6)
    streams = path_streams(key, 0, 6)
    rows = np.array([1, 3, 4])
    branch = np.array([0, 17, 60])
    traj, score = parts.traj[rows].copy(), parts.score[rows].copy()
    for i, b in enumerate(branch):
        traj[i, b + 1:] = np.nan
        score[i, b + 1:] = np.nan
    phases = parts.phases[rows] if parts.phases is not None else None
    parts.run(traj, score, branch, streams[rows], phases)
    np.testing.assert_array_equal(traj, parts.traj[rows])
    np.testing.assert_array_equal(score, parts.score[rows])


def test_clones_are_independent_after_branching():
    prob = OscillatorProblem(horizon=5.0)
    parts = _Particles(prob, key_from_seed(1), 4)
    before = parts.traj.copy()
    parts.clone(np.array([0, 1]), np.array([2, 2]), level=float(parts.score[2, -1]) / 2)
    b = int(np.argmax(before[2, :, 0] ** 2 > 0))  # both branch where parent 2 passes the level
    np.testing.assert_array_equal(parts.traj[:2, :b + 1], before[[2, 2], :b + 1])
    assert not np.array_equal(parts.traj[0, -1], parts.traj[1, -1])
    np.testing.assert_array_equal(parts.root[:2], [2, 2])


def test_bad_arguments_name_themselves():
    prob = OscillatorProblem(horizon=2.0)
    with pytest.raises(ValueError, match="k must be smaller than n_particles=10"):
        multilevel_splitting(prob, 1.0, n_particles=10, k=10)
    with pytest.raises(ValueError, match="k must be"):
        multilevel_splitting(prob, 1.0, n_particles=10, k=0)
    with pytest.raises(ValueError, match="batches"):
        multilevel_splitting(prob, 1.0, n_particles=10, k=1, batches=1)
    with pytest.raises(ValueError, match="max_iterations"):
        multilevel_splitting(prob, 1.0, max_iterations=0)
    # a total budget cut into batches: k must stay below each batch's size
    from analysis.rare.ams import batch_sizes

    assert batch_sizes(200, 20) == (20, 2, 10) and batch_sizes(100, 10) == (20, 2, 5)
    with pytest.raises(ValueError, match="k must be smaller than n_particles=10"):
        batch_sizes(10, 10)
    with pytest.raises(ValueError, match="k=590 kills 59 of the 59 particles"):
        batch_sizes(599, 590)
    with pytest.raises(ValueError, match="max_levels"):
        subset_simulation(prob, 1.0, max_levels=0)
    with pytest.raises(ValueError, match="p0"):
        subset_simulation(prob, 1.0, p0=0.7)
    with pytest.raises(ValueError, match="threshold"):
        subset_simulation(prob, float("nan"))


def test_a_deterministic_sea_cannot_reach_a_threshold():
    prob = SeaProblem(BargeParams(), WaveForcing(noise="none"), horizon=40.0)
    with pytest.raises(ThresholdUnreachableError, match="does not depend on the noise"):
        multilevel_splitting(prob, 10.0, n_particles=10, k=1)
    with pytest.raises(ThresholdUnreachableError, match="no random input"):
        subset_simulation(prob, 10.0)


class _Clipped(OscillatorProblem):
    """A score bounded by 0.3: thresholds above it are unreachable."""

    def coordinate(self, z, k):
        return np.minimum(np.abs(z[:, 0]), 0.3)

    def scores_given(self, u):
        return np.minimum(super().scores_given(u), 0.3)


def test_a_bounded_score_is_detected_by_the_stalled_levels():
    prob = _Clipped(horizon=5.0)
    with pytest.raises(ThresholdUnreachableError, match="threshold=0.5"):
        subset_simulation(prob, 0.5, n_samples=200, max_stall=2)
    with pytest.raises(ThresholdUnreachableError, match="threshold=0.5"):
        multilevel_splitting(prob, 0.5, n_particles=10, k=1, max_stall=5)


class _Interrupting(OscillatorProblem):
    def __init__(self, after: int) -> None:
        super().__init__(horizon=5.0)
        self.calls, self.after = 0, after

    def scores_given(self, u):
        self.calls += 1
        if self.calls > self.after:
            raise KeyboardInterrupt
        return super().scores_given(u)

    def advance(self, z, k, streams, phases):
        self.calls += 1
        if self.calls > self.after:
            raise KeyboardInterrupt
        super().advance(z, k, streams, phases)


def test_an_interrupted_run_returns_what_it_finished():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        res = subset_simulation(_Interrupting(15), 2.0, n_samples=200)
        assert not res.completed and res.n_levels == 2
        assert res.estimate.estimate == pytest.approx(0.01)  # p0^2 of the levels finished
        res = multilevel_splitting(_Interrupting(250 + 600), 2.0, n_particles=10, k=1,
                                   batches=2)
    assert not res.completed and res.n_levels >= 1
    # the estimate is that of P(score > levels[-1]), from the iterations committed
    assert res.estimate.estimate == pytest.approx(np.prod(res.conditional))
    assert res.levels[-1] < 2.0 and res.batch_estimates.size == 2
