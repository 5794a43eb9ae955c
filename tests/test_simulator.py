"""The batched simulator: reproducibility under threads and chunking, bad input, errors."""

from __future__ import annotations

import math

import numba
import numpy as np
import pytest

from offshore_gym import (
    BargeParams,
    CraneParams,
    NonFiniteStateError,
    Simulator,
    WaveForcing,
)
from offshore_gym.rng import key_from_seed, path_streams

# (model, forcing, scheme): every noise model, both models.  dt = 0.1 s is not a binary
# fraction, so the step times are not exact in floating point.
CASES = [
    pytest.param(BargeParams(), WaveForcing(sigma=0.01), "heun", id="barge-white-heun"),
    pytest.param(CraneParams(), WaveForcing(sigma=0.01), "heun", id="crane-white-heun"),
    pytest.param(BargeParams(), WaveForcing(noise="jonswap", hs=2.5, tp=9.0, n_harmonics=16),
                 "rk4", id="barge-jonswap-rk4"),
    pytest.param(CraneParams(), WaveForcing(noise="jonswap", hs=2.5, tp=9.0, n_harmonics=16),
                 "rk4", id="crane-jonswap-rk4"),
    pytest.param(CraneParams(), WaveForcing(noise="filtered", sigma=0.01), "heun",
                 id="crane-filtered-heun"),
    pytest.param(BargeParams(), WaveForcing(noise="filtered", sigma=0.01), "heun",
                 id="barge-filtered-heun"),
]
N, STEPS = 37, 150  # 37 paths: several blocks of 8 and a partial one


