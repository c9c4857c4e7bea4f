"""Tyre parameters of the wear-aware flexible ring model.

All quantities are SI. The defaults are the paper's Table 1 (Wang et al., Sensors 2025, 25,
2490; a 205/55R16 radial tyre) plus documented values for what the paper does not give; the
source of every default is named in :class:`TireParameters`. ``docs/physics.md`` discusses them.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, fields

__all__ = ["TireParameters", "PAPER_205_55R16", "PER_TRACE_FIELDS"]


@dataclass(frozen=True)
class TireParameters:
    """Parameters of the flexible ring + brush tread model [SI units].

    Table 1 of the paper (Sec. 4.1):

    R : float
        Radius of the ring's neutral line [m]. 0.3023.
    h : float
        Ring (belt package) thickness [m]. 0.006.
    b : float
        Ring width [m]. 0.189.
    l : float
        New tread (bristle) thickness [m]. 0.01076. Wear shortens the bristle: l - wear.
    y : float
        Distance from the neutral line to the inner liner, where the gauge sits [m]. 0.00315.
    k_w, k_v : float
        Radial / tangential foundation stiffness per unit ring length [N/m^2]. 9.5e5, 2.1e5
        (printed as N/m in Table 1; per unit length in ring theory).

    Not given by the paper (documented defaults):

    E : float
        Homogenised Young's modulus of the ring [Pa]. 6.0e8, i.e. E*I = 2.04 N m^2 for the
        Table 1 section; public flexible-ring codes use E*I of about 2 N m^2 for passenger tyres.
    rho : float
        Ring density [kg/m^3]. 2030, i.e. rho*b*h = 2.30 kg/m, which puts the first in-plane
        ring mode sqrt((k_v + k_w) / (2 rho A)) at 80 Hz (MF-Swift-like passenger belt).
    zeta : float
        Modal damping ratio [-] (the paper's lambda in c_n = 2 lambda sqrt(m_n k_n)). 0.04,
        the MF-Swift belt damping order of magnitude.
    k_x : float
        Tread longitudinal stiffness per unit contact length per unit slip [N/m^2]. 9.0e6, so
        that the brush slip stiffness C = 2 k_x a^2 is about 20 F_z at the paper's 3800 N.
    mu_s, mu_d : float
        Static / sliding friction coefficients [-]. 1.0 / 0.8, dry asphalt.
    unitire_n, unitire_lambda, unitire_skew : float
        Unitire pressure factors (Eqs. 21-22; Guo & Lu 2007): uniformity n [-] (2.0, a
        flat-topped passenger-tyre footprint), concave-convex lambda [-] (0.0) and skew
        Delta/a [-] (0.05, centre of pressure shifted forward, towards the leading edge, by
        about a rolling-resistance coefficient 0.01 times R0 at a ~ 65 mm).
    E_tread : float
        Effective compression modulus of the tread layer [Pa]. 5.0e6 (a grooved passenger tread
        compound). Only used for the tread's share of the vertical deflection (Sec. 6 of
        EQUATIONS.md); a worn, thinner tread compresses less.
    q_ra1, q_ra2 : float
        Contact-length coefficients of a = R0 (q_ra2 rho/R0 + q_ra1 sqrt(rho/R0)) [-]: 0.9,
        0.4 (de Hoogh's a = 0.4 R0 (rho/R0 + 2.25 sqrt(rho/R0)), MF-Swift form).
    I_r : float
        Rim + hub moment of inertia about the axle [kg m^2]. 0.6 (16-inch steel wheel); used
        only by the zeroth-order rotation frequency, Eq. 60.
    n_modes : int
        Number of ring modes in the modal sum (Sec. 4.1 uses 60).
    """

    R: float = 0.3023
    h: float = 0.006
    b: float = 0.189
    l: float = 0.01076
    y: float = 0.00315
    E: float = 6.0e8
    rho: float = 2030.0
    k_w: float = 9.5e5
    k_v: float = 2.1e5
    zeta: float = 0.04
    k_x: float = 9.0e6
    mu_s: float = 1.0
    mu_d: float = 0.8
    unitire_n: float = 2.0
    unitire_lambda: float = 0.0
    unitire_skew: float = 0.05
    E_tread: float = 5.0e6
    q_ra1: float = 0.9
    q_ra2: float = 0.4
    I_r: float = 0.6
    n_modes: int = 60

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name == "n_modes":
                if isinstance(value, bool) or not isinstance(value, int) or not 2 <= value <= 2000:
                    raise ValueError(
                        f"TireParameters.n_modes must be an integer in [2, 2000], got {value!r}"
                    )
                continue
            if not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ValueError(f"TireParameters.{f.name} must be a finite number, got {value!r}")
        check_parameter_values({f.name: getattr(self, f.name) for f in fields(self)}, "TireParameters.")

    @property
    def A(self) -> float:
        """Ring cross-section area b*h [m^2]."""
        return self.b * self.h

    @property
    def I(self) -> float:  # noqa: E743 - the textbook symbol
        """Second moment of the ring section b*h^3/12 [m^4]."""
        return self.b * self.h**3 / 12.0

    @property
    def outer_radius_new(self) -> float:
        """Unloaded outer radius of the new tyre R + h/2 + l [m]."""
        return self.R + 0.5 * self.h + self.l

    def replace(self, **changes) -> TireParameters:
        """Return a copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)


