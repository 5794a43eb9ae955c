"""Equations of motion: an independent oracle, energy, natural frequencies, limits, Jacobians."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy import linalg

from offshore_gym import BargeParams, CraneParams, Simulator, WaveForcing
from offshore_gym.models import energy, equilibrium, jacobian, rhs


def crane_rhs_oracle(p: CraneParams, z: np.ndarray, force: np.ndarray, u: np.ndarray):
    """Model B straight from MODEL.md section 2: solve M(Y) Y'' = q - k with linalg."""
    x, al, v, om = z.T
    ml, l = p.load_mass, p.rope_length
    m0 = p.surge_mass + ml
    mass = np.empty((len(x), 2, 2))
    mass[:, 0, 0], mass[:, 0, 1] = m0, l * ml * np.cos(al)
    mass[:, 1, 0], mass[:, 1, 1] = l * ml * np.cos(al), l**2 * ml
    k = np.stack([-l * ml * om**2 * np.sin(al), np.zeros_like(al)], axis=1)
    q1 = (-p.drag_factor * np.abs(v) * v - p.radiation_damping * v + p.mooring_force(x)
          + force + u[:, 0])
    q2 = -p.gravity * l * ml * np.sin(al) - p.sway_damping * om + u[:, 1] * l * np.cos(al)
    acc = np.linalg.solve(mass, (np.stack([q1, q2], axis=1) - k)[..., None])[..., 0]
    return np.column_stack([v, om, acc[:, 0], acc[:, 1]])


def random_states(rng, n, crane):
    if crane:
        z = rng.uniform([-5.0, -1.2, -2.0, -0.8], [5.0, 1.2, 2.0, 0.8], size=(n, 4))
    else:
        z = rng.uniform([-5.0, -2.0], [5.0, 2.0], size=(n, 2))
    force = rng.uniform(-3e6, 3e6, size=n)
    u = rng.uniform(-1e6, 1e6, size=(n, 2))
    return z, force, u


def test_rhs_matches_the_mass_matrix_oracle(rng):
    p = CraneParams(c2=3.0e4)
    z, force, u = random_states(rng, 200, crane=True)
    np.testing.assert_allclose(rhs(p, z, force, u), crane_rhs_oracle(p, z, force, u),
                               rtol=1e-10, atol=1e-14)
    # Model A: (m_p + a_x) X'' = mooring + drag + radiation + f_e + u_T (u_L ignored)
    b = p.barge()
    zb = z[:, [0, 2]]
    acc = (b.mooring_force(zb[:, 0]) - b.drag_factor * np.abs(zb[:, 1]) * zb[:, 1]
           - b.radiation_damping * zb[:, 1] + force + u[:, 0]) / b.surge_mass
    np.testing.assert_allclose(rhs(b, zb, force, u), np.column_stack([zb[:, 1], acc]),
                               rtol=1e-12, atol=1e-15)
    # single state in, single state out
    np.testing.assert_array_equal(rhs(p, z[3], force[3], u[3]), rhs(p, z, force, u)[3])


def test_rhs_rejects_bad_shapes():
    with pytest.raises(ValueError, match=r"z must have shape \(4,\) or \(N, 4\), got \(2,\)"):
        rhs(CraneParams(), np.zeros(2))
    with pytest.raises(TypeError, match="params must be BargeParams"):
        rhs({"mass": 1.0}, np.zeros(2))  # type: ignore[arg-type]


def test_power_balance(rng):
    """dH/dt = grad H . f equals the power of damping, wave force and control."""
    p = CraneParams(c2=2.0e4)
    z, force, u = random_states(rng, 100, crane=True)
    f = rhs(p, z, force, u)
    grad = np.empty_like(z)
    for j in range(4):
        h = 1e-6 * max(1.0, np.abs(z[:, j]).max())
        e = np.zeros(4)
        e[j] = h
        grad[:, j] = (energy(p, z + e) - energy(p, z - e)) / (2 * h)
    dhdt = np.sum(grad * f, axis=1)
    x, al, v, om = z.T
    power = ((force + u[:, 0]) * v - p.drag_factor * np.abs(v) ** 3 - p.radiation_damping * v**2
             + u[:, 1] * p.rope_length * np.cos(al) * om - p.sway_damping * om**2)
    scale = np.abs(force * v).max()
    np.testing.assert_allclose(dhdt, power, rtol=0, atol=1e-6 * scale)


def test_energy_drift_order(conservative_crane, calm):
    """Undamped, unforced Model B from a large swing: max |H(t) - H(0)| over 200 s shrinks
    with dt at RK4's order or faster.

    RK4 being of order 4 bounds the drift by C dt^4; on a (nearly) linear oscillation its
    amplification |R(i omega dt)|^2 = 1 - (omega dt)^6 / 72 + ... loses energy at a rate
    ~ dt^5, which is what dominates here (measured slope 5.0).  So the slope must be in
    [4 - 0.25, 5 + 0.25]; a third-order error anywhere would fail.  (Heun cannot be run
    undamped: |R(iy)| > 1, which the step-size check refuses.)
    """
    z0 = [3.0, 0.8, 0.0, 0.0]  # 3 m offset, 46 degree swing
    h0 = energy(conservative_crane, np.array(z0))
    drifts = []
    for dt in (0.05, 0.025):
        sim = Simulator(conservative_crane, calm, dt=dt, scheme="rk4")
        n = int(round(200.0 / dt))
        res = sim.run(z0, n_steps=n, record_every=n // 200)
        drifts.append(np.max(np.abs(energy(conservative_crane, res.states[:, 0]) - h0)))
    # small, and at the finer step still far above the roundoff of 8000 steps (~1e-12)
    assert drifts[0] / abs(h0) < 1e-4 and drifts[1] / abs(h0) > 1e-10
    slope = math.log2(drifts[0] / drifts[1])
    assert 3.75 < slope < 5.25, (drifts, slope)


def undamped_linear_crane(**kw) -> CraneParams:
    return CraneParams(c2=0.0, c3=0.0, drag_coefficient=0.0, radiation_damping=0.0,
                       sway_damping_ratio=0.0, **kw)


def modal_problem(p: CraneParams):
    """Generalized eigenproblem K phi = omega^2 M phi of the linearization at rest."""
    ml, l = p.load_mass, p.rope_length
    mass = np.array([[p.surge_mass + ml, l * ml], [l * ml, l**2 * ml]])
    stiff = np.diag([p.c1, p.gravity * l * ml])
    w2, phi = linalg.eigh(stiff, mass)  # phi^T M phi = I
    return np.sqrt(w2), phi, mass


@pytest.mark.parametrize("ratio, rope", [(0.05, 20.0), (0.3, 12.0), (1e-3, 40.0)])
def test_linear_frequencies_closed_form_vs_linear_algebra(ratio, rope):
    p = undamped_linear_crane(load_mass=ratio * 13.53e6, rope_length=rope)
    w = np.array(p.linear_frequencies())
    a, _ = jacobian(p, np.zeros(4))
    lam = np.linalg.eigvals(a)
    assert np.max(np.abs(lam.real)) < 1e-12 * np.max(np.abs(lam))
    np.testing.assert_allclose(np.sort(np.abs(lam.imag))[::2], w, rtol=1e-10)
    np.testing.assert_allclose(modal_problem(p)[0], w, rtol=1e-12)


def test_free_oscillation_frequencies(rng):
    """Simulated small free oscillation, projected onto the two modes: each modal
    coordinate oscillates at its linear frequency (period from zero crossings)."""
    p = undamped_linear_crane()
    w, phi, mass = modal_problem(p)
    q0 = np.array([1e-3, 1e-3])  # modal amplitudes; |alpha| stays ~1e-4 rad, linear regime
    y0 = phi @ q0
    dt, t_end = 0.05, 60 * 2 * math.pi / w[0]
    sim = Simulator(p, WaveForcing(wave_amplitude=0.0, p_d=0.0, noise="none"), dt=dt,
                    scheme="rk4")
    every = 4  # sampled every 0.2 s: >= 40 samples per period of the faster mode
    n = int(t_end / dt) // every * every
    res = sim.run(np.r_[y0, 0.0, 0.0], n_steps=n, record_every=every)
    y = res.states[:, 0, :2]
    q = y @ (mass @ phi)  # q = phi^T M y
    t = res.times
    ts = every * dt
    for j in range(2):
        s = q[:, j]
        idx = np.nonzero((s[:-1] > 0) & (s[1:] <= 0))[0]
        tc = t[idx] - s[idx] * ts / (s[idx + 1] - s[idx])  # linear interpolation
        period = (tc[-1] - tc[0]) / (len(tc) - 1)
        # the interpolation error of a crossing is below (omega ts)^2 ts / 8 = 2e-3 s,
        # spread over >= 60 periods; RK4's phase error is ~ (omega dt)^4/120 relative
        assert 2 * math.pi / period == pytest.approx(w[j], rel=2e-5)
        # and the other mode is not excited: the modes decouple
        assert np.max(np.abs(s)) == pytest.approx(q0[j], rel=1e-4)


def test_frequencies_tend_to_uncoupled_limits():
    """As m_l -> 0: omega -> sqrt(c1/M0) and sqrt(g/l), with an O(m_l) error."""
    errs = []
    for ratio in (1e-3, 1e-5):
        p = undamped_linear_crane(load_mass=ratio * 13.53e6)
        m0 = p.surge_mass + p.load_mass
        lim = np.array([math.sqrt(p.c1 / m0), math.sqrt(p.gravity / p.rope_length)])
        errs.append(np.max(np.abs(np.array(p.linear_frequencies()) / lim - 1)))
    assert errs[1] < 1e-5
    assert errs[0] / errs[1] == pytest.approx(100.0, rel=0.05)


def test_crane_reduces_to_barge_for_a_vanishing_load():
    """m_l = 1e-9 of the barge: X(t) is Model A's under the regular wave.  (The load itself
    still swings, driven by the barge's acceleration: alpha'' = -(X'' cos a + g sin a)/l.)"""
    b = BargeParams()
    c = CraneParams(load_mass=1e-9 * b.surge_mass)
    f = WaveForcing(noise="none")
    n = 10 * 64
    za = Simulator(b, f, scheme="rk4").run([1.0, 0.3], n_steps=n, record_every=8)
    zc = Simulator(c, f, scheme="rk4").run([1.0, 0.0, 0.3, 0.0], n_steps=n, record_every=8)
    xa, xc = za.states[:, 0, 0], zc.states[:, 0, 0]
    np.testing.assert_allclose(xc, xa, rtol=0, atol=1e-7 * np.max(np.abs(xa)))
    np.testing.assert_allclose(zc.states[:, 0, 2], za.states[:, 0, 1], rtol=0,
                               atol=1e-7 * np.max(np.abs(za.states[:, 0, 1])))
    # the swing is the driven pendulum's: check its equation on the recorded states
    zs = zc.states[:, 0]
    acc = rhs(c, zs)
    resid = c.rope_length * acc[:, 3] + acc[:, 2] * np.cos(zs[:, 1]) + c.gravity * np.sin(zs[:, 1])
    damp = c.sway_damping / (c.load_mass * c.rope_length) * zs[:, 3]
    np.testing.assert_allclose(resid, -damp, rtol=0, atol=1e-9 * np.max(np.abs(acc[:, 2])))


