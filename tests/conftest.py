"""Shared fixtures of the core tests (keep this file small)."""

from __future__ import annotations

import numpy as np
import pytest

from offshore_gym import CraneParams, WaveForcing


@pytest.fixture
def rng() -> np.random.Generator:
    """A fixed-seed Generator for test inputs (never the global numpy state)."""
    return np.random.default_rng(20261213)


@pytest.fixture
def calm() -> WaveForcing:
    """No wave, no drift, no noise: the unforced system."""
    return WaveForcing(wave_amplitude=0.0, p_d=0.0, noise="none")


@pytest.fixture
def conservative_crane() -> CraneParams:
    """Model B without any damping (drag, radiation, sway): its energy is conserved."""
    return CraneParams(drag_coefficient=0.0, radiation_damping=0.0, sway_damping_ratio=0.0)
