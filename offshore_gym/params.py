"""Frozen, validated parameter sets of the two mechanical models (SI units).

Model A is the moored barge in surge; Model B, the floating crane, adds a load hanging on a
rope from a point fixed on the barge.  Both are plain frozen dataclasses: they validate on
construction and can be copied with :func:`dataclasses.replace`.

The default numbers live in one table, :data:`OPERATING_POINT`, so that re-calibrating the
operating point is a change in one place.  How they were chosen (see the comments there):

* hull: a box barge of 80 m x 30 m x 5 m draft, i.e. a displacement of
  rho L B T = 1025 * 80 * 30 * 5 kg = 12.3 kt, the size of a small heavy-lift crane barge;
* surge added mass: 10 % of the displaced mass, the usual order for a box barge in surge;
* mooring: the linear stiffness puts the surge natural period near 26 s, so that an 8 s
  wave is close to three times the natural frequency (the period-3 subharmonic resonance
  of ``../shared/MODEL.md`` section 4); the cubic term is the hardening of a catenary
  spread (kappa_3 = c3 L^2 / c1 = 0.1 at the length scale L = 1.65 m);
* radiation damping: 1 % of critical in surge (the light damping of MODEL.md section 4);
* load and rope: 5 % of the barge's mass on a 20 m rope with 2 % of critical sway damping
  (MODEL.md section 2, "Sway damping").
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = [
    "OPERATING_POINT",
    "BargeParams",
    "CraneParams",
    "validate_fields",
]

#: Default values of every model field, in SI units.  Calibration edits this table only.
OPERATING_POINT: dict[str, float] = {
    # box barge 80 m x 30 m x 5 m (a small heavy-lift barge); m_p = rho L B T
    "length": 80.0,
    "beam": 30.0,
    "draft": 5.0,
    "mass": 1025.0 * 80.0 * 30.0 * 5.0,
    # surge added mass ~ 10 % of displacement for a box barge
    "added_mass": 0.1 * 1025.0 * 80.0 * 30.0 * 5.0,
    "rho": 1025.0,  # sea water, kg/m^3
    "gravity": 9.81,
    # form drag of the hull in surge (small: the flat barge bottom and ends are streamlined
    # by the surrounding flow only a little; calibrated in the attractor issue)
    "drag_coefficient": 0.05,
    # 1 % of critical: 2 * 0.01 * (m_p + a_x) * omega_0 with omega_0 = (2 pi / 8 s) / 3.3
    "radiation_damping": 2.0 * 0.01 * 13.53e6 * (2.0 * math.pi / 8.0 / 3.3),
    # (m_p + a_x) omega_0^2: surge natural period 3.3 * 8 s = 26.4 s
    "c1": 13.53e6 * (2.0 * math.pi / 8.0 / 3.3) ** 2,
    "c2": 0.0,
    # kappa_3 = c3 L^2 / c1 = 0.1 with L = 1.65 m (MODEL.md section 4's starting point)
    "c3": 0.1 * 13.53e6 * (2.0 * math.pi / 8.0 / 3.3) ** 2 / 1.65**2,
    # crane: 5 % load ratio, 20 m rope, 2 % of critical sway damping (MODEL.md section 2)
    "load_mass": 0.05 * 13.53e6,
    "rope_length": 20.0,
    "sway_damping_ratio": 0.02,
    # --- the regular wave (WaveForcing defaults) ---
    # 8 s wave, ~3.3 times the surge natural frequency (MODEL.md section 4)
    "wave_period": 8.0,
    # 3.33 m amplitude (H = 6.7 m): forcing level F = 4 of MODEL.md section 4's
    # nondimensional oscillator, F = A k_i / ((m_p + a_x) L omega_0^2) with L = 1.65 m
    "wave_amplitude": 3.333,
    # Froude-Krylov force of the 80 x 30 x 5 m box in deep water at 8 s (MODEL.md section 3):
    # k_i = 2 rho g B (1 - exp(-k T)) sin(k L / 2) / k, k = Omega^2 / g
    "k_r": 0.0,
    "k_i": 1.5174e6,
    # drift p = 0.05 of the nondimensional oscillator: A^2 p_d = 0.05 F^2 (m_p + a_x) L omega_0^2;
    # 9.1e4 N/m^2 is below the full-reflection bound rho g B / 2 = 1.51e5 N/m^2
    "p_d": 9.104e4,
}


def _default(name: str) -> Any:
    return field(default=OPERATING_POINT[name])


def validate_fields(obj: Any, positive: tuple[str, ...], nonnegative: tuple[str, ...]) -> None:
    """Check that every field of a dataclass is a finite float and obeys its sign.

    Raises
    ------
    ValueError
        Naming the field and its value when a value is non-finite, or not positive (for a
        field in ``positive``) or negative (for a field in ``nonnegative``).
    TypeError
        When a field is not a real number.
    """
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        if f.type in ("float", float):
            if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
                raise TypeError(f"{type(obj).__name__}.{f.name} must be a real number, got {value!r}")
            value = float(value)
            object.__setattr__(obj, f.name, value)
            if not math.isfinite(value):
                raise ValueError(f"{type(obj).__name__}.{f.name} must be finite, got {value!r}")
    for name in positive:
        value = getattr(obj, name)
        if not value > 0.0:
            raise ValueError(f"{type(obj).__name__}.{name} must be positive, got {value!r}")
    for name in nonnegative:
        value = getattr(obj, name)
        if not value >= 0.0:
            raise ValueError(f"{type(obj).__name__}.{name} must be non-negative, got {value!r}")


@dataclass(frozen=True)
class BargeParams:
    """Model A: a barge moored by catenary chains, moving in surge X.

    .. math::

        (m_p + a_x)\\ddot X = -c_1 X - c_2 X|X| - c_3 X^3
            - \\tfrac12 \\rho c_D B T |\\dot X|\\dot X - b_x \\dot X + f_e(t) + u(t)

    Parameters
    ----------
    mass : float
        Barge mass m_p, kg.
    added_mass : float
        Surge added mass a_x, kg (non-negative).
    length, beam, draft : float
        Hull length L, beam B and draft T, m.  B and T enter the viscous drag; all three
        enter the Froude-Krylov wave force of :mod:`offshore_gym.forcing`.
    rho : float
        Water density, kg/m^3.
    gravity : float
        Gravitational acceleration g, m/s^2.
    drag_coefficient : float
        Surge drag coefficient c_D (non-negative, dimensionless).
    radiation_damping : float
        Linear (radiation) damping b_x, N s/m (non-negative).
    c1, c2, c3 : float
        Mooring restoring-force polynomial: N/m, N/m^2, N/m^3.  c1 > 0, c3 >= 0; c2 may
        have either sign (a softening or hardening fit of the catenaries).
    """

    mass: float = _default("mass")
    added_mass: float = _default("added_mass")
    length: float = _default("length")
    beam: float = _default("beam")
    draft: float = _default("draft")
    rho: float = _default("rho")
    gravity: float = _default("gravity")
    drag_coefficient: float = _default("drag_coefficient")
    radiation_damping: float = _default("radiation_damping")
    c1: float = _default("c1")
    c2: float = _default("c2")
    c3: float = _default("c3")

    _positive = ("mass", "length", "beam", "draft", "rho", "gravity", "c1")
    _nonnegative = ("added_mass", "drag_coefficient", "radiation_damping", "c3")

    def __post_init__(self) -> None:
        validate_fields(self, self._positive, self._nonnegative)

    # --- derived quantities -------------------------------------------------------------
    @property
    def surge_mass(self) -> float:
        """m_p + a_x, kg."""
        return self.mass + self.added_mass

    @property
    def drag_factor(self) -> float:
        """D = rho c_D B T / 2, N s^2/m^2, the factor of the quadratic drag |X'|X'."""
        return 0.5 * self.rho * self.drag_coefficient * self.beam * self.draft

    @property
    def natural_frequency(self) -> float:
        """Small-amplitude surge natural frequency sqrt(c1 / (m_p + a_x)), rad/s."""
        return math.sqrt(self.c1 / self.surge_mass)

    def mooring_force(self, x: float | np.ndarray) -> float | np.ndarray:
        """Mooring restoring force -c1 X - c2 X|X| - c3 X^3, N."""
        return -self.c1 * x - self.c2 * x * np.abs(x) - self.c3 * x**3

    def mooring_potential(self, x: float | np.ndarray) -> float | np.ndarray:
        """V(X) with V' = -(mooring force): c1 X^2/2 + c2 |X|^3/3 + c3 X^4/4, J."""
        return 0.5 * self.c1 * x**2 + self.c2 * np.abs(x) ** 3 / 3.0 + 0.25 * self.c3 * x**4

    def to_dict(self) -> dict[str, float]:
        """Every field by name (what ``offshore-gym params --json`` prints)."""
        return dataclasses.asdict(self)


