"""The closed-loop LSL's kernel (``closed_loop_kernels.closed_loop_run``: hold, moment
equations, exceedance masses and bookkeeping per control interval) against the NumPy
reference (``ClosedLoopLSL(kernel=False)``), in both of its modes: a linear feedback's
whole horizon in one call, and any other policy linearized in Python at each control step."""

from __future__ import annotations

import math

import gymnasium
import numpy as np
import pytest

import offshore_gym  # noqa: F401
from analysis.risk.closed_loop import ClosedLoopLSL, LinearFeedback, policy_observations
from analysis.risk.closed_loop_mlp import MLPPolicy
from offshore_gym.forcing import WaveForcing

# stabilising hand gain (user order X, X', alpha, alpha') with a feedforward on (cos, sin)
K = np.array([[0.2, 0.4, 0.0, 0.0], [0.0, 0.0, 4.0, 8.0]])
K_W = np.array([[0.1, -0.2], [0.05, 0.3]])
FILTERED = {"wave_amplitude": 0.0, "noise": "filtered", "noise_intensity": 8.4e6,
            "filter_frequency": 0.59, "filter_damping": 0.1}
KEYS = ("mean", "std", "sea_force_std", "peak", "crossings", "risk")


class Wrapped:
    """A policy the LSL linearizes in Python at each control step (not a LinearFeedback)."""

    def __init__(self, inner):
        self.inner = inner

    def linearize(self, obs):
        return self.inner.linearize(obs)


def _mlp(seed: int, gain: float) -> MLPPolicy:
    # a tanh MLP 6 -> 16 -> 16 -> 2 in float64 whose actions reach the clip (gain)
    rng = np.random.default_rng(seed)
    widths = [6, 16, 16, 2]
    layers = [(gain * rng.normal(size=(o, i)) / math.sqrt(i), 0.1 * rng.normal(size=o))
              for i, o in zip(widths[:-1], widths[1:], strict=True)]
    return MLPPolicy(layers, "tanh", np.array([2.0, 0.5, 0.05, 0.05, 1.0, 1.0]), n_mech=4)


def _env(name: str):
    if name == "white":
        return gymnasium.make("OffshoreCrane-v0", max_tagline=2.5e5, sigma=0.08).unwrapped
    if name == "filtered":
        return gymnasium.make("OffshoreCrane-v0", max_tagline=2.5e5,
                              forcing=WaveForcing(**FILTERED)).unwrapped
    return gymnasium.make("OffshoreCraneIrregular-v1").unwrapped


def _obs(task, n: int, seed: int) -> np.ndarray:
    # states around the equilibrium, some swinging near the limits (uncertain risks)
    rng = np.random.default_rng(seed)
    z = task.z_eq + rng.normal(size=(n, 4)) * np.array([1.0, 0.04, 0.3, 0.04])
    return policy_observations(task, z, rng.uniform(0, 20.0, n))


def _close(fast: dict, ref: dict) -> None:
    # the same equations in another summation order: float rounding, amplified by at most
    # 60 RK4 steps of a stable closed loop
    for key in KEYS:
        scale = max(float(np.max(np.abs(ref[key]))), 1e-300)
        np.testing.assert_allclose(fast[key], ref[key], rtol=1e-9, atol=1e-12 * scale,
                                   err_msg=key)


@pytest.mark.parametrize("sea", ["white", "filtered", "jonswap"])
def test_kernel_matches_reference_for_a_policy_linearized_per_step(sea):
    env = _env(sea)
    obs = _obs(env.task, 12, seed=1)
    pol = _mlp(0, gain=3.0)
    fast = ClosedLoopLSL(env, pol, 8.0).profile(obs)
    ref = ClosedLoopLSL(env, pol, 8.0, kernel=False).profile(obs)
    _close(fast, ref)
    assert np.any((ref["risk"] > 0.01) & (ref["risk"] < 0.99))  # the masses are exercised
    env.close()


@pytest.mark.parametrize("sea", ["white", "jonswap"])
def test_linear_feedback_in_one_call_equals_the_per_step_path(sea):
    # the whole horizon in one kernel call (the gains inside) against the same feedback
    # linearized in Python at each control step, and both against the reference
    env = _env(sea)
    obs = _obs(env.task, 10, seed=2)
    pol = LinearFeedback(K, K_W)
    one = ClosedLoopLSL(env, pol, 12.0, substeps=2).profile(obs)
    per = ClosedLoopLSL(env, Wrapped(pol), 12.0, substeps=2).profile(obs)
    ref = ClosedLoopLSL(env, pol, 12.0, substeps=2, kernel=False).profile(obs)
    _close(one, per)
    _close(one, ref)
    env.close()


def test_saturated_policy_and_the_clip_moments():
    # a high-gain MLP saturates: the held force's mean is E[sat v] (not sat E[v]) and its
    # variance Var(sat v); the reference computes clip_moments with scipy's ndtr
    env = _env("white")
    obs = _obs(env.task, 8, seed=3)
    pol = _mlp(4, gain=12.0)
    v, _ = pol.linearize(obs)
    assert np.mean(np.abs(v) > 1.0) > 0.3
    _close(ClosedLoopLSL(env, pol, 6.0).profile(obs),
           ClosedLoopLSL(env, pol, 6.0, kernel=False).profile(obs))
    env.close()


def test_barge_single_actuator_in_both_modes():
    e = gymnasium.make("OffshoreBarge-v0", sigma=0.05).unwrapped
    task = e.task
    z = task.z_eq[None, :] + np.array([[1.0, 0.0], [0.5, 0.2], [-2.0, 0.3]])
    obs = policy_observations(task, z, np.array([0.0, 3.0, 7.0]))
    pol = LinearFeedback(np.array([[0.3, 0.5]]), np.array([[0.2, -0.1]]))
    ref = ClosedLoopLSL(e, pol, 10.0, kernel=False).profile(obs)
    _close(ClosedLoopLSL(e, pol, 10.0).profile(obs), ref)
    _close(ClosedLoopLSL(e, Wrapped(pol), 10.0).profile(obs), ref)
    e.close()