def test_crane_with_rigid_load_is_barge_with_lumped_mass():
    """alpha == 0 with the load's mass lumped into the barge.  At alpha = alpha' = 0 the
    momentum balance of the whole system is (m_p + a_x) X'' + m_l (X'' + l alpha'') =
    Model A's force; and a short, heavily damped rope (sqrt(g/l) >> the wave frequency)
    keeps alpha near 0, so X(t) follows Model A with mass m_p + a_x + m_l, the error
    shrinking with the rope length."""
    c = CraneParams(c2=1.0e4)
    rng = np.random.default_rng(5)
    z, force, u = random_states(rng, 50, crane=True)
    z[:, 1] = z[:, 3] = 0.0
    u[:, 1] = 0.0
    acc = rhs(c, z, force, u)
    lumped = dataclasses.replace(c.barge(), added_mass=c.added_mass + c.load_mass)
    acc_a = rhs(lumped, z[:, [0, 2]], force, u)
    total = c.surge_mass * acc[:, 2] + c.load_mass * (acc[:, 2] + c.rope_length * acc[:, 3])
    np.testing.assert_allclose(total, lumped.surge_mass * acc_a[:, 1], rtol=1e-10)

    f = WaveForcing(noise="none")
    n, every, dt = 1600, 16, 0.025  # 40 s, 5 wave periods
    ref = Simulator(lumped, f, dt=dt, scheme="rk4").run([1.0, 0.0], n_steps=n, record_every=every)
    errs = []
    for rope in (0.4, 0.1):
        crane = dataclasses.replace(c, rope_length=rope, sway_damping_ratio=1.0)
        res = Simulator(crane, f, dt=dt, scheme="rk4").run([1.0, 0.0, 0.0, 0.0], n_steps=n,
                                                            record_every=every)
        errs.append(np.max(np.abs(res.states[:, 0, 0] - ref.states[:, 0, 0])))
        # the swing stays quasi-static, alpha ~ -X''/g
        acc = np.gradient(ref.states[:, 0, 1], ref.times)
        assert np.max(np.abs(res.states[:, 0, 1])) < 1.5 * np.max(np.abs(acc)) / c.gravity
    scale = np.max(np.abs(ref.states[:, 0, 0]))
    assert errs[1] < 2e-3 * scale
    assert errs[0] / errs[1] == pytest.approx(4.0, rel=0.12)  # error linear in l


