"""Steady rolling response of the flexible ring by modal superposition (Eqs. 45-59).

The ring rotates at Omega under loads that are fixed in space (the contact). In the fixed
frame each mode n obeys D_n C_n = F_n (docs/physics.md, Sec. 3) with

    D_n = k_n - m_n (n Omega)^2 + g_n (n Omega) + i (n Omega) c_n = K_n + i n Omega c_n,

m_n, g_n, k_n and c_n being the rotating-frame coefficients of Eq. 47 and its damped form.
All Omega^2 terms cancel, so the undamped steady shape is independent of speed; damping
delays every mode by gamma_n = atan(n Omega c_n / K_n) / n towards the trailing edge (phi > 0).
The tangential displacement is V(phi) = Re sum_n C_n exp(i n phi), W = -V' (Eq. 15) and the
circumferential strain at signed distance z from the neutral line is

    eps(phi; z) = (z / R^2)(V' + V''') = (z / R^2) Re sum_n i (n - n^3) C_n exp(i n phi)

(Eqs. 13, 58-59; the inner liner is z = -y).

The public functions validate their input; the ``_``-prefixed kernels are unit-free array
code (SI in, SI out) with a leading batch axis and no Python loop over traces.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from .parameters import TireParameters

__all__ = [
    "RingResponse",
    "ring_response",
    "point_load_response",
    "modal_stiffness",
    "static_stiffness",
]


@dataclass(frozen=True)
class RingResponse:
    """Steady response of the ring at the evaluation angles.

    Attributes
    ----------
    phi : ndarray
        Evaluation angles [rad] (fixed frame, from the contact centre).
    v, w : ndarray
        Tangential and radial displacement of the neutral line [m].
    strain : ndarray
        Circumferential strain at the requested distance z from the neutral line [-].
    coefficients : ndarray, complex
        Modal amplitudes C_n [m], n = 0..n_modes, last axis.
    """

    phi: np.ndarray
    v: np.ndarray
    w: np.ndarray
    strain: np.ndarray
    coefficients: np.ndarray


def _col(x):
    """Scalar or (B,) array as a (B, 1) column (or a 0-d array), float64."""
    x = np.asarray(x, dtype=float)
    return x[..., None] if x.ndim else x


def modal_stiffness(p, pressure_Pa, omega_rad_s, n):
    """Fixed-frame modal stiffness K_n and damping c_n of the rolling ring.

    Parameters
    ----------
    p : mapping or TireParameters
        Ring parameters; entries may be (B, 1) columns for per-trace values.
    pressure_Pa, omega_rad_s : array_like
        Inflation pressure [Pa] and wheel angular speed [rad/s], scalars or (B, 1) columns.
    n : ndarray, shape (N,)
        Mode numbers.

    Returns
    -------
    K : ndarray (..., N)
        Speed-independent stiffness [N/m^2] (docs/physics.md, Sec. 3):
        E I n^2 (n^2 - 1)^2 / R^4 + (p0 b / R) n^2 (n^2 - 1) + k_v + k_w n^2.
    c : ndarray (..., N)
        Modal damping 2 zeta sqrt(m_n k_n) [N s/m^2] with the rotating-frame m_n and k_n of
        Eq. 47 (the bracket lost in the paper's text restored: (E I n^2/R^4 + sigma0 A/R^2)
        multiplies (n^2 - 1)^2; sigma0 A from Eq. 30).
    """
    g = p if isinstance(p, dict) else p.__dict__
    R, h, b, E, rho = g["R"], g["h"], g["b"], g["E"], g["rho"]
    k_w, k_v, zeta = g["k_w"], g["k_v"], g["zeta"]
    A, I = b * h, b * h**3 / 12.0
    rhoA = rho * A
    n2 = n.astype(float) ** 2
    Om2 = omega_rad_s**2
    K = static_stiffness(p, pressure_Pa, n)
    m_n = rhoA * (1 + n2)
    sigma0A = pressure_Pa * b * R + rhoA * R**2 * Om2  # Eq. 30
    k_rot = (
        (E * I * n2 / R**4 + sigma0A / R**2) * (n2 - 1) ** 2
        + (pressure_Pa * b / R) * (n2 - 1)
        + k_v
        + k_w * n2
        - rhoA * Om2 * (1 + n2)
    )  # Eq. 47
    if np.any(k_rot <= 0):
        raise ValueError("omega_rad_s is above the ring's critical speed (a modal stiffness k_n <= 0)")
    c = 2.0 * zeta * np.sqrt(m_n * k_rot)
    return K, c


def static_stiffness(p, pressure_Pa, n):
    """The speed-independent modal stiffness K_n of :func:`modal_stiffness` alone [N/m^2]."""
    g = p if isinstance(p, dict) else p.__dict__
    R, h, b, E = g["R"], g["h"], g["b"], g["E"]
    I = b * h**3 / 12.0
    n2 = n.astype(float) ** 2
    return E * I * n2 * (n2 - 1) ** 2 / R**4 + (pressure_Pa * b / R) * n2 * (n2 - 1) + g["k_v"] + g["k_w"] * n2


class _DynamicStiffness:
    """D_n(Omega) = K_n + i n Omega sqrt(4 zeta^2 m_n (k0_n + Omega^2 k2_n)), rows restrictable."""

    def __init__(self, K, k0, k2, m2z, n):
        self.K, self.k0, self.k2, self.m2z, self.n = K, k0, k2, m2z, n

    def __call__(self, omega_rad_s):
        k_rot = self._k_rot(omega_rad_s)
        if np.any(k_rot <= 0):
            raise ValueError("omega_rad_s is above the ring's critical speed (a modal stiffness k_n <= 0)")
        return self.K + 1j * (self.n * omega_rad_s) * np.sqrt(self.m2z * k_rot)

    def admits(self, omega_rad_s):
        """Per row: whether omega_rad_s [rad/s] (B, 1) lies below the ring's critical speed (every k_n > 0)."""
        return np.all(self._k_rot(omega_rad_s) > 0, axis=-1)

    def _k_rot(self, omega_rad_s):  # k_n of Eq. 47 at the speed
        return self.k0 + omega_rad_s**2 * self.k2

    def take(self, rows):
        def part(v):
            return v[rows] if np.ndim(v) == 2 and v.shape[0] > 1 else v
        return _DynamicStiffness(part(self.K), part(self.k0), part(self.k2), part(self.m2z), self.n)


