"""Ring and brush solved together: the kinematic tread shear of docs/physics.md, Sec. 6.

The ring is linear, so its modal amplitudes are C = (F_vert + F_tau) / D with F_vert from the
fixed vertical load and F_tau from the longitudinal stress tau (Eq. 50); the stress depends on
the ring through the belt curvature (:mod:`physics.shear`). The two are solved by a fixed point
over tau, first at free rolling (kappa = 0; each step also moves mu = 1 / R_e towards F_x = 0
by one Newton step), then, with R_e fixed, at the trace's own slip ratio (for a demanded F_x, the
same Newton steps of mu towards that F_x come first: :func:`physics.simulate.simulate_batch_at_force`).
The iteration stops when no contact point's stress changes by more than ``SHEAR_TOL`` times the
mean line load F_z / (2a); it converges by a factor of about 10 or more per step, in 4-8 steps (a test).

Unit-free block kernels: (B, 1) columns and (B, G) grids, SI in and out, no loop over traces.
"""

from __future__ import annotations

import numpy as np

from .bases import forces_from_transform, lo_hi_weights, path_synthesis, single_precision, transform
from .fixedpoint import Rows, check_rolling, solve_stage
from .ring import dynamic_stiffness_of_speed
from .shear import BristleField
from .tread import shear_stiffness

__all__ = ["SHEAR_TOL", "MU_TOL", "D_REFRESH", "solve_kinematic", "lever_arm_target"]

#: Convergence of the ring-brush fixed point: largest change of tau over F_z / (2a) [-].
SHEAR_TOL = 1e-5
MU_TOL = 5e-8  # relative Newton step of mu = 1 / R_e at which free rolling is converged
# Relative change of mu after which D(Omega = V mu) is recomputed during free rolling. Omega enters
# D through the damping only: 1e-3 of Omega changes R_e by less than 1e-10 m (a test).
D_REFRESH = 1e-3
def lever_arm_target(x, q_z, hub_height, k_x):
    """Sum of the bristle deflections [m] at zero wheel torque (free rolling, Sec. 6.5).

    The road's forces on the tyre have the moment T = H F_x + sum x q_z dx about the axle (H the
    hub height above the road); T = 0 asks for F_x = -sum x q_z dx / H (the rolling resistance of
    a pressure centre ahead of the axle) and F_x = k_x dx sum e.
    """
    return -np.sum(x * q_z, axis=1, keepdims=True) / (hub_height * k_x)