def start_states(sim: Simulator, rng: np.random.Generator) -> np.ndarray:
    z = np.zeros((N, sim.n_states))
    z[:, 0] = rng.uniform(-2, 2, N)
    z[:, sim.n_mech // 2] = rng.uniform(-0.5, 0.5, N)
    if sim.n_mech == 4:
        z[:, 1] = rng.uniform(-0.2, 0.2, N)
    return z


@pytest.mark.parametrize("params, forcing, scheme", CASES)
def test_invariance_to_threads_and_chunking(params, forcing, scheme, rng):
    sim = Simulator(params, forcing, dt=0.1, scheme=scheme)
    z0 = start_states(sim, rng)
    u = np.column_stack([rng.uniform(-1e5, 1e5, N), rng.uniform(-1e4, 1e4, N)])
    whole = sim.run(z0, n_steps=STEPS, seed=9, u=u)
    assert np.all(np.isfinite(whole.final)) and np.any(whole.final != z0)
    # thread count
    old = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        one = sim.run(z0, n_steps=STEPS, seed=9, u=u)
        numba.set_num_threads(min(2, numba.config.NUMBA_NUM_THREADS))
        two = sim.run(z0, n_steps=STEPS, seed=9, u=u)
    finally:
        numba.set_num_threads(old)
    np.testing.assert_array_equal(one.final, whole.final)
    np.testing.assert_array_equal(two.final, whole.final)
    # paths cut in two (not at a block boundary of the kernel)
    h = N // 2
    lo = sim.run(z0[:h], n_steps=STEPS, seed=9, u=u[:h])
    hi = sim.run(z0[h:], n_steps=STEPS, seed=9, u=u[h:], path_offset=h)
    np.testing.assert_array_equal(np.vstack([lo.final, hi.final]), whole.final)
    np.testing.assert_array_equal(np.vstack([lo.max_abs, hi.max_abs]), whole.max_abs)
    # time cut in two pieces via step0, and in many recording intervals
    k = 61
    first = sim.run(z0, n_steps=k, seed=9, u=u)
    second = sim.run(first.final, n_steps=STEPS - k, seed=9, u=u, step0=k)
    np.testing.assert_array_equal(second.final, whole.final)
    assert second.times[-1] == pytest.approx(STEPS * 0.1, rel=1e-14)
    recorded = sim.run(z0, n_steps=STEPS, seed=9, u=u, record_every=7)
    np.testing.assert_array_equal(recorded.final, whole.final)
    np.testing.assert_array_equal(recorded.max_abs, whole.max_abs)
    # the low-level advance() of the environments, in pieces
    z = z0.copy()
    key = key_from_seed(9)
    phases = sim.phases(key, 0, N)
    bad = np.empty(N, dtype=np.int64)
    streams = path_streams(key, 0, N)
    for s0, m in ((0, 50), (50, 1), (51, STEPS - 51)):
        sim.advance(z, step0=s0, n_steps=m, streams=streams, u=u, phases=phases, bad=bad)
    np.testing.assert_array_equal(z, whole.final)
    # another seed gives other paths (unless there is no randomness)
    other = sim.run(z0, n_steps=STEPS, seed=10, u=u)
    assert np.all(other.final != whole.final)


def test_recording_and_max_abs(rng):
    sim = Simulator(CraneParams(), WaveForcing(sigma=0.01))
    res = sim.run([1.0, 0.1, 0.0, 0.0], n_paths=16, n_steps=128, record_every=1, seed=2)
    assert res.states.shape == (129, 16, 4) and res.times.shape == (129,)
    np.testing.assert_allclose(res.times, np.arange(129) * sim.dt, rtol=1e-14)
    np.testing.assert_array_equal(res.max_abs, np.abs(res.states).max(axis=0))
    np.testing.assert_array_equal(res.states[-1], res.final)
    assert res.completed
    res2 = sim.run([1.0, 0.1, 0.0, 0.0], n_paths=16, n_steps=128, record_every=32, seed=2,
                   record=False)
    assert res2.states is None and res2.times.shape == (5,)
    np.testing.assert_array_equal(res2.final, res.final)
    # stream() yields the same ensemble at the same times
    got = [(t, z.copy()) for t, z in sim.stream([1.0, 0.1, 0.0, 0.0], n_paths=16,
                                                  n_steps=128, record_every=32, seed=2)]
    assert [t for t, _ in got] == pytest.approx(list(res.times[::32]))
    np.testing.assert_array_equal(got[-1][1], res.final)
    assert sim.steps_per_period() == 64 and sim.n_states == 4 and sim.n_mech == 4


def test_control_broadcast_and_effect():
    sim = Simulator(CraneParams(), WaveForcing(noise="none"))
    z0 = [0.0, 0.0, 0.0, 0.0]
    a = sim.run(z0, n_paths=3, n_steps=64, u=[2e5, 1e4]).final
    b = sim.run(z0, n_paths=3, n_steps=64, u=np.tile([2e5, 1e4], (3, 1))).final
    c = sim.run(z0, n_paths=3, n_steps=64).final
    np.testing.assert_array_equal(a, b)
    assert np.all(a[:, 0] > c[:, 0])  # a forward thrust pushes the barge forward
    # the tagline pulls the load forward (+alpha) and the barge back
    d = sim.run(z0, n_paths=1, n_steps=8, u=[0.0, 1e5]).final
    e = sim.run(z0, n_paths=1, n_steps=8).final
    assert d[0, 1] > e[0, 1] and d[0, 0] < e[0, 0]


def test_default_scheme_and_step():
    assert Simulator(BargeParams(), WaveForcing(sigma=0.01)).scheme.name == "rk4"
    assert Simulator(BargeParams()).scheme.name == "rk4"
    assert Simulator(BargeParams(), WaveForcing(noise="jonswap", hs=2, tp=9)).scheme.name == "rk4"
    assert Simulator(BargeParams()).dt == 8.0 / 64
    assert Simulator(CraneParams(), WaveForcing(noise="filtered", sigma=0.01)).n_states == 6


def test_step_size_check_is_the_stability_limit():
    """max_stable_dt is where the first linearized mode starts to grow (or the accuracy
    bound |lambda| dt <= 1, Omega dt <= 1)."""
    for scheme in ("euler_maruyama", "heun", "rk4"):
        for params in (BargeParams(), CraneParams()):
            sim = Simulator(params, WaveForcing(noise="none"), dt=0.01, scheme=scheme)
            lam = sim.linear_eigenvalues()
            h = sim.max_stable_dt()
            assert np.all(sim.scheme.amplification(h * lam) <= 1 + 1e-12)
            at_bound = max(np.max(np.abs(lam)), sim.forcing.omega) * h
            grows = np.any(sim.scheme.amplification(1.001 * h * lam) > 1 + 1e-12)
            assert grows or at_bound == pytest.approx(1.0, rel=1e-9)
            Simulator(params, WaveForcing(noise="none"), dt=h, scheme=scheme)
            with pytest.raises(ValueError, match=r"dt=.* too large"):
                Simulator(params, WaveForcing(noise="none"), dt=1.01 * h, scheme=scheme)
    # Euler-Maruyama is unstable on the lightly damped surge mode at the default step
    with pytest.raises(ValueError, match=r"dt=0.125 s is too large for scheme 'euler_maruyama'"):
        Simulator(BargeParams(), WaveForcing(sigma=0.01), scheme="euler_maruyama")
    # the criterion itself: EM's |1 + h lambda| <= 1 for lambda = -zeta w +- i w sqrt(1-z^2)
    # means h <= 2 zeta / omega
    # (linearized at rest: no drift force, no cubic stiffening)
    p = BargeParams(drag_coefficient=0.0, c3=0.0)
    zeta = p.radiation_damping / (2 * p.surge_mass * p.natural_frequency)
    calm = WaveForcing(wave_amplitude=0.0, p_d=0.0, noise="none")
    h = Simulator(p, calm, dt=0.01, scheme="euler_maruyama").max_stable_dt()
    # (the bisection admits |R| <= 1 + 1e-12, which moves the bound by ~1e-10 s)
    assert h == pytest.approx(2 * zeta / p.natural_frequency, rel=1e-7)


def test_bad_constructor_arguments():
    # (RK4 with white noise is accepted: the noise force is held constant over a step, see
    # tests/test_sde_orders.py for its strong and weak orders)
    assert Simulator(BargeParams(), WaveForcing(sigma=0.01), scheme="rk4").scheme.stochastic
    with pytest.raises(ValueError, match=r"scheme must be one of .* got 'milstein'"):
        Simulator(BargeParams(), scheme="milstein")
    for dt in (0.0, -0.1, math.nan, math.inf, "0.1"):
        with pytest.raises(ValueError, match=r"dt must be a positive finite number"):
            Simulator(BargeParams(), dt=dt)
    with pytest.raises(TypeError, match="forcing must be a WaveForcing"):
        Simulator(BargeParams(), {"sigma": 0.01})  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="params must be BargeParams"):
        Simulator("barge")  # type: ignore[arg-type]


