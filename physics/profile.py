"""The footprint of one operating point: line pressure and gap along the road (docs/physics.md, Sec. 5.4).

:func:`footprint_profile` shows the contact geometry of either contact variant: the line load
q_z(x) the model puts on the road and the gap g(x) between the deformed tread surface and the
road, g = (R0 - rho) - (R0 + W - q_z c_t) cos(phi), W the ring's radial displacement under all
contact loads, c_t the tread's compression per line load and rho the deflection at the centre.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .block import WINDOW_GROWTH, solve_block
from .parameters import TireParameters

__all__ = ["FootprintProfile", "footprint_profile"]


@dataclass(frozen=True)
class FootprintProfile:
    """Line pressure and gap of one operating point on the load grid, past the contact.

    Attributes
    ----------
    x_m : ndarray (K,)
        Road coordinate [m], + forward, decreasing (leading edge first), over about 1.6 times
        the contact's extent on both sides.
    pressure_N_m : ndarray (K,)
        Vertical line load q_z on the road [N/m] (>= 0).
    gap_m : ndarray (K,)
        Height of the deformed tread surface above the road [m].
    contact_half_length_m, deflection_m : float
        Contact half-length a [m] and deflection rho at the centre [m] of the solution.
    """

    x_m: np.ndarray
    pressure_N_m: np.ndarray
    gap_m: np.ndarray
    contact_half_length_m: float
    deflection_m: float


def footprint_profile(params: TireParameters, load_N, pressure_Pa, speed_mps, slip_ratio, wear_m,
                      load_grid: int = 2048, **per_trace) -> FootprintProfile:
    """Contact pressure and gap along the road for one operating point (any contact variant).

    Arguments as for :func:`physics.simulate_batch`, scalars only (one operating point). With the
    conforming contact the pressure vanishes wherever the gap is positive and the gap wherever
    the pressure is positive (the contact solve's tolerance); with the prescribed contact the
    gap shows where the Unitire pressure lies on a belt that does not reach the road.

    Examples
    --------
    >>> import physics
    >>> f = physics.footprint_profile(physics.TireParameters(), 3800.0, 2.1e5, 40 / 3.6, 0.0, 0.0)
    >>> bool(f.gap_m[f.pressure_N_m > 0].max() < 1e-4 * f.deflection_m)
    True
    """
    from .simulate import _check_load_grid, _prepare

    B, c, p = _prepare(params, load_N, pressure_Pa, speed_mps, slip_ratio, wear_m, 2 * params.n_modes + 2,
                       per_trace)
    if B != 1:
        raise ValueError("footprint_profile takes one operating point: scalar inputs only")
    _check_load_grid(load_grid, c, p)
    scale = 1.0
    while True:
        sol = solve_block(p, c, params.n_modes, load_grid, scale)
        if not sol["overflow"][0]:
            break
        scale *= WINDOW_GROWTH
    start, h, count = sol["key"]
    a = float(sol["a"][0, 0])
    phi_grid = start + h * np.arange(count)
    x_grid = -p["R"] * phi_grid
    touching = sol["q_z"][0] > 0
    reach = 1.6 * max(np.max(np.abs(x_grid[touching])) if touching.any() else a, a)
    half = int(np.ceil(reach / (p["R"] * h)))
    k = np.arange(-half, half + 1)
    phi = k * h  # the same load-grid points, extended past the solve's window
    q = np.zeros(k.size)
    inside = (phi >= phi_grid[0] - 0.5 * h) & (phi <= phi_grid[-1] + 0.5 * h)
    q[inside] = np.interp(phi[inside], phi_grid, sol["q_z"][0])
    n = np.arange(params.n_modes + 1)
    W = ((-1j * n * sol["C"][0]) * np.exp(1j * np.outer(phi, n))).real.sum(axis=1)
    R0, rho = float(sol["R0"][0, 0]), float(sol["deflection"][0, 0])
    gap = (R0 - rho) - (R0 + W - q * float(sol["tread_compliance"][0, 0])) * np.cos(phi)
    return FootprintProfile(x_m=-p["R"] * phi, pressure_N_m=q, gap_m=gap, contact_half_length_m=a, deflection_m=rho)

