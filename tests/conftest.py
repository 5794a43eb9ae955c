"""Shared fixtures of the core tests (keep this file small)."""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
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
    _WARM["stderr"] = err = tempfile.TemporaryFile(mode="w+")
    _WARM["proc"] = subprocess.Popen(  # noqa: S603 (our own script)
        [sys.executable, str(script)], env=env, stdout=subprocess.PIPE, stderr=err, text=True,
        preexec_fn=lambda: os.nice(10))


def pytest_sessionfinish(session: pytest.Session, exitstatus: int) -> None:
    proc = _WARM.get("proc")
    if not isinstance(proc, subprocess.Popen):
        return
    if proc.poll() is None:
        proc.terminate()
    out, _ = proc.communicate(timeout=60)
    err = _WARM["stderr"]
    err.seek(0)
    message = err.read().strip().splitlines()
    err.close()
    lines = out.splitlines()
    total = lines[0].split()[-1] if lines else "?"
    done = sum(1 for line in lines if line.startswith("("))
    if proc.returncode == 0 and lines:
        _WARM["summary"] = f"all {total} kernel variants, {lines[-1]}"
    elif proc.returncode < 0:
        _WARM["summary"] = f"{done} of {total} kernel variants, stopped at the end of the session"
    else:
        last = (message or ["no message"])[-1]
        _WARM["summary"] = (f"{done} of {total} kernel variants, then it failed (exit code "
                            f"{proc.returncode}: {last}); the tests compiled the rest")


def pytest_terminal_summary(terminalreporter: pytest.TerminalReporter) -> None:
    if "summary" in _WARM:
        terminalreporter.write_line(f"kernel warm-up beside the session: {_WARM['summary']}")