def solve_kinematic(p, c, key, phi, a, q_z, F_vert, l_cur, R0, nm):
    """Coupled ring-brush solution of one block.

    Parameters
    ----------
    p : dict
        Tyre parameters, scalars or (B, 1) columns.
    c : dict
        Operating-point columns (B, 1): ``load_N``, ``pressure_Pa``, ``speed_mps``,
        ``slip_ratio`` (kappa relative to the free-rolling radius; ignored where ``Fx_target_N``,
        a demanded F_x [N], is given).
    key, phi : tuple, ndarray (G,)
        Uniform load grid (start, step, count) [rad] and its angles, leading edge first.
    a, l_cur, R0 : ndarray (B, 1)
        Contact half-length, bristle length and unloaded outer radius [m].
    q_z : ndarray (B, G)
        Vertical line load [N/m].
    F_vert : ndarray (B, N+1) complex
        Modal forces of the vertical load alone [N/m].
    nm : int
        Number of modes N.

    Returns
    -------
    dict
        ``C`` modal amplitudes [m], ``tau`` [N/m] and ``slide`` weights on the grid,
        ``rolling_radius`` R_e [m], ``omega`` [rad/s], ``slip_ratio`` [-] (B, 1), ``iterations``
        (free rolling, slipping) of the fixed point.
    """
    R = p["R"]
    k_x = shear_stiffness(p, l_cur)  # k_x(l): the tread blocks in series with the carcass (Sec. 6.6)
    B, G = q_z.shape
    N1 = nm + 1
    n = np.arange(N1)

    def col(v):
        return np.broadcast_to(np.asarray(v, dtype=float), (B, 1)).copy()

    x = -R * phi
    inside = np.abs(x) <= a
    W = path_synthesis(key, nm)
    M32, W32 = single_precision(key, nm)
    arg_le = col(-a / R) * n
    D_of = dynamic_stiffness_of_speed(p, c["pressure_Pa"], n)
    kappa, V = col(c["slip_ratio"]), col(c["speed_mps"])
    xi = a - x
    mu_s, mu_d = (np.broadcast_to(np.asarray(v, dtype=float), (B, 1)) for v in (p["mu_s"], p["mu_d"]))
    bs = np.where(inside, (mu_s / k_x) * q_z, 0.0).astype(np.float32)
    bd = np.where(inside, (mu_d / k_x) * q_z, 0.0).astype(np.float32)
    z_t = col(0.5 * p["h"] + l_cur)
    # Zero wheel torque at free rolling: the lever arm of F_x is the hub height R0 - rho over the
    # road, rho the centre deflection under the vertical load (undamped ring + tread, Sec. 6.5).
    n_f = np.arange(N1)
    C0 = F_vert / dynamic_stiffness_of_speed(p, c["pressure_Pa"], n_f)(0.0)
    half = (G - 1) // 2  # phi = 0 is the middle point of the symmetric grid
    rho_v = -np.sum(n_f * C0.imag, axis=1, keepdims=True) + q_z[:, half:half + 1] * l_cur / (p["b"] * p["E_tread"])
    prob = Rows(
        a=col(a), sum_xi=np.sum(xi * inside, axis=1, keepdims=True), R0=col(R0), z_t=z_t,
        k_x=col(k_x), e_target=lever_arm_target(-R * phi, q_z, col(R0) - rho_v, col(k_x)),
        lam=z_t / R, V=V, inside=inside,
        w_le=np.concatenate([np.cos(arg_le), np.sin(arg_le)], axis=1) * np.concatenate([1.0 - n**2] * 2),
        tol=col(SHEAR_TOL * c["load_N"] / (2 * a * k_x)),  # on the deflection: tau = k_x e
        F_vert=F_vert, mu=1.0 / col(R0), mu_D=np.full((B, 1), np.nan),
        first_step=np.ones((B, 1), bool), slide=np.zeros((B, G), np.float32), D=None, mu_free=None,
        bristles=BristleField(inside, bs, bd), stored=("mu", "slide"),
    )
    prob.D_of = D_of  # per-trace parameters of D go with the rows, see _Rows.take
    prob.mu_s_used = mu_s.copy()
    prob.w_le32 = prob.w_le.astype(np.float32)
    ctx = _Context(M32, W, W32, N1, x, key[1])
    e, it_free = solve_stage(lambda r, x_: ctx.free_rolling(r, x_), prob, np.zeros((B, G), np.float32),
                              "free rolling", mu_d)
    mu = prob.mu.copy()  # 1 / R_e (prob.mu is updated in place by finished rows)
    it_force = 0
    if "Fx_target_N" in c:  # the free-rolling map's Newton step of mu, towards F_x = k_x dx sum e
        prob.e_target, prob.mu_free = c["Fx_target_N"] / (prob.k_x * R * key[1]), mu.copy()
        e, it_force = solve_stage(lambda r, x_: ctx.free_rolling(r, x_), prob, e, "demanded F_x", mu_d)
        kappa = prob.mu / mu - 1.0
    prob.mu_slip = (1.0 + kappa) * mu
    omega = V * prob.mu_slip  # Omega = V (1 + kappa) / R_e
    check_rolling(prob, mu, omega, "demanded F_x" if "Fx_target_N" in c else "free rolling")
    D = D_of(omega)
    it_slip = 0
    if np.any(kappa != 0):
        ctx.stage(prob, D, prob.mu_slip, prob.mu_slip)
        e, it_slip = solve_stage(lambda r, x_: ctx.slipping(r, x_), prob, e, "slipping", mu_d)
    tau = prob.k_x * e.astype(float)
    Fr, Fi = forces_from_transform(tau @ transform(key, nm), prob.lam, key[1], N1)
    C = (F_vert + Fr + 1j * Fi) / D
    return {"C": C, "tau": tau, "slide": prob.slide.astype(float), "rolling_radius": 1.0 / mu, "omega": omega,
            "iterations": (it_free, it_force + it_slip), "mu_s_used": prob.mu_s_used, "slip_ratio": kappa}