def test_start_outside_the_limits_counts_at_once():
    # a state beyond the sway limit: peak 1 from the start, in the kernel as in the reference
    env = _env("white")
    task = env.task
    z = np.repeat(task.z_eq[None, :], 2, axis=0)
    z[0, task.alpha_col] = 1.5 * task.alpha_crit
    obs = policy_observations(task, z, np.zeros(2))
    fast = ClosedLoopLSL(env, Wrapped(LinearFeedback(K)), 2.0).profile(obs)
    ref = ClosedLoopLSL(env, LinearFeedback(K), 2.0, kernel=False).profile(obs)
    assert fast["peak"][0] == 1.0 and fast["risk"][0] == 1.0
    _close(fast, ref)
    env.close()



def test_a_subclass_with_its_own_linearize_is_linearized_per_step():
    # the one-call horizon is for LinearFeedback's own linearize; a subclass that changes
    # it (here: twice the gain in the linearization only) must be served per step
    class Doubled(LinearFeedback):
        def linearize(self, obs):
            v, jac = super().linearize(obs)
            return 2.0 * v, 2.0 * jac

    env = _env("white")
    obs = _obs(env.task, 6, seed=6)
    got = ClosedLoopLSL(env, Doubled(K, K_W), 6.0).profile(obs)
    _close(got, ClosedLoopLSL(env, LinearFeedback(2.0 * K, 2.0 * K_W), 6.0).profile(obs))
    assert not np.allclose(got["mean"], ClosedLoopLSL(env, LinearFeedback(K, K_W), 6.0)
                           .profile(obs)["mean"])
    env.close()


@pytest.mark.parametrize("kernel", [True, False])
@pytest.mark.parametrize("k", [np.array([[0.3, 0.5]]), K[:1], np.vstack([K, K[:1]])])
def test_a_feedback_of_another_shape_is_a_named_error_in_both_modes(k, kernel):
    # the crane needs K (2, 4): a barge gain (1, 2), one actuator (1, 4) or three (3, 4)
    # made the one-call kernel read past the gains (a number or a non-finite Gaussian)
    env = _env("white")
    obs = _obs(env.task, 3, seed=7)
    with pytest.raises(ValueError, match=r"expected .*2, 4\)"):
        ClosedLoopLSL(env, LinearFeedback(k), 4.0, kernel=kernel)(obs)
    env.close()


def test_a_feedback_whose_pre_clip_is_overridden_is_linearized_per_step():
    # LinearFeedback.linearize reads self.pre_clip: a subclass adding an offset there (or an
    # instance whose pre_clip is replaced) is not the gains alone, so it is served per step
    class Offset(LinearFeedback):
        def pre_clip(self, obs):
            return super().pre_clip(obs) + 0.3

    env = _env("white")
    obs = _obs(env.task, 5, seed=8)
    pol = Offset(K, K_W)
    got = ClosedLoopLSL(env, pol, 6.0).profile(obs)
    _close(got, ClosedLoopLSL(env, pol, 6.0, kernel=False).profile(obs))
    inst = LinearFeedback(K, K_W)
    inst.pre_clip = pol.pre_clip
    _close(ClosedLoopLSL(env, inst, 6.0).profile(obs), got)
    assert not np.allclose(got["mean"], ClosedLoopLSL(env, LinearFeedback(K, K_W), 6.0)
                           .profile(obs)["mean"])
    env.close()


@pytest.mark.parametrize("sea", ["white", "jonswap"])
def test_parallel_build_is_bit_for_bit_the_serial_one(sea):
    # every observation's Gaussian is advanced on its own, so the prange build must give the
    # serial kernel's bits exactly, on one thread and on all of numba's threads, in both the
    # one-call (linear feedback) and the per-step (MLP) mode
    import numba

    env = _env(sea)
    obs = _obs(env.task, 9, seed=9)
    threads = numba.get_num_threads()
    try:
        for pol in (LinearFeedback(K, K_W), _mlp(5, gain=3.0)):
            serial = ClosedLoopLSL(env, pol, 6.0, parallel=False).profile(obs)
            for n in sorted({1, threads}):
                numba.set_num_threads(n)
                par = ClosedLoopLSL(env, pol, 6.0, parallel=True).profile(obs)
                for key in KEYS:
                    assert np.array_equal(par[key], serial[key]), (key, n)
    finally:
        numba.set_num_threads(threads)
    env.close()


def test_the_automatic_choice_of_build_and_a_bad_parallel_value():
    from analysis.risk.closed_loop import PARALLEL_WORK
    from analysis.risk.closed_loop_kernels import closed_loop_run, closed_loop_run_parallel

    env = _env("white")
    est = ClosedLoopLSL(env, LinearFeedback(K, K_W), 6.0)
    import numba

    many = numba.get_num_threads() > 1
    assert est._kernel_for(PARALLEL_WORK) is (closed_loop_run_parallel if many
                                              else closed_loop_run)
    assert est._kernel_for(PARALLEL_WORK - 1) is closed_loop_run
    assert ClosedLoopLSL(env, LinearFeedback(K, K_W), 6.0, parallel=True)._kernel_for(1) is \
        closed_loop_run_parallel
    with pytest.raises(TypeError, match="parallel.*'yes'"):
        ClosedLoopLSL(env, LinearFeedback(K, K_W), 6.0, parallel="yes")
    env.close()
