"""Ring and brush solved together: the kinematic tread shear of docs/physics.md, Sec. 6.

The ring is linear, so its modal amplitudes are C = (F_vert + F_tau) / D with F_vert from the
fixed vertical load and F_tau from the longitudinal stress tau (Eq. 50); the stress depends on
the ring through the belt curvature (:mod:`physics.shear`). The two are solved by a fixed point
over tau, first at free rolling (kappa = 0; each step also moves mu = 1 / R_e towards F_x = 0
by one Newton step), then, with R_e fixed, at the trace's own slip ratio. The iteration stops
when no contact point's stress changes by more than ``SHEAR_TOL`` times the mean line load
F_z / (2a); it converges by a factor of about 10 or more per step, in 4-8 steps (a test).

Unit-free block kernels: (B, 1) columns and (B, G) grids, SI in and out, no loop over traces.
"""

from __future__ import annotations

import numpy as np

from .bases import forces_from_transform, lo_hi_weights, path_synthesis, single_precision, transform
from .ring import dynamic_stiffness_of_speed
from .shear import BristleField

__all__ = ["SHEAR_TOL", "solve_kinematic"]

#: Convergence of the ring-brush fixed point: largest change of tau over F_z / (2a) [-].
SHEAR_TOL = 1e-5
_MU_TOL = 5e-8  # relative Newton step of mu = 1 / R_e at which free rolling is converged
# Relative change of mu after which D(Omega = V mu) is recomputed during free rolling. Omega enters
# D through the damping only: 1e-3 of Omega changes R_e by less than 1e-10 m (a test).
_D_REFRESH = 1e-3
_MAX_ITER = 30  # converged traces need 4-12 steps; beyond this a trace cycles (see _solve_stage)
_ROUNDING_ACCEPT = 30.0  # residual [tolerances] accepted after _MAX_ITER: float32 rounding, not a cycle


def solve_kinematic(p, c, key, phi, a, q_z, F_vert, l_cur, R0, nm):
    """Coupled ring-brush solution of one block.

    Parameters
    ----------
    p : dict
        Tyre parameters, scalars or (B, 1) columns.
    c : dict
        Operating-point columns (B, 1): ``load_N``, ``pressure_Pa``, ``speed_mps``,
        ``slip_ratio`` (kappa relative to the free-rolling radius).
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
        ``rolling_radius`` R_e [m], ``omega`` [rad/s] (B, 1), ``iterations`` (free rolling,
        slipping) of the fixed point.
    """
    R, k_x = p["R"], p["k_x"]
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
    prob = _Rows(
        a=col(a), sum_xi=np.sum(xi * inside, axis=1, keepdims=True), R0=col(R0), z_t=col(0.5 * p["h"] + l_cur),
        k_x=col(k_x),
        lam=col(l_cur / R), V=V, inside=inside,
        w_le=np.concatenate([np.cos(arg_le), np.sin(arg_le)], axis=1) * np.concatenate([1.0 - n**2] * 2),
        tol=col(SHEAR_TOL * c["load_N"] / (2 * a * k_x)),  # on the deflection: tau = k_x e
        F_vert=F_vert, mu=1.0 / col(R0), mu_D=np.full((B, 1), np.nan),
        first_step=np.ones((B, 1), bool), slide=np.zeros((B, G), np.float32), D=None,
        bristles=BristleField(inside, bs, bd),
    )
    prob.D_of = D_of  # per-trace parameters of D go with the rows, see _Rows.take
    prob.mu_s_used = mu_s.copy()
    prob.w_le32 = prob.w_le.astype(np.float32)
    ctx = _Context(M32, W, W32, N1, x, key[1])
    e, it_free = _solve_stage(lambda r, x_: ctx.free_rolling(r, x_), prob, np.zeros((B, G), np.float32),
                              "free rolling", mu_d)
    mu = prob.mu
    prob.mu_slip = (1.0 + kappa) * mu
    omega = V * prob.mu_slip  # Omega = V (1 + kappa) / R_e
    D = D_of(omega)
    it_slip = 0
    if np.any(kappa != 0):
        ctx.stage(prob, D, prob.mu_slip, prob.mu_slip)
        e, it_slip = _solve_stage(lambda r, x_: ctx.slipping(r, x_), prob, e, "slipping", mu_d)
    tau = prob.k_x * e.astype(float)
    Fr, Fi = forces_from_transform(tau @ transform(key, nm), prob.lam, key[1], N1)
    C = (F_vert + Fr + 1j * Fi) / D
    return {"C": C, "tau": tau, "slide": prob.slide.astype(float), "rolling_radius": 1.0 / mu, "omega": omega,
            "iterations": (it_free, it_slip), "mu_s_used": prob.mu_s_used}


