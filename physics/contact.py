"""Contact loads: Unitire vertical pressure, brush longitudinal stress, projection on the ring.

Conventions (``docs/physics.md``): road coordinate x positive forward (direction of travel),
contact from the trailing edge x = -a to the leading edge x = +a, u = x / a. Longitudinal
stress ``tau`` is the road's force on the tyre per unit contact length, positive forward.
Ring angle phi is measured from the contact centre in the direction of material motion; the
flattened, inextensible ring puts the belt point at arc length R phi above x = -R phi, so the
leading edge is at phi < 0.

All functions are unit-free array kernels (SI in, SI out) that broadcast over leading axes.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "unitire_coefficients",
    "unitire_shape",
    "brush_stress",
    "project_on_ring",
]


def unitire_coefficients(n, lam, skew):
    """Coefficients A and B of the Unitire shape (Eq. 22).

    Parameters
    ----------
    n : array_like
        Uniformity factor [-], n >= 0.5.
    lam : array_like
        Concave-convex factor [-], lam > -1.
    skew : array_like
        Skew factor Delta/a [-]; positive moves the centre of pressure forward (x > 0).

    Returns
    -------
    A, B : ndarray
        With these, the integral of eta over [-1, 1] is 2 and the integral of eta*u is
        2*Delta/a (Eq. 21).
    """
    n, lam, skew = (np.asarray(v, dtype=float) for v in (n, lam, skew))
    A = (2 * n + 1) * (4 * n + 1) / (2 * n * (4 * n + 1 + lam))
    B = (
        3 * (2 * n + 3) * (4 * n + 3) * (4 * n + 1 + lam)
        / ((2 * n + 1) * (4 * n + 1) * (4 * n + 3 + 3 * lam))
        * skew
    )
    return A, B


def unitire_shape(u, n, lam, skew):
    """Dimensionless Unitire pressure eta(u) (Eq. 21), zero outside |u| <= 1.

    eta(u) = A (1 - |u|^(2n)) (1 + lam |u|^(2n)) (1 + B u). The paper writes (1 - B u) with
    Delta measured backwards; here +skew is a forward shift (rolling resistance).

    Raises
    ------
    ValueError
        If |B| > 1 (eta would turn negative at an edge).
    """
    A, B = unitire_coefficients(n, lam, skew)
    if np.any(np.abs(B) > 1.0):
        raise ValueError(
            "unitire_skew too large for this unitire_n/unitire_lambda: |B| must be <= 1 "
            f"(got max |B| = {np.max(np.abs(B)):.3g}); reduce |unitire_skew|"
        )
    u = np.asarray(u, dtype=float)
    inside = np.abs(u) <= 1.0
    p = np.abs(np.where(inside, u, 1.0)) ** (2 * np.asarray(n, dtype=float))
    eta = A * (1 - p) * (1 + np.asarray(lam) * p) * (1 + B * u)
    return np.where(inside, eta, 0.0)


def brush_stress(x, a, q_z, slip_ratio, k_x, mu_s, mu_d):
    """Brush-model longitudinal stress tau_x(x) (Eq. 23) [N/m], road on tyre, + forward.

    Adhesion: tau = k_x (a - x) * slip_ratio, the bristle deflection growing from the leading
    edge x = a. Once |tau| would exceed mu_s q_z the bristle slides with mu_d q_z sgn(slip)
    and, as in Pacejka's brush model, keeps sliding to the trailing edge (a bristle that has
    slipped cannot re-adhere within one passage). Slip ratio follows SAE/ISO 8855:
    kappa = (Omega R_e - V) / V, positive when driving (forward force on the tyre), negative
    when braking. The paper's eps_x = (V - Omega R) / V is -kappa.

    Parameters
    ----------
    x : ndarray, shape (..., G)
        Road coordinate of the grid points [m], ordered from the leading edge (x = +a) to the
        trailing edge (decreasing x). Points outside |x| <= a get zero stress.
    a : array_like, shape (..., 1)
        Contact half-length [m].
    q_z : ndarray, shape (..., G)
        Vertical line load at the grid points [N/m].
    slip_ratio, k_x, mu_s, mu_d : array_like, shape (..., 1)
        Slip ratio [-], tread stiffness [N/m^2], static and sliding friction [-].

    Returns
    -------
    tau : ndarray, shape (..., G)
        Longitudinal stress [N/m]; its integral over x is the longitudinal force F_x [N].
    sliding : ndarray of bool
        Where the tread slides.
    """
    inside = np.abs(x) <= a
    tau_adhesion = k_x * (a - x) * slip_ratio
    exceeds = inside & (np.abs(tau_adhesion) > mu_s * q_z)
    sliding = np.logical_or.accumulate(exceeds, axis=-1) & inside
    tau = np.where(sliding, mu_d * q_z * np.sign(slip_ratio), tau_adhesion)
    return np.where(inside, tau, 0.0), sliding


def project_on_ring(phi, q_z, tau, l):
    """Ring loads from road loads (Eq. 57) [per unit length of the neutral line].

    The inextensible ring keeps its length when the contact flattens it, so the belt point
    above road coordinate x is the one at arc length -x from the contact centre: x = -R phi
    and a road load per unit road length is a ring load per unit neutral-line length. It is
    resolved on the undeformed e_r (outward) and e_theta (direction of material motion):

        q_w    = -(q_z cos phi + tau sin phi)     radial [N/m]
        q_v    =   q_z sin phi - tau cos phi      tangential [N/m]
        q_beta = -l tau cos phi                   bristle moment [N m/m]

    q_beta = l * (tangential part of the longitudinal stress) is Eq. 57 (the paper's
    q_beta = l tau_x): the tangential tip force acts on the ring through the bristle of length
    l, which is how wear enters. The paper drops the tangential part q_z sin(phi) of the
    vertical load; it is kept in q_v here so that the ring loads balance F_z vertically and
    F_x longitudinally exactly (a tested property), but it carries no bristle moment: in the
    flattened contact the bristles stand normal to the road, so the vertical force has no arm.
    At zero longitudinal stress the bristle length therefore has no effect, as in the paper.

    Parameters
    ----------
    phi : ndarray, shape (..., G)
        Ring angles of the load points [rad], phi = -x / R.
    q_z, tau : ndarray, shape (..., G)
        Vertical and longitudinal road loads per unit road length [N/m].
    l : array_like, shape (..., 1)
        Bristle length (current tread thickness) [m].
    """
    c, s = np.cos(phi), np.sin(phi)
    q_v_tau = -tau * c
    return -(q_z * c + tau * s), q_z * s + q_v_tau, l * q_v_tau
