"""Independent reference solver: periodic finite differences of the steady ring ODE.

It does not use the modal sum. The undamped steady equation in the fixed frame
(docs/physics.md, Sec. 3; from Eq. 45 with the inextensibility w = -v') is

    -(E I / R^4)(V^(6) + 2 V^(4) + V'') + (p0 b / R)(V^(4) + V'') + k_v V - k_w V''
        = q_v + q_w' + (q_beta + q_beta'') / R,

discretised with second-order central differences on a uniform periodic grid and solved as
one sparse linear system. It exists to validate :func:`physics.ring_response`; it is slow
(one sparse LU per call) and undamped only.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import spsolve

from .parameters import TireParameters

__all__ = ["finite_difference_response"]


def _periodic_diff(M, h):
    """First and second central-difference operators on a periodic grid of M points."""
    e = np.ones(M)
    D1 = sp.diags([-e[:-1], e[:-1]], [-1, 1], shape=(M, M), format="lil")
    D1[0, M - 1], D1[M - 1, 0] = -1.0, 1.0
    D2 = sp.diags([e[:-1], -2 * e, e[:-1]], [-1, 0, 1], shape=(M, M), format="lil")
    D2[0, M - 1], D2[M - 1, 0] = 1.0, 1.0
    return D1.tocsr() / (2 * h), D2.tocsr() / h**2


def finite_difference_response(params: TireParameters, pressure_Pa: float, q_w, q_v, q_beta,
                               z_m: float, n_points: int = 1024):
    """Undamped steady response on a periodic grid by finite differences.

    Parameters
    ----------
    params : TireParameters
        Ring parameters (``zeta`` and speed are ignored: the undamped steady shape does not
        depend on speed).
    pressure_Pa : float
        Inflation pressure [Pa].
    q_w, q_v, q_beta : callable
        Loads as functions of phi [rad] -> radial and tangential load [N/m], moment [N m/m];
        evaluated on the solver's own grid of M points.
    z_m : float
        Signed distance from the neutral line for the strain [m].
    n_points : int
        Grid points per revolution. The sixth-order operator's condition number grows like
        n_points^6, so beyond about 2048 points round-off outweighs the O(h^2) gain.

    Returns
    -------
    phi, v, w, strain : ndarray
        Grid angles [rad] from -pi, displacements [m] and strain [-].
    """
    M = n_points
    h = 2 * np.pi / M
    phi = -np.pi + h * np.arange(M)
    D1, D2 = _periodic_diff(M, h)
    D4 = D2 @ D2
    D6 = D4 @ D2
    p = params
    I_ = sp.identity(M, format="csr")
    L = (
        -(p.E * p.I / p.R**4) * (D6 + 2 * D4 + D2)
        + (pressure_Pa * p.b / p.R) * (D4 + D2)
        + p.k_v * I_
        - p.k_w * D2
    )
    qb = q_beta(phi)
    F = q_v(phi) + D1 @ q_w(phi) + (qb + D2 @ qb) / p.R
    V = spsolve(L.tocsc(), F)
    W = -(D1 @ V)
    strain = (z_m / p.R**2) * (D1 @ V + D1 @ (D2 @ V))
    return phi, V, W, strain
