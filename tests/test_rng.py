"""The counter-based generator: distribution, tails, independence, reproducibility."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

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