def dynamic_stiffness_of_speed(p, pressure_Pa, n):
    """D_n(Omega) = K_n + i n Omega c_n(Omega) as a function of the wheel speed [N/m^2].

    The same numbers as :func:`_dynamic_stiffness` (to rounding) with the speed-free parts
    computed once: k_n of Eq. 47 is k0_n + Omega^2 rho A ((n^2 - 1)^2 - (1 + n^2)).
    Per-trace parameters must be (B, 1) columns of one batch size B (rows can be taken).
    """
    K = static_stiffness(p, pressure_Pa, n)
    g = p if isinstance(p, dict) else p.__dict__
    rhoA = g["rho"] * g["b"] * g["h"]
    n2 = n.astype(float) ** 2
    # k0: Eq. 47 at Omega = 0 (sigma0 A = p0 b R); k2: its Omega^2 coefficient.
    E, I, R = g["E"], g["b"] * g["h"] ** 3 / 12.0, g["R"]
    k0 = ((E * I * n2 / R**4 + pressure_Pa * g["b"] * R / R**2) * (n2 - 1) ** 2
          + (pressure_Pa * g["b"] / R) * (n2 - 1) + g["k_v"] + g["k_w"] * n2)
    k2 = rhoA * ((n2 - 1) ** 2 - (1 + n2))
    m2z = 4.0 * g["zeta"] ** 2 * rhoA * (1 + n2)
    B = max(np.shape(np.asarray(v))[0] if np.ndim(v) == 2 else 1 for v in (K, k0, k2, m2z))
    return _DynamicStiffness(*(np.broadcast_to(v, (B,) + np.shape(v)[-1:]) if np.ndim(v) == 2 else v
                               for v in (K, k0, k2, m2z)), n)


def _dynamic_stiffness(p, pressure_Pa, omega_rad_s, n):
    """D_n = K_n + i n Omega c_n (docs/physics.md, Sec. 3; the paper's A_n1, gamma_n of Eq. 54)."""
    K, c = modal_stiffness(p, pressure_Pa, omega_rad_s, n)
    return K + 1j * (n * omega_rad_s) * c


