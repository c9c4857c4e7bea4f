"""The footprint: contact half-length from the deflection, and Unitire factors that follow the load.

Two pieces decide the vertical line load q_z(x) = F_z / (2a) eta(x / a) (Eqs. 20-22):

* the contact half-length a, prescribed or from the fixed point
  a = R0 (q_ra2 rho / R0 + q_ra1 sqrt(rho / R0)) with rho the model's own vertical deflection
  (docs/physics.md, Sec. 5.3);
* the Unitire shape factors n and lambda: fixed (``footprint="constant"``, the paper) or given
  by the membrane law of :func:`footprint_shape` (``footprint="load_dependent"``, the default).

The load-dependent law (docs/physics.md, Sec. 5.2). In the flattened centre of a radial tyre's
footprint the belt is straight, its hoop tension no longer balances the inflation pressure, and
the road carries that pressure directly: the contact pressure there is the inflation pressure
(Clark, ed., *Mechanics of Pneumatic Tires*, NBS Monograph 122, 1971, Sec. 5, Eq. 5.9: "the net
pressure distribution at any point depends primarily upon the inflation pressure"). In the 2-D
ring every line load is per ring width b, so the centre line load is c0 p0 b (c0 =
``footprint_centre_ratio``, 1 by that statement) and the Unitire centre value eta(0) = A is

    A* = c0 p0 b (2a) / F_z = c0 (2a / R) / s,      s = F_z / (p0 b R),

s being the load over the belt tension T = p0 b R (Eq. 30), i.e. the contact angle a pure
membrane would need (2a/R = s). A* falls as the load grows or the pressure drops (the contact
grows like the square root of the load only): the footprint flattens and, once A* < 1, its
centre carries less than the mean, the saddle shape measured on radial tyres at high load and
low inflation. It is capped at the parabola of Eq. 19 (A = 3/2), the classical short-contact
shape where the belt cannot flatten. A* is met along the Unitire family

    A* >= A_flat = (2 n_max + 1) / (2 n_max):   lambda = 0,     n = 1 / (2 (A* - 1))
    A* <  A_flat:                              n = n_max,      lambda = (2n+1)(4n+1)/(2n A*) - (4n+1)

(parabola -> flatter -> concave; continuous at A_flat), n_max = ``unitire_n``; ``unitire_lambda``
is added to lambda as the tyre-to-tyre spread around the law.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from .contact import unitire_coefficients, unitire_shape
from .ring import static_stiffness

__all__ = ["footprint_shape", "membrane_centre_coefficient", "PARABOLA_CENTRE"]

#: eta(0) of the parabola of Eq. 19 (n = 1, lambda = 0): the short-contact cap of the law.
PARABOLA_CENTRE = 1.5

_GAUSS_NODES = 16  # Gauss-Legendre nodes in u for the contact fixed point
_TABLE_POINTS = 512  # influence-function table over 0 <= phi <= _TABLE_PHI_MAX
_TABLE_PHI_MAX = 0.6  # rad; above any contact angle a / R allowed by A_MAX_OVER_R0
A_MAX_OVER_R0 = 0.45  # a contact half-length beyond this is not a tyre any more
#: A prescribed contact spans at least this many load-grid steps (its load integrates to within 1 %).
MIN_CONTACT_STEPS = 8
_FIXED_POINT_TOL_M = 1e-12  # per trace (each stops at its own): a to rounding, whatever the batch
_FIXED_POINT_MAX_ITER = 60


def membrane_centre_coefficient(load_N, pressure_Pa, a_m, b_m, centre_ratio=1.0):
    """Unitire centre value A* = c0 p0 b 2a / F_z that the membrane law asks for [-].

    Parameters
    ----------
    load_N : array_like
        Vertical load F_z [N].
    pressure_Pa : array_like
        Inflation pressure p0 [Pa].
    a_m : array_like
        Contact half-length a [m].
    b_m : array_like
        Ring width b [m].
    centre_ratio : array_like
        c0, centre line load over p0 b [-].

    Examples
    --------
    >>> round(float(membrane_centre_coefficient(3800.0, 2.1e5, 0.0617, 0.189)), 3)
    1.289
    """
    return centre_ratio * pressure_Pa * b_m * 2.0 * a_m / load_N


def footprint_shape(load_N, pressure_Pa, a_m, b_m, n_max, lambda_offset=0.0, centre_ratio=1.0):
    """Unitire uniformity n and concave-convex factor lambda of the load-dependent footprint [-].

    Parameters
    ----------
    load_N, pressure_Pa, a_m, b_m, centre_ratio : array_like
        As in :func:`membrane_centre_coefficient` [N, Pa, m, m, -].
    n_max : array_like
        Flattest uniformity reached before the footprint turns concave [-], >= 1
        (``TireParameters.unitire_n``).
    lambda_offset : array_like
        Added to the law's lambda [-] (``TireParameters.unitire_lambda``), > -1.

    Returns
    -------
    n, lam : ndarray
        With ``unitire_shape(0, n, lam - lambda_offset, 0)`` equal to min(A*, 3/2).

    Examples
    --------
    >>> n, lam = footprint_shape(np.array([3000.0, 4600.0]), 2.1e5, np.array([0.055, 0.0676]), 0.189, 2.0)
    >>> [round(float(v), 2) for v in n], [round(float(v), 2) for v in lam]
    ([1.1, 2.0], [0.0, 0.64])
    """
    A = np.minimum(membrane_centre_coefficient(load_N, pressure_Pa, a_m, b_m, centre_ratio), PARABOLA_CENTRE)
    n_max = np.asarray(n_max, dtype=float)
    flat_side = A >= (2 * n_max + 1) / (2 * n_max)
    n = np.where(flat_side, 0.5 / np.maximum(A - 1.0, 0.5 / n_max), n_max)
    lam = np.where(flat_side, 0.0, (2 * n + 1) * (4 * n + 1) / (2 * n * A) - (4 * n + 1))
    return n, lam + lambda_offset


def shape_factors(p, Fz, pressure, a):
    """(n, lambda) of the tyre ``p`` (dict of scalars or (B, 1) columns) at half-length a [m]."""
    if p["footprint"] == "constant":
        return p["unitire_n"], p["unitire_lambda"]
    return footprint_shape(Fz, pressure, a, p["b"], p["unitire_n"], p["unitire_lambda"],
                           p["footprint_centre_ratio"])


def _table_lookup(table, step, phi_abs):
    """Linear interpolation of per-trace tables (B, T) on a uniform grid at phi_abs (B, M)."""
    pos = phi_abs / step
    i0 = np.minimum(pos.astype(np.int64), table.shape[1] - 2)
    f = pos - i0
    flat = i0 + (np.arange(table.shape[0]) * table.shape[1])[:, None]
    lo, hi = table.ravel()[flat], table.ravel()[flat + 1]
    return lo + f * (hi - lo)


@lru_cache(maxsize=8)
def _influence_basis(n_modes):
    """(2N, T) rows n^2 cos(t) cos(n t) / pi and n sin(t) sin(n t) / pi on the table grid t."""
    n = np.arange(1, n_modes + 1)[:, None]
    t = (_TABLE_PHI_MAX / (_TABLE_POINTS - 1)) * np.arange(_TABLE_POINTS)
    out = np.concatenate([n**2 * np.cos(t) * np.cos(n * t), n * np.sin(t) * np.sin(n * t)], axis=0) / np.pi
    out.setflags(write=False)
    return out


def solve_contact_half_length(p, Fz, pressure, l_cur, R0, n_modes):
    """Contact half-length a [m] from the deflection fixed point (docs/physics.md, Sec. 5.3).

    The undamped ring's centre deflection under the vertical Unitire load is
    -W(0) = (F_z / (2R)) sum_j w_j eta(u_j) H(|phi_j|),  H = cos(phi) G_c + sin(phi) G_s,
    phi_j = a u_j / R (Gauss-Legendre nodes u_j, weights w_j; x = -R phi),
    with G_c = (1/pi) sum n^2 cos(n phi)/K_n and G_s = (1/pi) sum n sin(n phi)/K_n, the
    influence functions of a radial and a tangential load on W(0) (the vertical load carries
    no bristle moment, see ``project_on_ring``). H is tabulated once per trace so that each
    iteration is a cheap lookup. With the load-dependent footprint the shape factors follow a
    inside the same fixed point.
    """
    R, b = p["R"], p["b"]
    n = np.arange(1, n_modes + 1)
    K = static_stiffness(p, pressure, n)  # (B, N), speed-free (docs/physics.md, Sec. 3)
    step = _TABLE_PHI_MAX / (_TABLE_POINTS - 1)
    inv_K = 1.0 / np.broadcast_to(K, (np.shape(Fz)[0], n_modes))
    H = np.concatenate([inv_K, inv_K], axis=1) @ _influence_basis(n_modes)
    u, wq = np.polynomial.legendre.leggauss(_GAUSS_NODES)
    constant = p["footprint"] == "constant"

    def weights(a):
        n_u, lam = shape_factors(p, Fz, pressure, a)
        if constant:
            eta = unitire_shape(u, n_u, lam, p["unitire_skew"])  # (B, M)
            eta0 = unitire_shape(np.zeros(1), n_u, lam, p["unitire_skew"])
        else:  # Eq. 21 written out (the law keeps |B| <= 1, checked up front)
            A, Bc = unitire_coefficients(n_u, lam, p["unitire_skew"])
            pw = np.abs(u) ** (2 * n_u)
            eta, eta0 = A * (1 - pw) * (1 + lam * pw) * (1 + Bc * u), A
        return (Fz / (2 * R)) * wq * eta, Fz * eta0 * l_cur / (b * p["E_tread"])  # rho_tread * 2a [m^2]

    if constant:
        weight, tread_compliance = weights(None)

    def deflection(a):
        phi = np.minimum(np.abs(u) * a / R, _TABLE_PHI_MAX)
        w, tc = (weight, tread_compliance) if constant else weights(a)
        ring = np.sum(w * _table_lookup(H, step, phi), axis=1, keepdims=True)
        return ring + tc / (2 * a)

    def contact_half_length(rho):
        r = np.maximum(rho, 0.0) / R0
        return np.minimum(R0 * (p["q_ra2"] * r + p["q_ra1"] * np.sqrt(r)), A_MAX_OVER_R0 * R0)

    a = contact_half_length(Fz / 2.0e5)  # start from a 200 kN/m tyre
    done = np.zeros(np.shape(a), bool)  # a converged trace keeps its a: it does not depend on the others
    for k in range(2 * _FIXED_POINT_MAX_ITER):
        # Plain steps first; a trace still open after them (a soft tyre: the load-dependent shape makes
        # the map oscillate, slope near -1) takes half steps, which contract such a map quickly.
        a_next = contact_half_length(deflection(a))
        if k >= _FIXED_POINT_MAX_ITER:
            a_next = 0.5 * (a + a_next)
        new = ~done & (np.abs(a_next - a) < _FIXED_POINT_TOL_M)
        a = np.where(done, a, a_next)
        done |= new
        if done.all():
            break
    else:
        i = np.flatnonzero(~np.broadcast_to(done, np.shape(Fz)))[0]
        at = np.ravel(Fz)[i], np.ravel(np.broadcast_to(pressure, np.shape(Fz)))[i]
        raise ValueError(f"load_N and pressure_Pa: the prescribed contact's length has no fixed point at "
                         f"load_N={at[0]:g}, pressure_Pa={at[1]:g}; raise the pressure or lower the load")
    check_contact_fits(Fz, pressure, a >= A_MAX_OVER_R0 * R0 * (1 - 1e-9))
    return a


def check_contact_fits(load_N, pressure_Pa, too_long) -> None:
    """The one-line error, naming the first such trace's load and pressure, where ``too_long`` (any
    shape broadcasting with the load) marks a contact beyond A_MAX_OVER_R0 of the outer radius."""
    bad = np.broadcast_to(too_long, np.shape(load_N))
    if np.any(bad):
        i = np.flatnonzero(bad)[0]
        at = np.ravel(load_N)[i], np.ravel(np.broadcast_to(pressure_Pa, np.shape(load_N)))[i]
        raise ValueError(f"load_N too high for pressure_Pa: the contact would exceed {A_MAX_OVER_R0} times the outer "
                         f"radius (load_N={at[0]:g}, pressure_Pa={at[1]:g}); lower the load or raise the pressure")


def check_contact_resolved(load_N, pressure_Pa, a_m, a_min_m, load_grid) -> None:
    """The one-line error, naming the first such trace's load and pressure, where a solved contact
    half-length ``a_m`` is shorter than ``a_min_m`` (MIN_CONTACT_STEPS load-grid steps: below them the
    load on the grid no longer integrates to F_z)."""
    short = np.broadcast_to(np.asarray(a_m) < a_min_m, np.shape(load_N))
    if np.any(short):
        i = np.flatnonzero(short)[0]
        at = np.ravel(load_N)[i], np.ravel(np.broadcast_to(pressure_Pa, np.shape(load_N)))[i]
        raise ValueError(f"load_N too low for the prescribed contact: at load_N={at[0]:g}, pressure_Pa={at[1]:g} its "
                         f"half-length {np.ravel(np.broadcast_to(a_m, np.shape(load_N)))[i]:.3g} m is below "
                         f"{MIN_CONTACT_STEPS} load-grid steps ({np.min(a_min_m):.3g} m at load_grid={load_grid}); "
                         f"raise the load or load_grid")
