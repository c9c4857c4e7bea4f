"""The contact loads and the ring's modal response of one block of traces (docs/physics.md, Sec. 2).

:func:`solve_block` runs steps 1-5 of :mod:`physics.simulate` on validated (B, 1) columns: tread
depth and outer radius, the contact (prescribed: de Hoogh length and Unitire pressure; or
conforming), the longitudinal stress (slip-only brush, or kinematic shear solved with the ring)
and the modal amplitudes C_n. Everything downstream (liner strain, footprint profiles) reads
its result. Unit-free (SI), no loop over traces.
"""

from __future__ import annotations

import numpy as np

from .bases import vertical_forces
from .conforming import window_half_length
from .contact import brush_stress, project_on_ring, unitire_shape
from .coupled import solve_kinematic
from .coupled_contact import solve_conforming, start_halves
from .footprint import (
    A_MAX_OVER_R0,
    MIN_CONTACT_STEPS,
    check_contact_fits,
    check_contact_resolved,
    shape_factors,
    solve_contact_half_length,
)
from .ring import _dynamic_stiffness, _generalised_forces
from .tread import radial_stiffness, shear_stiffness

__all__ = ["solve_block", "contact_window"]

#: Growth of the conforming contact's load grid when a contact reaches its ends.
WINDOW_GROWTH = 1.6


def contact_window(p, c, nm):
    """Starting half-width [m] (B, 1) of the conforming contact's load grid (a cost, not the answer)."""
    l_cur = p["l"] - c["wear_m"]
    return window_half_length(p, c["load_N"], c["pressure_Pa"], p["R"] + 0.5 * p["h"] + l_cur, nm)


def solve_block(p, c, nm, load_grid, window_scale=1.0):
    """Contact loads and modal amplitudes of one block (validated (B, 1) columns ``c``, tyre ``p``).

    Returns a dict: ``key`` (the load grid), ``phi`` (G,), ``q_z``, ``tau``, ``sliding`` (B, G),
    ``C`` (B, N+1), ``a``, ``x_le``, ``x_te`` (the contact edges), ``deflection``, ``R0``, ``l``,
    ``rolling_radius``, ``omega``, ``mu_s_used``, ``slip_ratio`` (B, 1), ``tread_compliance`` [m^2/N] (B, 1) (the
    tread's compression per line pressure) and ``overflow`` (B,): the conforming contact reached
    the grid's ends, to be solved again with ``window_scale`` times WINDOW_GROWTH.
    """
    Fz, pressure, slip = c["load_N"], c["pressure_Pa"], c["slip_ratio"]
    l_cur = p["l"] - c["wear_m"]
    R0 = p["R"] + 0.5 * p["h"] + l_cur
    h = 2 * np.pi / load_grid
    n = np.arange(nm + 1)
    B = Fz.shape[0]
    if p["contact"] == "conforming":
        a_win = window_scale * window_half_length(p, Fz, pressure, R0, nm)
        check_contact_fits(Fz, pressure, a_win >= A_MAX_OVER_R0 * R0 * WINDOW_GROWTH)
        sol = solve_conforming(p, c, h, l_cur, R0, nm, 0.7 * a_win, start_halves(a_win, p["R"], h))
        key = sol["key"]
        a = 0.5 * (sol["x_le"] - sol["x_te"])
        check_contact_fits(Fz, pressure, (a >= A_MAX_OVER_R0 * R0) & ~sol["overflow"][:, None])
        compliance = 1.0 / radial_stiffness(p, l_cur)
        out = {"q_z": sol["q_z"], "tau": sol["tau"], "sliding": sol["slide"], "C": sol["C"], "a": a,
               "deflection": sol["rho"], "rolling_radius": sol["rolling_radius"], "omega": sol["omega"],
               "mu_s_used": sol["mu_s_used"], "overflow": sol["overflow"], "x_le": sol["x_le"], "x_te": sol["x_te"],
               "slip_ratio": sol["slip_ratio"]}
    else:
        if "contact_half_length_m" in c:  # given (checked up front) or solved by the caller
            a = c["contact_half_length_m"]
        else:
            a = solve_contact_half_length(p, Fz, pressure, l_cur, R0, nm)
        check_contact_resolved(Fz, pressure, a, MIN_CONTACT_STEPS * h * p["R"], load_grid)
        n_u, lam = shape_factors(p, Fz, pressure, a)
        # Uniform load grid spanning the largest contact; smaller contacts are zero beyond a. Round
        # up so that cached bases are reused: coarsely for the slip-only brush (as before issue 9),
        # finely for the coupled solve, whose blocks of similar contact length keep the grid short.
        half = int(np.ceil(np.max(a / p["R"]) / h)) + 1
        step = 16 if p["tread_shear"] == "slip_only" else 4
        half = -(-half // step) * step
        key = (-half * h, h, 2 * half + 1)
        phi = key[0] + h * np.arange(key[2])  # ascending: leading edge first
        x = -p["R"] * phi  # the flattened inextensible ring: arc length = road length
        q_z = (Fz / (2 * a)) * unitire_shape(x / a, n_u, lam, p["unitire_skew"])
        if p["tread_shear"] == "slip_only":
            omega = c["speed_mps"] / R0
            tau, sliding = brush_stress(x, a, q_z, slip, shear_stiffness(p, l_cur), p["mu_s"], p["mu_d"])
            q_w, q_v, q_beta = project_on_ring(phi, q_z, tau, l_cur)
            C = _generalised_forces(key, q_w, q_v, q_beta, p["R"], nm) / _dynamic_stiffness(p, pressure, omega, n)
            R_e, mu_s_used, kappa = R0, p["mu_s"], slip
        else:
            sol = solve_kinematic(p, c, key, phi, a, q_z, vertical_forces(q_z, key, nm), l_cur, R0, nm)
            C, tau, sliding, R_e, omega = sol["C"], sol["tau"], sol["slide"], sol["rolling_radius"], sol["omega"]
            mu_s_used, kappa = sol["mu_s_used"], sol["slip_ratio"]
        # Vertical deflection = ring centre deflection -W(0) + tread compression at the centre.
        compliance = l_cur / (p["b"] * p["E_tread"])
        deflection = np.real(np.sum(1j * n * C, axis=1, keepdims=True)) + q_z[:, half:half + 1] * compliance
        out = {"q_z": q_z, "tau": tau, "sliding": sliding, "C": C, "a": a, "deflection": deflection,
               "rolling_radius": R_e, "omega": omega, "mu_s_used": mu_s_used, "overflow": np.zeros(B, bool),
               "x_le": a, "x_te": -a, "slip_ratio": kappa}
    column = {k: np.broadcast_to(np.asarray(out[k], dtype=float), (B, 1))
              for k in ("a", "deflection", "rolling_radius", "omega", "mu_s_used", "x_le", "x_te", "slip_ratio")}
    return {**out, **column, "key": key, "phi": key[0] + h * np.arange(key[2]), "R0": R0, "l": l_cur,
            "tread_compliance": np.broadcast_to(compliance, (B, 1))}