@lru_cache(maxsize=32)
def _fourier_basis(key, n_modes):
    """cos(n phi), sin(n phi) on the uniform grid ``key``, stacked as (G, 2(N+1)); cached."""
    phi = key[0] + key[1] * np.arange(key[2])
    n = np.arange(n_modes + 1)
    arg = np.outer(phi, n)
    basis = np.concatenate([np.cos(arg), np.sin(arg)], axis=1)
    basis.setflags(write=False)
    return basis


def _grid_key(phi):
    """(start, step, count) of a uniform grid; raises if the grid is not uniform."""
    phi = np.asarray(phi, dtype=float)
    if phi.ndim != 1 or phi.size < 2:
        raise ValueError("phi_load must be a 1-D grid of at least two angles [rad]")
    d = np.diff(phi)
    step = (phi[-1] - phi[0]) / (phi.size - 1)
    if step <= 0 or np.max(np.abs(d - step)) > 1e-6 * step:
        raise ValueError("phi_load must be uniformly spaced and increasing")
    if phi[-1] - phi[0] >= 2 * np.pi:
        raise ValueError("phi_load must span less than one revolution (2 pi rad)")
    return (float(phi[0]), float(step), int(phi.size))


def _generalised_forces(key, q_w, q_v, q_beta, R, n_modes):
    """Modal forces F_n (Eq. 50, integrated by parts) from loads on a uniform grid.

    F_n = (1/pi) int [q_v + i n q_w + (1 - n^2) q_beta / R] exp(-i n phi) dphi, n >= 1
    (1/(2 pi) for n = 0); the integral is the trapezoid rule on the grid, exact to O(h^2) for
    the contact loads, which are continuous and vanish at both contact edges.
    """
    basis = _fourier_basis(key, n_modes)
    step = key[1]
    N1 = n_modes + 1
    loads = np.stack(np.broadcast_arrays(q_v, q_w, q_beta), axis=0)  # (3, ..., G)
    proj = (loads @ basis) * step  # (3, ..., 2 N1): cos part then sin part
    spec = proj[..., :N1] - 1j * proj[..., N1:]  # int q exp(-i n phi) dphi
    n = np.arange(N1)
    F = (spec[0] + 1j * n * spec[1] + (1 - n**2) * spec[2] / R) / np.pi
    F[..., 0] *= 0.5
    return F


@lru_cache(maxsize=32)
def _synthesis_basis(key, n_modes):
    """exp(i n phi) rows for uniform evaluation grids, (N+1, K) complex; cached."""
    phi = key[0] + key[1] * np.arange(key[2])
    out = np.exp(1j * np.outer(np.arange(n_modes + 1), phi))
    out.setflags(write=False)
    return out


def _synthesise(C, phi_eval, R, z_m, n_modes):
    """V, W and strain at phi_eval from modal amplitudes C (..., N+1) (Eqs. 55-59)."""
    phi_eval = np.asarray(phi_eval, dtype=float)
    n = np.arange(n_modes + 1)
    try:
        E = _synthesis_basis(_grid_key(phi_eval), n_modes)
    except ValueError:
        E = np.exp(1j * np.outer(n, phi_eval.ravel()))
    v = (C @ E).real
    w = ((-1j * n * C) @ E).real
    strain = (z_m / R**2) * ((1j * (n - n**3) * C) @ E).real
    shape = C.shape[:-1] + phi_eval.shape
    return v.reshape(shape), w.reshape(shape), strain.reshape(shape)


def _checked_scalar_or_batch(name, value, positive=True, allow_zero=False):
    arr = np.asarray(value, dtype=float)
    if arr.ndim > 1:
        raise ValueError(f"{name} must be a scalar or a 1-D array of per-trace values")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite")
    if positive and (np.any(arr < 0) if allow_zero else np.any(arr <= 0)):
        rng = "[0, inf)" if allow_zero else "(0, inf)"
        raise ValueError(f"{name} must lie in {rng}, got min {arr.min():g}")
    return arr


