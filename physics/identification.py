"""Foundation stiffness from the zeroth-order ring frequencies (Eq. 60, Sec. 4.1).

For the non-rotating ring the n = 0 modes are the breathing mode (radial, uniform)

    omega01^2 = (E A / R^2 + p0 b / R + k_w) / (rho A)

and the rotation mode (tangential, ring against rim)

    omega02^2 = k_v (I_r + 2 pi rho A R^3) / (I_r rho A).

Measured or FE values of both give k_w and k_v, which is how Table 1 was obtained.
"""

from __future__ import annotations

import math

from .parameters import TireParameters

__all__ = ["zeroth_order_frequencies", "identify_foundation_stiffness"]


def _check_pressure(pressure_Pa):
    if not math.isfinite(pressure_Pa) or pressure_Pa <= 0:
        raise ValueError(f"pressure_Pa must lie in (0, inf), got {pressure_Pa!r}")


def zeroth_order_frequencies(params: TireParameters, pressure_Pa: float) -> tuple[float, float]:
    """Breathing and rotation natural frequencies omega01, omega02 [rad/s] (Eq. 60).

    Parameters
    ----------
    params : TireParameters
        Ring parameters (uses E, rho, b, h, R, k_w, k_v and the rim inertia I_r [kg m^2]).
    pressure_Pa : float
        Inflation pressure p0 [Pa].

    Examples
    --------
    >>> from physics import TireParameters, zeroth_order_frequencies
    >>> w01, w02 = zeroth_order_frequencies(TireParameters(), 2.1e5)
    >>> round(w01 / (2 * 3.141592653589793))  # breathing mode [Hz]
    306
    """
    _check_pressure(pressure_Pa)
    p = params
    rhoA = p.rho * p.A
    w01 = math.sqrt((p.E * p.A / p.R**2 + pressure_Pa * p.b / p.R + p.k_w) / rhoA)
    w02 = math.sqrt(p.k_v * (p.I_r + 2 * math.pi * rhoA * p.R**3) / (p.I_r * rhoA))
    return w01, w02


def identify_foundation_stiffness(params: TireParameters, pressure_Pa: float, omega01_rad_s: float,
                                  omega02_rad_s: float) -> TireParameters:
    """Invert Eq. 60: k_w and k_v [N/m^2] from omega01, omega02 [rad/s].

    Returns a copy of ``params`` with the identified ``k_w`` and ``k_v``; every other field is
    taken as known. Raises ``ValueError`` if the frequencies imply non-positive stiffness.
    """
    _check_pressure(pressure_Pa)
    for name, w in (("omega01_rad_s", omega01_rad_s), ("omega02_rad_s", omega02_rad_s)):
        if not math.isfinite(w) or w <= 0:
            raise ValueError(f"{name} must lie in (0, inf), got {w!r}")
    p = params
    rhoA = p.rho * p.A
    k_w = omega01_rad_s**2 * rhoA - p.E * p.A / p.R**2 - pressure_Pa * p.b / p.R
    if k_w <= 0:
        raise ValueError(
            "omega01_rad_s is too low for this ring: it implies k_w <= 0 "
            f"(need omega01 > {math.sqrt((p.E * p.A / p.R**2 + pressure_Pa * p.b / p.R) / rhoA):.1f} rad/s)"
        )
    k_v = omega02_rad_s**2 * p.I_r * rhoA / (p.I_r + 2 * math.pi * rhoA * p.R**3)
    return p.replace(k_w=k_w, k_v=k_v)