@pytest.mark.parametrize("crane", [False, True])
def test_jacobian_matches_central_differences(rng, crane):
    p = CraneParams(c2=2.0e4) if crane else BargeParams(c2=2.0e4)
    z, force, u = random_states(rng, 30, crane)
    a, bm = jacobian(p, z, force, u)
    n = z.shape[1]
    a_fd = np.empty_like(a)
    for j in range(n):
        h = 1e-5 * max(1.0, np.abs(z[:, j]).max())
        e = np.zeros(n)
        e[j] = h
        a_fd[:, :, j] = (rhs(p, z + e, force, u) - rhs(p, z - e, force, u)) / (2 * h)
    b_fd = np.empty_like(bm)
    h = 1e2
    b_fd[:, :, 0] = (rhs(p, z, force + h, u) - rhs(p, z, force - h, u)) / (2 * h)
    for j in range(2):
        e = np.zeros(2)
        e[j] = h
        b_fd[:, :, 1 + j] = (rhs(p, z, force, u + e) - rhs(p, z, force, u - e)) / (2 * h)
    for got, fd in ((a, a_fd), (bm, b_fd)):
        scale = np.max(np.abs(fd), axis=(0, 2), keepdims=True)  # per row of f
        scale[scale == 0.0] = 1.0  # kinematic rows of B: exactly zero
        err = np.max(np.abs(got - fd) / scale)
        assert err < 1e-6, err
    # batch equals single calls
    a3, b3 = jacobian(p, z[3], force[3], u[3])
    np.testing.assert_array_equal(a3, a[3])
    np.testing.assert_array_equal(b3, bm[3])


def test_equilibrium_balances_the_mean_force():
    for p in (BargeParams(), CraneParams(c2=-1.0e4)):
        for mean in (0.0, WaveForcing().mean_force, -2.0e6):
            z = equilibrium(p, mean)
            assert np.all(z[1:] == 0.0)
            assert abs(float(p.mooring_force(z[0])) + mean) < 1e-9 * max(abs(mean), p.c1)
            np.testing.assert_allclose(rhs(p, z, mean), 0.0, atol=1e-12)