def ring_response(params: TireParameters, pressure_Pa, omega_rad_s, phi_load, q_w, q_v, q_beta,
                  phi_eval, z_m) -> RingResponse:
    """Steady response of the rolling ring to distributed loads fixed in space.

    Parameters
    ----------
    params : TireParameters
        Ring parameters (``params.n_modes`` modes, n = 0..n_modes).
    pressure_Pa : float or ndarray (B,)
        Inflation pressure [Pa].
    omega_rad_s : float or ndarray (B,)
        Wheel angular speed [rad/s], >= 0.
    phi_load : ndarray (G,)
        Uniform, increasing grid of load angles [rad] (fixed frame, from the contact centre,
        positive in the direction of material motion); loads are zero outside it.
    q_w, q_v : ndarray (G,) or (B, G)
        Radial (+ outward) and tangential (+ with material motion) loads per unit length of
        the neutral line [N/m].
    q_beta : ndarray (G,) or (B, G)
        Distributed moment per unit length [N m/m], + in the sense of the section rotation.
    phi_eval : ndarray (K,)
        Angles at which to evaluate the response [rad].
    z_m : float
        Signed distance from the neutral line at which the strain is taken [m] (outward > 0;
        the inner liner is ``-params.y``).

    Returns
    -------
    RingResponse
        ``v``, ``w`` [m] and ``strain`` [-] with shape (K,) or (B, K).

    Examples
    --------
    >>> import numpy as np
    >>> from physics import TireParameters, ring_response
    >>> p = TireParameters()
    >>> phi = np.linspace(-0.2, 0.2, 201)
    >>> q_w = -20000.0 * np.cos(np.pi * phi / 0.4) ** 2     # inward radial load [N/m]
    >>> r = ring_response(p, 2.1e5, 35.0, phi, q_w, 0 * phi, 0 * phi, np.array([0.0]), -p.y)
    >>> bool(r.strain[0] > 0)                                # tension at the liner, centre
    True
    """
    if not isinstance(params, TireParameters):
        raise ValueError("params must be a TireParameters instance")
    pressure = _checked_scalar_or_batch("pressure_Pa", pressure_Pa)
    omega = _checked_scalar_or_batch("omega_rad_s", omega_rad_s, allow_zero=True)
    key = _grid_key(phi_load)
    loads = []
    for name, q in (("q_w", q_w), ("q_v", q_v), ("q_beta", q_beta)):
        q = np.asarray(q, dtype=float)
        if q.shape[-1:] != (key[2],) or q.ndim > 2:
            raise ValueError(f"{name} must have shape (G,) or (B, G) with G = len(phi_load) = {key[2]}")
        if not np.all(np.isfinite(q)):
            raise ValueError(f"{name} must be finite")
        loads.append(q)
    if not np.isfinite(z_m):
        raise ValueError("z_m must be finite")
    n = np.arange(params.n_modes + 1)
    D = _dynamic_stiffness(params, _col(pressure), _col(omega), n)
    F = _generalised_forces(key, *loads, params.R, params.n_modes)
    C = F / D
    v, w, strain = _synthesise(C, phi_eval, params.R, z_m, params.n_modes)
    return RingResponse(np.asarray(phi_eval, dtype=float), v, w, strain, C)


def point_load_response(params: TireParameters, pressure_Pa, omega_rad_s, phi0, Q_w, Q_v, Q_beta,
                        phi_eval, z_m) -> RingResponse:
    """Steady response to concentrated loads fixed in space at phi0 (Sec. 3.2.2, Eqs. 51-54).

    The Dirac loads Q_w, Q_v [N] and Q_beta [N m] give F_n = (1/pi) [Q_v + (1 - n^2) Q_beta / R
    + i n Q_w] exp(-i n phi0) (halved for n = 0). Arguments as in :func:`ring_response`.
    """
    if not isinstance(params, TireParameters):
        raise ValueError("params must be a TireParameters instance")
    pressure = _checked_scalar_or_batch("pressure_Pa", pressure_Pa)
    omega = _checked_scalar_or_batch("omega_rad_s", omega_rad_s, allow_zero=True)
    for name, q in (("phi0", phi0), ("Q_w", Q_w), ("Q_v", Q_v), ("Q_beta", Q_beta)):
        if not np.all(np.isfinite(np.asarray(q, dtype=float))):
            raise ValueError(f"{name} must be finite")
    n = np.arange(params.n_modes + 1)
    F = (
        (_col(Q_v) + (1 - n**2) * _col(Q_beta) / params.R + 1j * n * _col(Q_w))
        * np.exp(-1j * n * _col(phi0))
        / np.pi
    )
    F[..., 0] *= 0.5
    C = F / _dynamic_stiffness(params, _col(pressure), _col(omega), n)
    v, w, strain = _synthesise(C, phi_eval, params.R, z_m, params.n_modes)
    return RingResponse(np.asarray(phi_eval, dtype=float), v, w, strain, C)