def test_bad_run_arguments():
    sim = Simulator(CraneParams(), WaveForcing(sigma=0.01))
    z0 = np.zeros(4)
    cases = [
        (dict(z0=np.zeros(3)), r"z0 must have shape \(4,\) or \(N, 4\), got \(3,\)"),
        (dict(z0=np.zeros((5, 3))), r"z0 must have shape .* got \(5, 3\)"),
        (dict(z0=np.zeros((2, 2, 4))), r"z0 must have shape"),
        (dict(z0=np.zeros((5, 4)), n_paths=4), r"z0 has 5 rows but n_paths=4"),
        (dict(z0=[0.0, math.nan, 0.0, 0.0]), r"z0 must be finite"),
        (dict(u=[1.0, 2.0, 3.0]), r"u must have shape \(2,\), \(1, 2\) or \(1, 2\), got \(3,\)"),
        (dict(u=np.zeros((3, 2))), r"u must have shape .* got \(3, 2\)"),
        (dict(u=[math.nan, 0.0]), r"u must be finite"),
        (dict(n_steps=-1), r"n_steps must be a non-negative integer, got -1"),
        (dict(n_steps=2.5), r"n_steps must be a non-negative integer, got 2.5"),
        (dict(n_steps=10, record_every=0), r"record_every must be positive"),
        (dict(n_steps=10, record_every=-2), r"record_every must be a non-negative integer"),
    ]
    for kwargs, pattern in cases:
        args = dict(z0=z0, n_steps=4) | kwargs
        with pytest.raises(ValueError, match=pattern):
            sim.run(args.pop("z0"), **args)
    with pytest.raises(TypeError, match="unexpected keyword arguments \\['t_end'\\]"):
        sim.run(z0, n_steps=4, t_end=3.0)
    with pytest.raises(ValueError, match="max_abs must have shape"):
        next(sim.stream(z0, n_steps=4, max_abs=np.zeros((1, 2))))
    # zero steps: just the start
    res = sim.run(z0, n_steps=0, n_paths=3)
    assert res.times.tolist() == [0.0] and np.all(res.final == 0.0)


def test_blow_up_raises_with_time_and_state():
    sim = Simulator(BargeParams(), WaveForcing(noise="none"))
    z0 = np.array([[0.5, 0.0], [1.0e105, 0.0], [0.0, 0.0]])  # c3 X^3 overflows
    with pytest.raises(NonFiniteStateError, match=r"path 1 became non-finite between "
                       r"t=0.5 s and t=0.75 s .*last finite recorded state is "
                       r"\[1e\+105, 0.0\]") as info:
        sim.run(z0, n_steps=40, record_every=2, step0=4)
    assert isinstance(info.value, FloatingPointError)
    with pytest.raises(NonFiniteStateError, match=r"path 3 is not finite at t=1.25 s: state"):
        sim.advance(z0.copy(), step0=0, n_steps=10, streams=path_streams(key_from_seed(0), 2, 3),
                    u=np.zeros((1, 2)),
                    phases=sim.phases(key_from_seed(0), 2, 3), bad=np.empty(3, np.int64),
                    path_offset=2)
    # a crane with an absurd swing rate
    crane = Simulator(CraneParams(), WaveForcing(noise="none"))
    with pytest.raises(NonFiniteStateError, match="path 0"):
        crane.run([0.0, 0.0, 1e160, 0.0], n_steps=64)


def test_keyboard_interrupt_keeps_what_finished():
    sim = Simulator(CraneParams(), WaveForcing(sigma=0.01))
    full = sim.run([1.0, 0.0, 0.0, 0.0], n_paths=8, n_steps=100, record_every=10, seed=4)
    seen = []

    def callback(t, z):
        seen.append(t)
        if len(seen) == 4:
            raise KeyboardInterrupt

    with pytest.warns(RuntimeWarning, match="interrupted at t=3.75"):
        res = sim.run([1.0, 0.0, 0.0, 0.0], n_paths=8, n_steps=100, record_every=10, seed=4,
                      callback=callback)
    assert not res.completed
    np.testing.assert_array_equal(res.times, full.times[:4])
    assert res.states.shape == (4, 8, 4)
    np.testing.assert_array_equal(res.states, full.states[:4])
    np.testing.assert_array_equal(res.final, full.states[3])
    assert np.all(res.max_abs <= full.max_abs)