# Valid ranges, checked on construction and on per-trace arrays alike: (low, high, low_open).
_POSITIVE = (0.0, math.inf, True)
_RANGES: dict[str, tuple[float, float, bool]] = {
    "R": _POSITIVE, "h": _POSITIVE, "b": _POSITIVE, "l": _POSITIVE, "y": _POSITIVE,
    "E": _POSITIVE, "rho": _POSITIVE, "k_w": _POSITIVE, "k_v": _POSITIVE,
    "zeta": (0.0, 1.0, False), "k_x": _POSITIVE, "mu_s": _POSITIVE, "mu_d": _POSITIVE,
    "unitire_n": (0.5, 20.0, False), "unitire_lambda": (-1.0, 10.0, True),
    "unitire_skew": (-0.3, 0.3, False), "E_tread": _POSITIVE,
    "q_ra1": _POSITIVE, "q_ra2": (0.0, math.inf, False), "I_r": _POSITIVE,
}

#: Fields that ``simulate_batch`` accepts as per-trace keyword arrays.
PER_TRACE_FIELDS = tuple(_RANGES)


def check_parameter_values(values: dict, prefix: str = "") -> None:
    """Raise ``ValueError`` naming the first parameter outside its valid range.

    ``values`` maps field names to scalars or numpy arrays (per-trace values).
    """
    import numpy as np

    for name, (lo, hi, lo_open) in _RANGES.items():
        if name not in values:
            continue
        v = np.asarray(values[name], dtype=float)
        if not np.all(np.isfinite(v)):
            raise ValueError(f"{prefix}{name} must be finite")
        bad_lo = np.any(v <= lo) if lo_open else np.any(v < lo)
        if bad_lo or np.any(v > hi):
            got = f"{float(v):g}" if v.ndim == 0 else f"{v.min():g}..{v.max():g}"
            bracket = "(" if lo_open else "["
            raise ValueError(f"{prefix}{name} must lie in {bracket}{lo:g}, {hi:g}], got {got}")
    if "y" in values and "h" in values:
        if np.any(np.asarray(values["y"]) > 0.5 * np.asarray(values["h"]) + 0.02):
            raise ValueError(f"{prefix}y (neutral line to liner) must be below h/2 + 20 mm")
    if "mu_s" in values and "mu_d" in values:
        if np.any(np.asarray(values["mu_d"]) > np.asarray(values["mu_s"])):
            raise ValueError(f"{prefix}mu_d (sliding friction) must not exceed mu_s (static)")
    if {"unitire_n", "unitire_lambda", "unitire_skew"} <= set(values):
        from .contact import unitire_coefficients

        _, B = unitire_coefficients(values["unitire_n"], values["unitire_lambda"], values["unitire_skew"])
        if np.any(np.abs(B) > 1):
            raise ValueError(
                f"{prefix}unitire_skew too large for unitire_n / unitire_lambda: the pressure "
                "would turn negative at a contact edge (need |B| <= 1 in Eq. 22)"
            )
    if "h" in values and "R" in values:
        if np.any(np.asarray(values["h"]) >= 0.2 * np.asarray(values["R"])):
            raise ValueError(f"{prefix}h must be below R/5 (thin-ring theory)")


#: The paper's 205/55R16 tyre (Table 1 plus the documented defaults above).
PAPER_205_55R16 = TireParameters()
