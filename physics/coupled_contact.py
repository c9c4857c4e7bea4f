"""Ring, tread shear and conforming contact solved together (docs/physics.md, Secs. 5.4 and 6.4).

The counterpart of :mod:`physics.coupled` for ``contact="conforming"``: the vertical line load is
no longer fixed but follows the ring (:mod:`physics.conforming`). One step of the fixed point
solves the ring under the current pressure and bristle stress, takes one Newton step of the
contact, and advances the bristles along the new contact (leading edge, friction bounds) with
the belt's tip path; at free rolling it also takes one Newton step of mu = 1 / R_e towards zero
wheel torque. Stages: the vertical contact alone (Newton to CONTACT_TOL), free rolling, then the
trace's slip ratio with R_e fixed (for a demanded F_x instead of a slip ratio, a stage of Newton
steps of mu towards that F_x comes first, see :func:`physics.simulate.simulate_batch_at_force`);
the paper's slip-only brush (``tread_shear="slip_only"``) has one stage at Omega = V / R0. A trace
is done when the bristle deflection moves by less than SHEAR_TOL F_z / (2 a k_x), the contact's
Winkler residual is below CONTACT_TOL F_z / (2a) and, at free rolling (or towards the demanded
F_x), the Newton step of mu is below MU_TOL.

Unit-free block kernels: (B, 1) columns and (B, G) grids, SI in and out, no loop over traces.
"""

from __future__ import annotations

import numpy as np

from .bases import forces_from_transform, lo_hi_weights, transform
from .conforming import (
    CONTACT_TOL,
    INNER_GAIN,
    INNER_MAX,
    INNER_MAX_RETRY,
    contact_grid,
    final_pressure,
    newton_factors,
    preconditioner,
    solve_vertical,
)
from .coupled import D_REFRESH, MU_TOL, SHEAR_TOL
from .fixedpoint import Rows, check_rolling, solve_stage
from .ring import dynamic_stiffness_of_speed
from .tread import radial_stiffness, shear_stiffness

FREE_ROLLING, SLIPPING, SLIP_ONLY, FORCE = 0, 1, 2, 4  # the modes of physics.kernels.conforming_step

__all__ = ["solve_conforming", "start_halves"]

