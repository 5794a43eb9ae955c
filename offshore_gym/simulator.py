"""The batched simulator: N sample paths of either model under the wave forcing.

The Python layer validates, draws nothing itself (all randomness is counter-based, see
:mod:`offshore_gym.rng`) and calls :func:`offshore_gym.integrators.advance_barge` or
``advance_crane`` once per recording interval (the serial build of the kernel for small
calls, the parallel one for large: see :mod:`offshore_gym.parallel`).  Memory is
O(N x state) unless the caller asks for the recorded states: statistics are accumulated
by a callback that sees each recorded ensemble once.

Example
-------
>>> from offshore_gym import BargeParams, WaveForcing, Simulator
>>> sim = Simulator(BargeParams(), WaveForcing(sigma=0.01))
>>> res = sim.run([0.0, 0.0], n_paths=1000, n_steps=64 * 10, record_every=64, seed=1)
>>> res.states.shape
(11, 1000, 2)
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable, Iterator
from dataclasses import dataclass

import numpy as np

from .forcing import NOISE_CODES, WaveForcing
from .integrators import (
    BLOCK,
    CBLOCK,
    SCHEMES,
    W_A,
    W_EPS,
    W_FK,
    W_FL,
    W_FW,
    W_KI,
    W_KR,
    W_MEAN,
    W_NOISE,
    W_OMEGA,
    W_SIZE,
    Scheme,
    advance_barge,
    advance_crane,
    jonswap_coefficients,
)
from .models import equilibrium, jacobian, n_dof, pack_params
from .params import BargeParams
from .rng import DOMAIN_PHASES, key_from_seed, path_streams, uniforms

__all__ = [
    "Simulator",
    "SimulationResult",
    "NonFiniteStateError",
    "pack_forcing",
    "DEFAULT_STEPS_PER_PERIOD",
]

#: Default step: the wave period over this many steps.
DEFAULT_STEPS_PER_PERIOD = 64
# Accuracy bound of the step-size check: |lambda| dt and Omega dt at most this.
_MAX_PHASE_PER_STEP = 1.0


_NO_TRACK = {2: np.zeros((0, 2)), 4: np.zeros((0, 4))}


class NonFiniteStateError(FloatingPointError):
    """A sample path left the finite numbers; the message gives its index, time and state."""


def pack_forcing(forcing: WaveForcing, params: BargeParams) -> np.ndarray:
    """The kernel forcing vector of a :class:`WaveForcing` for the hull ``params``."""
    if not isinstance(forcing, WaveForcing):
        raise TypeError(f"forcing must be a WaveForcing, got {type(forcing).__name__}")
    w = np.zeros(W_SIZE)
    w[W_A], w[W_OMEGA] = forcing.wave_amplitude, forcing.omega
    w[W_KR], w[W_KI] = forcing.k_r, forcing.k_i
    w[W_MEAN] = forcing.mean_force + forcing.jonswap_components(params)[2]
    w[W_EPS] = forcing.epsilon
    w[W_NOISE] = NOISE_CODES[forcing.noise]
    w[W_FW] = forcing.filter_omega
    w[W_FL] = forcing.filter_damping
    w[W_FK] = 2.0 * forcing.filter_damping * forcing.filter_omega  # |H(i omega_f)| = 1
    return w


@dataclass
class SimulationResult:
    """What :meth:`Simulator.run` returns.

    Attributes
    ----------
    times : array (n_rec,)
        Recording times, s (the start time first).
    states : array (n_rec, N, n) or None
        Recorded states, if asked for.
    final : array (N, n)
        State at the last time reached.
    max_abs : array (N, n_mech)
        max over the run of |z_j| for each mechanical coordinate.
    completed : bool
        False when the run was interrupted (Ctrl-C): everything above then covers the
        recorded times reached so far.
    """

    times: np.ndarray
    states: np.ndarray | None
    final: np.ndarray
    max_abs: np.ndarray
    completed: bool = True


class Simulator:
    """Batched integrator of Model A or B under a :class:`WaveForcing`.

    Parameters
    ----------
    params : BargeParams or CraneParams
        The model.
    forcing : WaveForcing, optional
        The waves (default: the operating point's regular wave, no noise).
    dt : float, optional
        Step, s.  Default: wave period / 64.
    scheme : {"rk4", "heun", "euler_maruyama"}, optional
        Default ``"rk4"``.  All three hold the white-noise force constant over a step and
        have strong order 1 for this additive noise; ``"rk4"`` has the fourth-order drift.
        ``"heun"`` is about twice as fast per step but its phase error at the default step
        lowers a lightly damped resonant amplitude by ~4 % and biases the ensemble mean
        (see :mod:`offshore_gym.integrators`): use it with dt <= T_w/128.

    Raises
    ------
    ValueError
        For a step too large for the stiffest mode:
        every eigenvalue lambda of the system linearized at its equilibrium must satisfy
        |R(lambda dt)| <= 1 for the scheme's stability polynomial R, and |lambda| dt and
        Omega dt must stay below 1 (the message gives the largest admissible dt).
    """

    def __init__(
        self,
        params: BargeParams,
        forcing: WaveForcing | None = None,
        *,
        dt: float | None = None,
        scheme: str | None = None,
    ) -> None:
        self.params = params
        self.forcing = WaveForcing(noise="none") if forcing is None else forcing
        self._p = pack_params(params)
        self._w = pack_forcing(self.forcing, params)
        if scheme is None:
            scheme = "rk4"
        if scheme not in SCHEMES:
            raise ValueError(f"scheme must be one of {sorted(SCHEMES)}, got {scheme!r}")
        self.scheme: Scheme = SCHEMES[scheme]
        if dt is None:
            dt = self.forcing.wave_period / DEFAULT_STEPS_PER_PERIOD
        if isinstance(dt, bool) or not isinstance(dt, (int, float)) or not (
            math.isfinite(dt) and dt > 0
        ):
            raise ValueError(f"dt must be a positive finite number, got {dt!r}")
        self.dt = float(dt)
        self.n_mech = 2 * n_dof(params)
        self.n_states = self.n_mech + self.forcing.n_filter_states
        jfreq, jamp, _ = self.forcing.jonswap_components(params)
        self._jfreq, self._jamp = jfreq, jamp
        self._advance = advance_crane if self.n_mech == 4 else advance_barge
        self._jonswap = self.forcing.noise == "jonswap"
        self._phase_cache: tuple[np.ndarray, np.ndarray] | None = None
        dt_max = self.max_stable_dt()
        if self.dt > dt_max:
            raise ValueError(
                f"dt={self.dt!r} s is too large for scheme {scheme!r} on this model: the "
                f"stiffest mode of the linearization (|lambda| = {self._lam_max:.4g} rad/s) "
                f"needs dt <= {dt_max:.4g} s"
            )

    # --- the step-size check ----------------------------------------------------------------
    def linear_eigenvalues(self) -> np.ndarray:
        """Eigenvalues of the system (with the shaping filter) linearized at equilibrium."""
        z_eq = equilibrium(self.params, self.forcing.mean_force)
        a_mech, _ = jacobian(self.params, z_eq, force=self.forcing.mean_force)
        lam = np.linalg.eigvals(a_mech)
        if self.forcing.n_filter_states:
            wf, fl = self.forcing.filter_omega, self.forcing.filter_damping
            lam = np.concatenate([lam, np.linalg.eigvals([[0.0, 1.0], [-wf * wf, -2 * fl * wf]])])
        return lam

    def max_stable_dt(self) -> float:
        """Largest dt the step-size check admits for this scheme and model."""
        lam = self.linear_eigenvalues()
        self._lam_max = float(np.max(np.abs(lam)))
        freq = max(self._lam_max, self.forcing.omega, float(np.max(self._jfreq, initial=0.0)))

        def ok(h: float) -> bool:
            grows = np.any(self.scheme.amplification(h * lam) > 1.0 + 1e-12)
            return not grows and freq * h <= _MAX_PHASE_PER_STEP

        lo, hi = 0.0, _MAX_PHASE_PER_STEP / freq
        if ok(hi):
            return hi
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if ok(mid) else (lo, mid)
        return lo

    # --- running --------------------------------------------------------------------------
    def initial_state(self, z0: np.ndarray, n_paths: int | None = None) -> np.ndarray:
        """The (N, n_states) start array: mechanical states from ``z0``, filter states 0.

        ``z0`` is one state (n_mech,) for every path, or (N, n_mech) / (N, n_states).
        """
        z0 = np.asarray(z0, dtype=np.float64)
        if z0.ndim == 1:
            if n_paths is None:
                n_paths = 1
            if z0.shape[0] not in (self.n_mech, self.n_states):
                raise ValueError(
                    f"z0 must have shape ({self.n_mech},) or (N, {self.n_mech}), got {z0.shape}"
                )
            z0 = np.broadcast_to(z0, (n_paths, z0.shape[0]))
        if z0.ndim != 2 or z0.shape[1] not in (self.n_mech, self.n_states):
            raise ValueError(
                f"z0 must have shape ({self.n_mech},) or (N, {self.n_mech}), got {z0.shape}"
            )
        if n_paths is not None and z0.shape[0] != n_paths:
            raise ValueError(f"z0 has {z0.shape[0]} rows but n_paths={n_paths}")
        if not np.all(np.isfinite(z0)):
            raise ValueError("z0 must be finite")
        z = np.zeros((z0.shape[0], self.n_states))
        z[:, : z0.shape[1]] = z0
        return z

    def phases(self, key: np.uint64, path0: int, n_paths: int) -> np.ndarray:
        """Random phases (N, n_harmonics) of the JONSWAP components of each path."""
        if self.forcing.noise != "jonswap":
            return np.zeros((1, 1))
        return 2.0 * np.pi * uniforms(key ^ DOMAIN_PHASES, path0, n_paths, self.forcing.n_harmonics)

    def steps_per_period(self) -> int:
        """Steps per wave period (rounded): the stroboscopic sampling interval."""
        return int(round(self.forcing.wave_period / self.dt))

    def stream(
        self,
        z0: np.ndarray,
        *,
        n_steps: int,
        record_every: int | None = None,
        n_paths: int | None = None,
        seed: int | np.random.Generator | np.random.SeedSequence | None = None,
        t_start: float = 0.0,
        step0: int = 0,
        path_offset: int = 0,
        u: np.ndarray | None = None,
        max_abs: np.ndarray | None = None,
        check_state: bool = True,
    ) -> Iterator[tuple[float, np.ndarray]]:
        """Yield (t, z) at the start and every ``record_every`` steps, advancing in place.

        ``z`` is the live (N, n_states) state array: copy it to keep it.  Time of step k is
        ``t_start + (step0 + k) dt``; ``step0`` and ``path_offset`` place this run inside a
        longer one (the draws of step k of path i depend on step0 + k and path_offset + i
        only), so a run cut into pieces in time or in paths reproduces the whole exactly.
        ``max_abs`` (N, n_mech), if given, is updated with the running max of |z_j|.
        A path that stops being finite raises :class:`NonFiniteStateError` with its index,
        the interval it happened in and its last finite state (``check_state=False`` keeps
        no copy of the last state, for the lowest overhead, and reports only the interval).
        """
        n_steps = _nonneg_int("n_steps", n_steps)
        if record_every is None:
            record_every = n_steps
        record_every = _nonneg_int("record_every", record_every)
        if record_every == 0 and n_steps > 0:
            raise ValueError("record_every must be positive")
        key = key_from_seed(seed)
        z = self.initial_state(z0, n_paths)
        n = z.shape[0]
        ctrl = self._control(u, n)
        phases = self._coefficients(self.phases(key, path_offset, n))
        streams = path_streams(key, path_offset, n)
        track = np.zeros((0, self.n_mech)) if max_abs is None else max_abs
        if max_abs is not None and max_abs.shape != (n, self.n_mech):
            raise ValueError(f"max_abs must have shape ({n}, {self.n_mech}), got {max_abs.shape}")
        bad = np.empty(n, dtype=np.int64)
        last = z.copy() if check_state else z
        k = 0
        yield t_start + step0 * self.dt, z
        while k < n_steps:
            m = min(record_every, n_steps - k)
            n_bad = self._advance(z, t_start, step0 + k, m, self.dt, self._p, self._w,
                                  self.scheme.code, streams, ctrl, self._jfreq, self._jamp,
                                  phases, track, bad)
            k += m
            if n_bad:
                i = int(np.argmax(bad))
                t_lo = t_start + (step0 + k - m) * self.dt
                raise NonFiniteStateError(
                    f"path {path_offset + i} became non-finite between t={t_lo:.6g} s and "
                    f"t={t_start + (step0 + k) * self.dt:.6g} s (state {z[i].tolist()}); "
                    f"its last finite recorded state is {last[i].tolist()}"
                )
            if check_state:
                last[:] = z
            yield t_start + (step0 + k) * self.dt, z

    def advance(
        self,
        z: np.ndarray,
        *,
        step0: int,
        n_steps: int,
        streams: np.ndarray,
        u: np.ndarray,
        phases: np.ndarray,
        bad: np.ndarray,
        max_abs: np.ndarray | None = None,
        t_start: float = 0.0,
        path_offset: int = 0,
        raise_nonfinite: bool = True,
    ) -> int:
        """Low-overhead step for environments: advance ``z`` (N, n_states) in place.

        No validation beyond the finiteness check: ``u`` is a C-contiguous (N or 1, 2)
        float64 array, ``phases`` comes from :meth:`phases` (for the JONSWAP sea the
        simulator keeps their cosines and sines between calls and recomputes only the rows
        that changed), ``bad`` an int64 (N,) work
        array, ``streams`` the (N,) uint64 stream keys of the paths
        (:func:`offshore_gym.rng.path_streams` of a key from
        :func:`offshore_gym.rng.key_from_seed`; an environment may concatenate the
        streams of several keys, one per sub-environment).  Raises
        :class:`NonFiniteStateError` naming the first non-finite path, its time and state;
        with ``raise_nonfinite=False`` (per-path failure: the caller reads ``bad``, every
        path was advanced) it returns the number of non-finite paths instead.
        """
        track = _NO_TRACK[self.n_mech] if max_abs is None else max_abs
        if self._jonswap:
            phases = self._coefficients(phases)
        n_bad = self._advance(z, t_start, step0, n_steps, self.dt, self._p, self._w,
                              self.scheme.code, streams, u, self._jfreq, self._jamp, phases,
                              track, bad)
        if n_bad and raise_nonfinite:
            i = int(np.argmax(bad))
            t = t_start + (step0 + n_steps) * self.dt
            raise NonFiniteStateError(
                f"path {path_offset + i} is not finite at t={t:.6g} s: state {z[i].tolist()}"
            )
        return int(n_bad)

    def run(
        self,
        z0: np.ndarray,
        *,
        n_steps: int,
        record_every: int | None = None,
        n_paths: int | None = None,
        seed: int | np.random.Generator | np.random.SeedSequence | None = None,
        record: bool = True,
        callback: Callable[[float, np.ndarray], None] | None = None,
        progress: bool = False,
        **kwargs: object,
    ) -> SimulationResult:
        """Integrate and collect.  Arguments as :meth:`stream`, plus:

        record : bool
            Keep a copy of every recorded ensemble (memory n_rec x N x n).  With
            ``record=False`` only the final state and the running maxima are kept.
        callback : callable(t, z), optional
            Called at every recording time with the live state (an accumulator).
        progress : bool
            Show a progress bar over the recording intervals.

        A KeyboardInterrupt stops the run at the last completed interval and returns
        what was reached with ``completed=False``.
        """
        unknown = set(kwargs) - {"t_start", "step0", "path_offset", "u"}
        if unknown:
            raise TypeError(f"run() got unexpected keyword arguments {sorted(unknown)}")
        z_init = self.initial_state(z0, n_paths)
        max_abs = np.abs(z_init[:, : self.n_mech])
        times, states = [], []
        n_total = _nonneg_int("n_steps", n_steps)
        every = n_total if record_every is None else record_every
        gen = self.stream(z_init, n_steps=n_total, record_every=every, seed=seed,
                          max_abs=max_abs, **kwargs)
        bar = None
        if progress:
            from tqdm.auto import tqdm

            bar = tqdm(total=n_total, unit="step", desc=f"simulate {z_init.shape[0]} paths")
        completed = True
        final = z_init.copy()
        try:
            for t, z in gen:
                times.append(t)
                final = z.copy()  # the live array may be advanced further by an interrupt
                if record:
                    states.append(final)
                if callback is not None:
                    callback(t, z)
                if bar is not None and len(times) > 1:
                    bar.update(min(every, n_total - bar.n))
        except KeyboardInterrupt:
            completed = False
            warnings.warn(f"simulation interrupted at t={times[-1]:.6g} s; returning "
                          "what was completed", RuntimeWarning, stacklevel=2)
        finally:
            if bar is not None:
                bar.close()
        return SimulationResult(
            times=np.array(times),
            states=np.stack(states) if record else None,
            final=final,
            max_abs=max_abs,
            completed=completed,
        )

    def _coefficients(self, phases: np.ndarray) -> np.ndarray:
        """The kernels' JONSWAP coefficients of ``phases`` (N, K) in their block layout
        (:func:`offshore_gym.integrators.jonswap_coefficients`, blocks of the model's
        kernel), kept between calls and updated only for the rows that changed since the
        last call (an environment resets a few paths at a time); anything else is passed
        through."""
        if not self._jonswap or phases.ndim != 2 or phases.shape[1] != self._jamp.shape[0]:
            return phases
        cache = self._phase_cache
        if cache is None or cache[0].shape != phases.shape:
            block = CBLOCK if self.n_mech == 4 else BLOCK
            coef = jonswap_coefficients(phases, self._jamp, block)
            self._phase_cache = (phases.copy(), coef)
            return coef
        old, coef = cache
        rows = np.flatnonzero((old != phases).any(axis=1))
        if rows.size:
            jonswap_coefficients(phases, self._jamp, coef.shape[3], out=coef, rows=rows)
            old[rows] = phases[rows]
        return coef

    def _control(self, u: np.ndarray | None, n: int) -> np.ndarray:
        if u is None:
            return np.zeros((1, 2))
        u = np.asarray(u, dtype=np.float64)
        if u.shape == (2,):
            u = u[None, :]
        if u.ndim != 2 or u.shape[1] != 2 or u.shape[0] not in (1, n):
            raise ValueError(f"u must have shape (2,), (1, 2) or ({n}, 2), got {u.shape}")
        if not np.all(np.isfinite(u)):
            raise ValueError(f"u must be finite, got {u.tolist()}")
        return np.ascontiguousarray(u)


def _nonneg_int(name: str, value: object) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0:
        raise ValueError(f"{name} must be a non-negative integer, got {value!r}")
    return int(value)