@dataclass(frozen=True)
class CraneParams(BargeParams):
    """Model B: the barge of :class:`BargeParams` plus a load swinging on a rope.

    The load of mass m_l hangs on a rope of length l from a point fixed on the barge; the
    swing angle alpha is measured from the vertical, positive in the +X direction.

    Parameters
    ----------
    load_mass : float
        m_l, kg (positive; use :class:`BargeParams` for no load).
    rope_length : float
        l, m.
    sway_damping_ratio : float
        zeta_alpha: the sway damping b_alpha = 2 zeta_alpha sqrt(g / l) m_l l^2 as a
        fraction of critical (aerodynamic drag and rope hysteresis; ``MODEL.md`` section 2).
    (all fields of :class:`BargeParams`)
    """

    load_mass: float = _default("load_mass")
    rope_length: float = _default("rope_length")
    sway_damping_ratio: float = _default("sway_damping_ratio")

    _positive = BargeParams._positive + ("load_mass", "rope_length")
    _nonnegative = BargeParams._nonnegative + ("sway_damping_ratio",)

    @property
    def sway_damping(self) -> float:
        """b_alpha = 2 zeta_alpha sqrt(g/l) m_l l^2, N m s."""
        return (
            2.0
            * self.sway_damping_ratio
            * math.sqrt(self.gravity / self.rope_length)
            * self.load_mass
            * self.rope_length**2
        )

    def barge(self) -> BargeParams:
        """The same barge without the load (Model A)."""
        names = {f.name for f in dataclasses.fields(BargeParams)}
        return BargeParams(**{k: v for k, v in self.to_dict().items() if k in names})

    def linear_frequencies(self) -> tuple[float, float]:
        """The two small-amplitude natural frequencies (rad/s) of the undamped crane.

        With M0 = m_p + m_l + a_x, c2 = c3 = 0 and no damping (``MODEL.md`` section 2):

        .. math::

            \\omega^2 = \\frac{(M_0 g + c_1 l) \\mp \\sqrt{(M_0 g + c_1 l)^2
                        - 4 l (M_0 - m_l) c_1 g}}{2 l (M_0 - m_l)}
        """
        m0 = self.surge_mass + self.load_mass
        g, l, c1 = self.gravity, self.rope_length, self.c1
        b = m0 * g + c1 * l
        disc = math.sqrt(b * b - 4.0 * l * (m0 - self.load_mass) * c1 * g)
        den = 2.0 * l * (m0 - self.load_mass)
        return math.sqrt((b - disc) / den), math.sqrt((b + disc) / den)