#: Static friction used where the fixed point cycles, as fractions of the way from mu_d to mu_s.
_STATIC_FRICTION_STEPS = (0.9, 0.75, 0.5, 0.25, 0.0)


def _solve_stage(step, prob, x, what, mu_d):
    """:func:`_anderson`, and for the traces whose fixed point cycles the stick/slip bistability fix.

    With mu_s > mu_d a bristle that touches the static bound anywhere drops to the sliding bound,
    so the stress can jump when the adhesion deflection grazes the bound (at the centre dip of a
    saddle footprint, say): the steady stick/slip state is then bistable and the iteration
    cycles (about one trace in 50,000 of the default dataset's ranges). Such traces are solved
    again with the static coefficient lowered towards mu_d in steps (``_STATIC_FRICTION_STEPS``)
    until the fixed point exists; ``prob.mu_s_used`` records what was used (docs/physics.md,
    Sec. 6.4). mu_s = mu_d has no hysteresis and always converges.
    """
    out, it, failed = _anderson(step, prob, x, what)
    for f in _STATIC_FRICTION_STEPS:
        if not failed.any():
            break
        rows = np.flatnonzero(failed)
        sub = prob.take(rows)
        mu_s_new = mu_d[rows] + f * (sub.mu_s_used - mu_d[rows])
        bs = (sub.bristles.bs * (mu_s_new / sub.mu_s_used)).astype(np.float32)  # bs is mu_s q_z / k_x
        sub.bristles = BristleField(sub.bristles.inside, bs, sub.bristles.bd)
        sub.first_step[:] = False
        sub_out, sub_it, sub_failed = _anderson(step, sub, x[rows], what)
        ok = ~sub_failed
        out[rows[ok]] = sub_out[ok]
        sub.mu_s_used = mu_s_new
        prob.put(rows[ok], sub.take(ok), ("mu", "slide", "mu_s_used"))
        prob.bristles.bs[rows[ok]] = bs[ok]
        it = max(it, sub_it)
        failed[rows[ok]] = False
    if failed.any():
        raise RuntimeError(f"ring-brush fixed point ({what}): {np.count_nonzero(failed)} trace(s) did not "
                           "converge even without static friction")
    return out, it


class _Rows:
    """Per-trace arrays of the coupled problem; ``take`` restricts them to some traces."""

    def __init__(self, **arrays):
        self.__dict__.update(arrays)

    def take(self, rows):
        out = _Rows()
        for k, v in self.__dict__.items():
            if k == "D_of":
                out.D_of = v.take(rows)
            elif isinstance(v, BristleField):
                out.__dict__[k] = v.take(rows)
            elif isinstance(v, list):
                out.__dict__[k] = [x[rows] for x in v]
            elif v is None:
                out.__dict__[k] = None
            else:
                out.__dict__[k] = v[rows]
        return out

    def put(self, rows, other, names):
        """Write ``names`` of the restricted ``other`` back into rows ``rows``."""
        for k in names:
            self.__dict__[k][rows] = other.__dict__[k]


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
        if np.any(~(np.abs(r.mu - r.mu_D) <= _D_REFRESH * r.mu)):
            self.stage(r, r.D_of(r.V * r.mu), r.mu, 1.0)
            r.mu_D = r.mu.copy()
        S = self.shear_path(r, e)
        P = S + r.Pv32
        if r.first_step.any():  # full-adhesion root, then Newton steps on the stick/slip pattern
            sum_P = np.sum(P * r.inside, axis=1, keepdims=True, dtype=float)
            r.mu = np.where(sum_P > 0, r.sum_xi / np.where(sum_P > 0, sum_P, 1.0), r.mu)
            r.first_step[:] = False
        E = (r.mu - r.mu_ref).astype(np.float32) * r.Pv32
        E += r.Q32
        S *= r.mu.astype(np.float32)
        E += S
        g, dedmu, r.slide = r.bristles.deflection(E, P)
        dF = np.sum(dedmu, axis=1, keepdims=True, dtype=float)
        step = np.sum(g, axis=1, keepdims=True, dtype=float) / np.where(dF > 0, dF, np.inf)
        r.mu = r.mu - step
        dedmu *= step.astype(np.float32)
        g -= dedmu
        return g, np.abs(step[:, 0]) < _MU_TOL * r.mu[:, 0]

    def slipping(self, r, e):
        """One step at the trace's slip ratio, R_e fixed (``stage`` at mu_ref = mu_slip)."""
        E = self.shear_path(r, e)
        E += r.Q32
        g, _, r.slide = r.bristles.deflection(E)
        return g, np.ones(e.shape[0], bool)


