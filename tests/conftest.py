"""Shared fixtures of the core tests (keep this file small)."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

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


# --- the kernel warm-up beside the session (tests/_warm_kernels.py) ---------------------------
# Set OFFSHORE_GYM_WARM_KERNELS=0 to run without it.  It only fills numba's disk cache sooner.
_WARM: dict[str, object] = {}


def pytest_sessionstart(session: pytest.Session) -> None:
    if os.environ.get("OFFSHORE_GYM_WARM_KERNELS", "1") == "0":
        return
    env = dict(os.environ, NUMBA_NUM_THREADS="1", OMP_NUM_THREADS="1",
               OPENBLAS_NUM_THREADS="1", MKL_NUM_THREADS="1")
    script = Path(__file__).with_name("_warm_kernels.py")
    _WARM["start"] = time.perf_counter()
    _WARM["proc"] = subprocess.Popen(  # noqa: S603 (our own script)
        [sys.executable, str(script)], env=env, stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL, text=True, preexec_fn=lambda: os.nice(10))


def pytest_sessionfinish(session: pytest.Session, exitstatus: int) -> None:
    proc = _WARM.get("proc")
    if not isinstance(proc, subprocess.Popen):
        return
    if proc.poll() is None:
        proc.terminate()
    out, _ = proc.communicate(timeout=60)
    lines = out.splitlines()
    _WARM["total"] = lines[0].split()[-1] if lines else "?"
    _WARM["done"] = max(len(lines) - 1, 0)
    _WARM["code"] = proc.returncode
    _WARM["seconds"] = time.perf_counter() - float(_WARM["start"])


def pytest_terminal_summary(terminalreporter: pytest.TerminalReporter) -> None:
    if "code" in _WARM:
        terminalreporter.write_line(
            f"kernel warm-up beside the session: {_WARM['done']} of {_WARM['total']} kernel "
            f"variants in {_WARM['seconds']:.0f} s, exit code {_WARM['code']} (negative: "
            "stopped at the end of the session)")