class _Context:
    """The two maps of the fixed point (free rolling, slipping) on a set of rows.

    The iterate (the bristle deflection e) and the per-point work run in float32: every term
    that enters the deflection is of its own size once mu_ref P_vert - xi, the one cancelling
    difference, has been formed in float64 (``stage``), so the rounding (about 1e-7 of e,
    1e-11 m) stays far below the tolerance SHEAR_TOL F_z / (2 a k_x) (3e-8 m at 3.8 kN).
    """

    def __init__(self, M32, W, W32, N1, x, h):
        self.M32, self.W, self.W32, self.N1, self.x, self.h = M32, W, W32, N1, x, h

    def stage(self, r, D, mu_ref, scale):
        """Fix the ring's dynamic stiffness D (B, N+1) and the reference mu of the iterate.

        Sets the vertical load's tip path P_vert and e_adh = mu_ref P_vert - xi (float32) and the
        float32 weights that take the plain transform of e to scale * z_t [Re C, -Im C] of the
        ring's shear response: C = k_x F / D, F_n = c_lo T_{n-1} + c_hi T_{n+1}
        (:func:`forces_from_transform`). Later calls (D changes by a damping term only, mu_ref by
        a small fraction) add the change of both, which is of its own small size.
        """
        if getattr(r, "D", None) is None:
            # e_adh = mu P - xi = (mu R0 - 1) xi + mu z_t R^2 (K - K_le): written so, no term cancels
            # another (mu R0 - 1 is about 0.02), and float32 holds every term to 1e-7 of itself.
            Cv = r.F_vert / D
            cs = np.concatenate([Cv.real, -Cv.imag], axis=1) * r.z_t
            Pk = cs.astype(np.float32) @ self.W32
            Pk -= np.sum(cs * r.w_le, axis=1, keepdims=True).astype(np.float32)
            xi = (r.a - self.x).astype(np.float32)
            r.Pv32 = r.R0.astype(np.float32) * xi + Pk
            r.Q32 = (mu_ref * r.R0 - 1.0).astype(np.float32) * xi + mu_ref.astype(np.float32) * Pk
        else:
            dC = r.F_vert * (1.0 / D - 1.0 / r.D)
            cs = np.concatenate([dC.real, -dC.imag], axis=1) * r.z_t
            dP = cs.astype(np.float32) @ self.W32
            dP -= np.sum(cs * r.w_le, axis=1, keepdims=True).astype(np.float32)
            r.Q32 += (mu_ref - r.mu_ref).astype(np.float32) * r.Pv32  # Q' = Q + dmu P + mu' dP
            r.Q32 += mu_ref.astype(np.float32) * dP
            r.Pv32 += dP
        r.D, r.mu_ref = D, mu_ref
        inv = (r.k_x * scale * r.z_t) / D
        c_lo, c_hi = lo_hi_weights(r.lam, self.h, self.N1)
        r.alpha = [(inv.real * c_lo).astype(np.float32), (inv.real * c_hi).astype(np.float32),
                   (inv.imag * c_lo).astype(np.float32), (inv.imag * c_hi).astype(np.float32)]

    def shear_path(self, r, e):
        """scale * z_t R^2 (K - K_le) of the ring under the stress k_x e (B, G), float32 [m^2]."""
        N1, M = self.N1, self.N1 + 2
        pr = e @ self.M32
        lo_r, hi_r, lo_i, hi_i = pr[:, :N1], pr[:, 2:N1 + 2], pr[:, M:M + N1], pr[:, M + 2:M + N1 + 2]
        a1c, a1d, a2c, a2d = r.alpha  # C = (a1 + i a2)(Fr + i Fi): Re C, -Im C
        cs = np.empty((e.shape[0], 2 * N1), np.float32)
        cs[:, :N1] = a1c * lo_r + a1d * hi_r - a2c * lo_i - a2d * hi_i
        cs[:, N1:] = -(a2c * lo_r + a2d * hi_r + a1c * lo_i + a1d * hi_i)
        S = cs @ self.W32
        S -= np.einsum("ij,ij->i", cs, r.w_le32)[:, None]
        return S

    def free_rolling(self, r, e):
        """One step at kappa = 0: ring, one Newton step of mu towards F_x = 0, bristles."""
        if np.any(~(np.abs(r.mu - r.mu_D) <= D_REFRESH * r.mu)):
            self.stage(r, r.D_of(r.V * r.mu), r.mu, 1.0)
            r.mu_D = r.mu.copy()
        S = self.shear_path(r, e)
        P = S + r.Pv32
        if r.first_step.any():  # full-adhesion root, then Newton steps on the stick/slip pattern
            sum_P = np.sum(P * r.inside, axis=1, keepdims=True, dtype=float)
            r.mu = np.where(sum_P > 0, (r.sum_xi + r.e_target) / np.where(sum_P > 0, sum_P, 1.0), r.mu)
            r.first_step[:] = False
        E = (r.mu - r.mu_ref).astype(np.float32) * r.Pv32
        E += r.Q32
        S *= r.mu.astype(np.float32)
        E += S
        g, dedmu, r.slide = r.bristles.deflection(E, P)
        dF = np.sum(dedmu, axis=1, keepdims=True, dtype=float)
        residual = np.sum(g, axis=1, keepdims=True, dtype=float) - r.e_target
        if r.mu_free is None:  # zero wheel torque
            step = residual / np.where(dF > 0, dF, np.inf)
        else:  # a demanded F_x
            from .kernels import force_step

            step = force_step(residual, dF, r.mu, r.mu_free)
        r.mu = r.mu - step
        dedmu *= step.astype(np.float32)
        g -= dedmu
        return g, np.abs(step[:, 0]) < MU_TOL * r.mu[:, 0]

    def slipping(self, r, e):
        """One step at the trace's slip ratio, R_e fixed (``stage`` at mu_ref = mu_slip)."""
        E = self.shear_path(r, e)
        E += r.Q32
        g, _, r.slide = r.bristles.deflection(E)
        return g, np.ones(e.shape[0], bool)