_STORED = ("mu", "slide", "q", "rho", "q_w", "x_le", "x_te", "overflow")
#: Per-trace arrays that row restriction shares instead of copying (the kernel reads row ``rows[b]``).
_SHARED = ("A", "A_K", "LU", "piv", "sig")
#: After the vertical start the coupled stages use a grid of _GRID_REACH times its farthest
#: contact edge plus _GRID_MARGIN points (rounded up to 4); a contact that outgrows it is solved again.
_GRID_REACH, _GRID_MARGIN = 1.15, 6
#: Each trace's coupled stages run on the smallest grid of this ladder (half point counts, 25 %
#: apart) that holds its start contact as _GRID_REACH asks, with the other traces of that grid: the
#: per-trace work is proportional to the grid's length, and a trace's grid does not depend on the
#: other traces of the call (only the start's window grid caps it).
_HALF_LADDER = tuple(sorted({-(-int(np.ceil(16 * 1.25**k)) // 4) * 4 for k in range(24)}))
#: The free-rolling stage (and that towards a demanded F_x) stops at this many times the tolerances:
#: it serves R_e (within 1e-9 of itself there) and the start of the slipping stage, which converges
#: everything to the tolerances.
_FREE_LOOSE = 30.0


def start_halves(a_win, R, h):
    """Half point counts (B,) of each trace's start grid: its own window ``a_win`` [m] (B, 1) on the
    load grid of step ``h`` [rad] (ring radius R [m]), rounded up to :data:`_HALF_LADDER`, so that
    a trace's start does not depend on the other traces of the call."""
    need = np.ceil(np.asarray(a_win / R, dtype=float)[:, 0] / h).astype(int) + 3
    ladder = np.array(_HALF_LADDER)
    half = ladder[np.minimum(np.searchsorted(ladder, need), ladder.size - 1)]
    return np.maximum(half, -(-need // 4) * 4)


def solve_conforming(p, c, h, l_cur, R0, nm, a_start, start_half):
    """Conforming contact and tread shear of one block.

    Parameters
    ----------
    p, c : dict
        Tyre parameters and operating-point columns (B, 1), as for
        :func:`physics.coupled.solve_kinematic`.
    h : float
        Step of the uniform load grid [rad].
    l_cur, R0 : ndarray (B, 1)
        Tread depth and unloaded outer radius [m].
    nm : int
        Number of modes N.
    a_start : ndarray (B, 1)
        Half-length of the parabolic start of the contact's Newton iteration [m].
    start_half : ndarray (B,) of int
        Each trace's start grid, ``start_half`` points either side of phi = 0 (:func:`start_halves`);
        it must extend past the contact.

    Returns
    -------
    dict
        ``C`` modal amplitudes [m] (B, N+1), ``q_z`` line pressure and ``tau`` stress [N/m] and
        ``slide`` weights (B, G), ``rho`` hub drop, ``x_le``, ``x_te`` contact edges [m],
        ``rolling_radius`` R_e and ``omega`` [rad/s], ``mu_s_used``, ``slip_ratio`` (the input's,
        or the one solved for ``c["Fx_target_N"]``) (B, 1), ``overflow`` (B,)
        where the contact reached the grid's ends, ``iterations`` and ``key``, the grid of the
        arrays (the start's grid cut to the widest contact, see _GRID_REACH; the arrays of traces
        on narrower grids are zero beyond them, see _HALF_LADDER).
    """
    R = p["R"]
    B, N1 = c["load_N"].shape[0], nm + 1
    D_of = dynamic_stiffness_of_speed(p, c["pressure_Pa"], np.arange(N1))
    V, R0v = _vec(c["speed_mps"], B), _vec(R0, B)
    k_t = _vec(radial_stiffness(p, l_cur), B)
    D0 = D_of((V / R0v)[:, None])
    # The vertical start, each trace on its own window's grid.
    starts, ok, reach = [], np.zeros(B, bool), np.zeros(B)
    for sh in np.unique(start_half):
        srows, sh = np.flatnonzero(start_half == sh), int(sh)
        skey = (-sh * h, h, 2 * sh + 1)
        sgrid = contact_grid(skey, R, nm)
        st = solve_vertical(sgrid, D0[srows], c["load_N"][srows], R0v[srows, None], k_t[srows, None], a_start[srows])
        starts.append((srows, sh, sgrid, st))
        ok[srows] = ~st[-1]
        reach[srows] = np.maximum(st[-3], -st[-2])  # the start's farthest contact edge [m]
    dx = starts[0][2].dx
    halves = _grid_half(reach, dx, start_half)  # each trace's grid, from its own start contact
    solved, todo = [], ok.copy()  # (rows, half, result); a trace solved again replaces its entry
    while todo.any():
        over = np.zeros(B, bool)
        for srows, sh, sgrid, start in starts:
            for half in np.unique(halves[srows][todo[srows]]):
                local = np.flatnonzero(todo[srows] & (halves[srows] == half))
                grp, half = srows[local], int(half)
                sub = _coupled_on_cut(p, c, h, nm, l_cur, R0v, D_of, D0, grp, local, start, sh, sgrid, half)
                solved.append((grp, half, sub))
                over[grp] = sub["overflow"]
        # A contact that outgrew a grid cut short of the start's (pushed forward by a high slip ratio,
        # say) would outgrow the same cut on block.py's wider window: it is solved on a wider cut first.
        todo = over & (halves < start_half)
        halves[todo] = _wider(halves[todo], start_half[todo])
    out_half = halves[ok].max() if ok.any() else int(start_half.max())
    G = 2 * out_half + 1
    out = {"C": np.full((B, N1), np.nan + 0j), "q_z": np.zeros((B, G)), "tau": np.zeros((B, G)),
           "slide": np.zeros((B, G)), "overflow": ~ok, "iterations": (0, 0),
           "key": (-out_half * h, h, G)}
    for k in ("rho", "x_le", "x_te", "rolling_radius", "omega", "mu_s_used", "slip_ratio"):
        out[k] = np.full((B, 1), np.nan)
    # In order: a trace solved again on a wider cut overwrites all its narrower cut held. A contact that
    # reached the start grid's ends is solved again on a wider window (block.py).
    for grp, half, sub in solved:
        off = out_half - half
        for k, v in sub.items():
            if k == "iterations":
                out[k] = tuple(max(a, b) for a, b in zip(out[k], v))
            elif k in ("q_z", "tau", "slide"):
                out[k][grp, off:off + 2 * half + 1] = v
            elif k != "key":
                out[k][grp] = v
    return out


def _coupled_on_cut(p, c, h, nm, l_cur, R0v, D_of, D0, grp, local, start, sh, sgrid, half):
    """:func:`_coupled` for rows ``grp`` (``local`` within their start group of half ``sh``, grid
    ``sgrid``, result ``start``) on the start grid cut to ``half`` points either side."""
    cut = sh - half
    sub_key = (-half * h, h, 2 * half + 1)
    sub_grid = contact_grid(sub_key, sgrid.R, nm) if cut else sgrid
    if cut:
        A, A_K = preconditioner(sub_grid, D0[grp])
        factors = newton_factors(grp.size, A.shape[1])
    else:
        A, A_K, *factors = (v[local] for v in start[2:7])
    sub_start = [start[0][local, cut:cut + sub_key[2]], start[1][local], A, A_K, *factors,
                 start[-3][local], start[-2][local]]
    return _coupled(_rows(p, grp), {k: v[grp] for k, v in c.items()}, sub_grid,
                    l_cur[grp] if np.ndim(l_cur) else l_cur, R0v[grp], D_of.take(grp), D0[grp], sub_start)


def _wider(half, cap):
    """Half point counts two rungs of _HALF_LADDER (1.56 times) above ``half``, at most ``cap``."""
    ladder = np.array(_HALF_LADDER)
    wider = ladder[np.minimum(np.searchsorted(ladder, half, side="right") + 1, ladder.size - 1)]
    return np.minimum(np.maximum(wider, half + 4), cap)


def _grid_half(reach, dx, cap):
    """Half point counts (ints) of the ladder grids just past contacts reaching ``reach`` [m] (array),
    at most the start's ``cap``."""
    need = np.ceil(_GRID_REACH * reach / dx).astype(int) + _GRID_MARGIN
    ladder = np.array(_HALF_LADDER)
    half = ladder[np.minimum(np.searchsorted(ladder, need), ladder.size - 1)]
    return np.minimum(np.maximum(half, need), cap)


def _vec(v, B):
    return np.broadcast_to(np.asarray(v, dtype=float), (B, 1))[:, 0].copy()


def _rows(p, rows):
    return {k: (v[rows] if np.ndim(v) == 2 else v) for k, v in p.items()}


def _coupled(p, c, grid, l_cur, R0v, D_of, D0, start):
    """The free-rolling and slipping stages (or the slip-only brush) from the vertical start."""
    q, rho, A, A_K, LU, piv, sig, x_le, x_te = start
    Fz = c["load_N"]
    B, N1, R, key = Fz.shape[0], grid.N1, grid.R, grid.key
    kinematic = p["tread_shear"] == "kinematic"
    k_t, k_x = _vec(radial_stiffness(p, l_cur), B), _vec(shear_stiffness(p, l_cur), B)
    V, kappa = _vec(c["speed_mps"], B), _vec(c["slip_ratio"], B)
    a = np.maximum(0.5 * (x_le - x_te), grid.dx)
    mu_d = _vec(p["mu_d"], B)
    # The bristle moment's arm: z_t = h/2 + l, the tip kinematics' lever (kinematic); l (the paper).
    z_t = _vec(0.5 * p["h"] + l_cur, B)
    arm = z_t if kinematic else _vec(l_cur, B)
    prob = Rows(
        Fz=Fz[:, 0].copy(), R0=R0v, k_t=k_t, k_x=k_x, z_t=z_t, lam=(arm / R)[:, None], V=V, A=A, A_K=A_K,
        LU=LU, piv=piv, sig=sig, q=q, rho=rho, q_w=q.copy(), x_le=x_le, x_te=x_te, overflow=np.zeros(B, bool),
        tol=(SHEAR_TOL * Fz[:, 0] / (2 * a * k_x))[:, None], tol_q=CONTACT_TOL * Fz[:, 0] / (2 * a),
        mu=1.0 / R0v, mu_D=np.full(B, np.nan), D=D0.copy(), first_step=np.ones(B, bool),
        slide=np.zeros(q.shape), mu_s_used=_vec(p["mu_s"], B), mu_d=mu_d, kappa=kappa, stored=_STORED,
        rows=np.arange(B), shared=_SHARED, e_force=np.zeros(B), mu_free=np.ones(B),
        inner_max=INNER_MAX, retry_inner_max=INNER_MAX_RETRY,
    )
    prob.D_of = D_of
    prob.plain_fallback = False  # Anderson throughout: the contact's coupling can turn the plain map away
    prob.weights = None
    maps = _Maps(grid, transform(key, grid.n_modes), N1)
    e = np.zeros(q.shape)
    if not kinematic:  # the paper's brush (Eq. 23) on the conforming contact, Omega = V / R0
        e, n_it = solve_stage(maps.slip_only, prob, e, "slip-only brush", mu_d)  # converges the contact too
        it = (0, n_it)
        omega, R_e = V / R0v, R0v
    else:
        tol, tol_q = prob.tol, prob.tol_q
        prob.tol, prob.tol_q = tol * _FREE_LOOSE, tol_q * _FREE_LOOSE
        e, it_free = solve_stage(maps.free_rolling, prob, e, "free rolling", mu_d)
        prob.tol, prob.tol_q = tol, tol_q
        R_e = 1.0 / prob.mu
        it_force = 0
        if "Fx_target_N" in c:  # mu (so kappa) by Newton steps towards F_x = k_x dx sum e, R_e kept
            prob.e_force, prob.mu_free = c["Fx_target_N"][:, 0] / (k_x * grid.dx), prob.mu.copy()
            prob.tol, prob.tol_q = tol * _FREE_LOOSE, tol_q * _FREE_LOOSE  # the slipping stage polishes
            e, it_force = solve_stage(maps.force, prob, e, "demanded F_x", mu_d)
            prob.tol, prob.tol_q = tol, tol_q
            kappa = prob.mu * R_e - 1.0
        else:
            prob.mu = (1.0 + kappa) * prob.mu  # mu = (1 + kappa) / R_e, fixed while slipping
        omega = V * prob.mu  # Omega = V (1 + kappa) / R_e
        check_rolling(prob, 1.0 / R_e, omega, "demanded F_x" if "Fx_target_N" in c else "free rolling")
        prob.D = D_of(omega[:, None])
        prob.weights = None
        e, it_slip = solve_stage(maps.slipping, prob, e, "slipping", mu_d)  # at kappa = 0 too (the polish)
        it = (it_free, it_force + it_slip)
    q_z = final_pressure(grid, prob.q_w, Fz)
    tau = k_x[:, None] * e
    Fr, Fi = forces_from_transform(tau @ maps.T, prob.lam, key[1], N1)
    C = (grid.vertical_forces(q_z) + Fr + 1j * Fi) / (prob.D if kinematic else D0)
    col = {k: v[:, None] for k, v in (("rho", prob.rho), ("x_le", prob.x_le), ("x_te", prob.x_te),
                                       ("rolling_radius", R_e), ("omega", omega), ("mu_s_used", prob.mu_s_used),
                                       ("slip_ratio", kappa))}
    return {"C": C, "q_z": q_z, "tau": tau, "slide": prob.slide, "overflow": prob.overflow, "iterations": it,
            "key": key, **col}


class _Maps:
    """The fixed point's maps on a set of rows (free rolling, slipping, the paper's brush)."""

    def __init__(self, grid, T, N1):
        self.grid, self.T, self.N1 = grid, T, N1

    def _step(self, r, e, mode):
        """Ring under the current loads, then the compiled contact, edge, tip-path and bristle work."""
        from .kernels import conforming_step, modal_amplitudes

        g, N1 = self.grid, self.N1
        if r.weights is None:  # the shear's force weights k_x c_lo, k_x c_hi and 1 / D of these rows
            c_lo, c_hi = lo_hi_weights(r.lam, g.key[1], N1)
            inv = 1.0 / r.D
            r.weights = (r.k_x[:, None] * c_lo, r.k_x[:, None] * c_hi, inv.real.copy(), inv.imag.copy())
        w_lo, w_hi, ir, ii = r.weights
        B, G = e.shape
        cs = np.empty((B, 2 * N1))
        modal_amplitudes(r.q @ g.Vp, e @ self.T, w_lo, w_hi, ir, ii, cs)  # C = F / D: [Re C, -Im C]
        Cr, Ci = cs[:, :N1], -cs[:, N1:]
        out = cs @ g.synthesis
        Kp, W = out[:, :G], out[:, G:]
        out = np.empty((B, G))
        step = np.empty(B)
        res_q = np.empty(B)
        conforming_step(mode, W, Kp, np.ascontiguousarray(Cr), np.ascontiguousarray(Ci), r.q, r.rho,
                        r.q_w, r.Fz, r.R0, r.k_t, r.k_x, r.z_t, r.mu, r.first_step, r.mu_s_used, r.mu_d, r.kappa,
                        r.e_force, r.mu_free, r.rows, r.A, r.A_K, r.LU, r.piv, r.sig, g.x, g.sec, g.dx, g.R, g.left,
                        g.t, g.inv_S, g.i4, g.w4, INNER_GAIN, r.tol_q, r.inner_max, out, r.slide, r.x_le, r.x_te,
                        r.overflow, res_q, step)
        ok = res_q <= r.tol_q
        if mode in (FREE_ROLLING, FORCE):
            ok &= np.abs(step) < MU_TOL * r.mu
        return out, ok

    def _refresh(self, r):
        """D(Omega = V mu) again for the traces whose mu has moved by D_REFRESH of itself (mu is an
        unknown); per trace, so that a trace's D does not depend on the other traces of the call.
        An iterate past the ring's critical speed (a diverging mu on a nearly bald tread, whose
        contact has not converged) keeps its D: such a trace fails to converge, a RuntimeError."""
        moved = np.flatnonzero(~(np.abs(r.mu - r.mu_D) <= D_REFRESH * r.mu))
        if moved.size:
            omega, D_of = (r.V[moved] * r.mu[moved])[:, None], r.D_of.take(moved)
            ok = D_of.admits(omega)
            if not ok.all():
                moved, omega, D_of = moved[ok], omega[ok], D_of.take(np.flatnonzero(ok))
        if moved.size:
            r.D = r.D.copy()  # rows of another Rows may share it
            r.D[moved] = D_of(omega)
            r.mu_D = r.mu_D.copy()
            r.mu_D[moved] = r.mu[moved]
            r.weights = None

    def free_rolling(self, r, e):
        """One step at kappa = 0: ring, contact, bristles, one Newton step of mu towards zero torque."""
        self._refresh(r)
        return self._step(r, e, FREE_ROLLING)

    def force(self, r, e):
        """One step towards a demanded F_x: ring, contact, bristles, one Newton step of mu towards
        k_x dx sum e = F_x (R_e fixed, so kappa = mu R_e - 1 moves with mu)."""
        self._refresh(r)
        return self._step(r, e, FORCE)

    def slipping(self, r, e):
        """One step at the trace's slip ratio, mu = (1 + kappa) / R_e fixed."""
        return self._step(r, e, SLIPPING)

    def slip_only(self, r, e):
        """One step of the paper's brush on the current contact (Eq. 23): adhesion k_x kappa xi from
        the leading edge; from the first point where it exceeds mu_s q_z, sliding at mu_d q_z to the
        trailing edge."""
        return self._step(r, e, SLIP_ONLY)