def _anderson(step, prob, x, what):
    """Fixed point x = g(x) of ``step(rows, x) -> (g, row_ok)`` with Anderson(1) mixing.

    Per trace: x_{k+1} = g_k - gamma_k (g_k - g_{k-1}), gamma_k = <f_k, df> / <df, df>,
    f = g - x, df = f_k - f_{k-1} (plain iteration for the first step). A trace is done when
    every |g - x| is below its tolerance ``prob.tol`` and ``row_ok`` holds; its g, ``mu`` and
    ``slide`` go back into ``prob`` and the remaining traces go on alone (so that rounding noise
    is not stirred by further mixing, and finished traces cost nothing). A trace whose residual
    stops shrinking (mixing can cycle on the stick/slip switches) goes on with the plain
    iteration, a contraction where the stick/slip map is continuous. After _MAX_ITER steps a
    trace whose residual is within _ROUNDING_ACCEPT tolerances is kept (float32 rounding of the
    shear products); the others have cycled. Returns the g of every trace, the number of map
    evaluations and the traces that cycled.
    """
    B = x.shape[0]
    out = np.empty_like(x)
    rows = np.arange(B)
    r = prob
    f_prev = g_prev = r_prev = None
    plain = np.zeros((B, 1), bool)
    finished = np.zeros(B, bool)  # done and stored; kept frozen until the rows are compacted
    for it in range(_MAX_ITER):
        g, row_ok = step(r, x)
        f = g - x
        res = np.maximum(f.max(axis=1), -f.min(axis=1)).astype(float) / r.tol[:, 0]
        done = row_ok & (res <= 1.0)
        new = done & ~finished
        if new.any():
            out[rows[new]] = g[new]
            prob.put(rows[new], r.take(new), ("mu", "slide"))
            finished |= new
            if finished.all():
                return out, it + 1, np.zeros(B, bool)
        if r_prev is not None:
            plain[:, 0] |= res > 0.5 * r_prev
        if f_prev is None:
            x = g
        else:
            df = f_prev
            np.subtract(f, f_prev, out=df)
            num = np.einsum("ij,ij->i", f, df)[:, None]
            den = np.einsum("ij,ij->i", df, df)[:, None]
            gamma = np.where((den > 0) & ~plain, num / np.where(den > 0, den, 1.0), 0.0).astype(np.float32)
            x = g_prev
            np.subtract(g, g_prev, out=x)
            x *= -gamma
            x += g
        x[finished] = g[finished]
        f_prev, g_prev, r_prev = f, g, res
        if finished.any() and (np.count_nonzero(finished) > 0.3 * finished.size or it >= 6):
            keep = ~finished
            rows, r, x, f_prev, g_prev, r_prev, plain, finished = (
                rows[keep], r.take(keep), x[keep], f_prev[keep], g_prev[keep], r_prev[keep], plain[keep],
                finished[keep])
    # A trace still moving, but by less than _ROUNDING_ACCEPT tolerances, sits at the float32
    # rounding of the shear products: its last map output is kept. Larger residuals cycle.
    left = ~finished
    floor = left & (r_prev <= _ROUNDING_ACCEPT)
    out[rows[left]] = g_prev[left]
    prob.put(rows[floor], r.take(floor), ("mu", "slide"))
    failed = np.zeros(B, bool)
    failed[rows[left & ~floor]] = True
    return out, _MAX_ITER, failed
