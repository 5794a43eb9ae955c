"""The counter-based generator: distribution, tails, independence, reproducibility."""

from __future__ import annotations

import decimal
import math

import numpy as np
import pytest
from scipy import stats

from offshore_gym import rng
from offshore_gym.rng import key_from_seed, normal, uniforms

N_PATHS, N_STEPS = 2000, 2000  # 4e6 draws


@pytest.fixture(scope="module")
def xi() -> np.ndarray:
    return normal(key_from_seed(12345), range(N_PATHS), range(N_STEPS))


def test_moments(xi):
    n = xi.size
    x = xi.ravel()
    # standard errors of the sample mean, variance and kurtosis of N(0, 1): 1/sqrt(n),
    # sqrt(2/n), sqrt(24/n)
    assert abs(x.mean()) < 4.5 / math.sqrt(n)
    assert abs(x.var() - 1.0) < 4.5 * math.sqrt(2.0 / n)
    assert abs(stats.kurtosis(x, fisher=False) - 3.0) < 4.5 * math.sqrt(24.0 / n)
    assert abs(stats.skew(x)) < 4.5 * math.sqrt(6.0 / n)


def test_sign_balance(xi):
    """P(xi < 0) = 1/2.  (A re-used hash in the ziggurat's rejection branch once made the
    retried draws' signs depend on the rejected uniform: P(xi < 0) - 1/2 was 1.7e-3.)"""
    assert abs(np.mean(xi < 0) - 0.5) < 4.5 * 0.5 / math.sqrt(xi.size)


def test_distribution_ks_and_chi_square(xi):
    x = xi.ravel()
    assert stats.kstest(x, "norm").pvalue > 1e-3
    # 100 equiprobable bins
    edges = stats.norm.ppf(np.linspace(0, 1, 101))
    counts = np.histogram(x, bins=edges)[0]
    assert stats.chisquare(counts).pvalue > 1e-3


@pytest.mark.parametrize("c", [1.0, 2.0, 3.0, 3.6541528853610088, 4.0])
def test_tail_probabilities(xi, c):
    """P(|xi| > c), including c = r, the edge of the ziggurat's base layer (tail branch)."""
    x = xi.ravel()
    p = 2 * stats.norm.sf(c)
    se = math.sqrt(p * (1 - p) / x.size)
    assert abs(np.mean(np.abs(x) > c) - p) < 4.5 * se


def test_independence(xi):
    n = xi.size
    se = 1.0 / math.sqrt(n)
    # successive steps of a path, neighbouring paths at a step, and squares (dependence
    # beyond correlation)
    pairs = [
        (xi[:, 1:], xi[:, :-1]),
        (xi[1:, :], xi[:-1, :]),
        (xi[:, 2:], xi[:, :-2]),
        (xi[:, 1:] ** 2, xi[:, :-1] ** 2),
        (xi[1:, :] ** 2, xi[:-1, :] ** 2),
    ]
    for a, b in pairs:
        r = np.corrcoef(a.ravel(), b.ravel())[0, 1]
        assert abs(r) < 4.5 * se
    # two keys give independent streams
    other = normal(key_from_seed(12346), range(N_PATHS), range(N_STEPS))
    assert abs(np.corrcoef(xi.ravel(), other.ravel())[0, 1]) < 4.5 * se


def test_counter_based_subranges(xi):
    key = key_from_seed(12345)
    np.testing.assert_array_equal(normal(key, range(7, 30), range(500, 640)), xi[7:30, 500:640])
    np.testing.assert_array_equal(normal(key, 40, range(3)), xi[:40, :3])
    with pytest.raises(ValueError, match="step 1"):
        normal(key, range(0, 10, 2), range(3))


def test_uniforms():
    u = uniforms(key_from_seed(3), 5, 2000, 500)
    assert np.all((u > 0) & (u < 1))
    n = u.size
    assert abs(u.mean() - 0.5) < 4.5 * math.sqrt(1 / 12 / n)
    assert abs(u.var() - 1 / 12) < 4.5 * math.sqrt(1 / 180 / n)  # var of (u-1/2)^2 = 1/180
    assert stats.kstest(u.ravel(), "uniform").pvalue > 1e-3
    np.testing.assert_array_equal(uniforms(key_from_seed(3), 6, 10, 500), u[1:11])


def test_key_from_seed():
    assert key_from_seed(7) == key_from_seed(7) != key_from_seed(8)
    assert isinstance(key_from_seed(7), np.uint64)
    ss = np.random.SeedSequence(99)
    assert key_from_seed(ss) == key_from_seed(np.random.SeedSequence(99))
    g1, g2 = np.random.default_rng(4), np.random.default_rng(4)
    assert key_from_seed(g1) == key_from_seed(g2)
    assert key_from_seed(g1) != key_from_seed(np.random.default_rng(4))  # advanced by a draw
    assert key_from_seed(None) != key_from_seed(None)  # fresh entropy
    with pytest.raises(ValueError, match="non-negative integer, got -1"):
        key_from_seed(-1)
    for bad in ("7", 1.5, True):
        with pytest.raises(TypeError, match="seed must be"):
            key_from_seed(bad)  # type: ignore[arg-type]


def test_ziggurat_layers_have_equal_area() -> None:
    """Every layer of the table holds the area v = 0.00492867323399 (Marsaglia & Tsang's
    256-layer ziggurat): x_i (f(x_{i+1}) - f(x_i)) = v for the rectangles, and the base
    strip r f(r) + the Gaussian tail beyond r = v too (to the 6 digits to which the
    published r and v agree); the edges decrease to 0."""
    x = rng._ZX
    f = np.exp(-0.5 * x * x)
    area = x[1:-1] * (f[2:] - f[1:-1])
    np.testing.assert_allclose(area[:-1], rng._ZIG_V, rtol=1e-13)
    # the top layer x_255 (1 - f(x_255)) closes only to the 12 digits v is published with
    assert area[-1] == pytest.approx(rng._ZIG_V, rel=1e-8)
    tail = math.sqrt(math.pi / 2) * math.erfc(rng._ZIG_R / math.sqrt(2))
    assert x[0] * f[1] == pytest.approx(rng._ZIG_V, rel=1e-15)
    assert rng._ZIG_R * f[1] + tail == pytest.approx(rng._ZIG_V, rel=1e-6)
    assert np.all(np.diff(x) < 0) and x[-1] == 0.0
    np.testing.assert_array_equal(rng._ZRATIO, x[1:] / x[:-1])


def test_ziggurat_table_is_the_rounded_exact_recurrence() -> None:
    """The edges are the exact recurrence rounded once: recomputed here at 90 digits (the
    module uses 60) they are the same doubles, so no CPU's exp/log enters the normals."""
    ctx = decimal.Context(prec=90)
    v, t = ctx.create_decimal_from_float(rng._ZIG_V), ctx.create_decimal_from_float(rng._ZIG_R)
    half = decimal.Decimal("0.5")
    exact = [ctx.divide(v, ctx.exp(-half * t * t)), t]
    for _ in range(254):
        prev = exact[-1]
        inner = ctx.add(ctx.divide(v, prev), ctx.exp(-half * prev * prev))
        exact.append(ctx.sqrt(-2 * ctx.ln(inner)))
    np.testing.assert_array_equal(rng._ZX[:-1], np.array([float(e) for e in exact]))
