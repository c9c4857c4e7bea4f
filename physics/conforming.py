"""The conforming contact: a tread layer on the ring, pressed onto a flat road (docs/physics.md, Sec. 5.4).

The tread is a Winkler layer of radial stiffness k_t = E_tread b_t / l per unit length
(:func:`physics.tread.radial_stiffness`) between the belt and the road. At fixed-frame angle phi
(road point x = -R phi) the deformed tread surface lies R0 + W(phi) - q / k_t from the axle, W the
ring's radial displacement under all contact loads; the axle sits R0 - rho above the road. The
gap is

    g(phi) = (R0 - rho) - (R0 + W(phi) - q(phi) / k_t) cos(phi),

and the contact asks q >= 0, g >= 0, q g = 0, with sum q dx = F_z fixing rho. Writing
delta = R0 + W - (R0 - rho) / cos(phi) (the overlap of the unloaded tread with the road), this is
q = k_t max(0, delta) exactly: g = cos(phi) (max(0, delta) - delta). The map is solved on the
block's load grid by Newton steps (:func:`physics.kernels.conforming_step`): a Winkler step
q = k_t max(0, delta) with W from the current loads, corrected in a coarse space of hat
functions about 10 mm apart for the part of the pressure that the ring, softer than the tread at
long wavelengths, carries itself (the ring's W under each hat, :func:`preconditioner`, is
interpolated between the nodes): exact Newton up to the ring's response to the pressure's
short-wavelength rest, which it barely feels; one step gains a factor of 20-30. No Unitire law
and no contact-length closure.

This module holds the block's shared arrays, the preconditioner and the vertical start; the
per-trace arithmetic is compiled (:mod:`physics.kernels`). SI units, (B, 1) columns and (B, G)
grids, no Python loop over traces.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from .bases import contact_synthesis, vertical_projection
from .ring import static_stiffness

__all__ = ["CONTACT_TOL", "ContactGrid", "contact_grid", "preconditioner", "window_half_length", "initial_pressure",
           "solve_vertical", "final_pressure", "newton_factors", "INNER_GAIN", "INNER_MAX",
           "INNER_MAX_RETRY"]

#: Convergence of the contact: largest Winkler residual |k_t max(0, delta) - q| over F_z / (2a) [-].
CONTACT_TOL = 1e-7
_COARSE_SPACING_M = 0.010  # hat functions of the Newton correction
_WINDOW_CHORD = 0.58  # load grid half-width over the half-chord of window_half_length
_VERTICAL_MAX_ITER = 40
#: The vertical start's residual over F_z / (2a): a rough start (the coupled stages converge it, in
#: as many steps from here as from 1e-3).
VERTICAL_TOL = 1.0
#: Coarse Newton steps between two ring solutions: at most INNER_MAX (INNER_MAX_VERTICAL in the
#: vertical start), until the residual is INNER_GAIN of the exact one (the ring's response to the
#: rest of the change is left to the next solution). In the coupled stages the ring solution that
#: the shear needs anyway comes at once, and one exact Newton step per solution is cheapest.
INNER_MAX = 0
INNER_MAX_VERTICAL = 2
INNER_GAIN = 0.03
#: ... except for a trace that cycled and is solved again (:func:`physics.fixedpoint.solve_stage`):
#: on a tread worn below about 1 mm the stiff layer makes the single step overshoot (docs/physics.md,
#: Sec. 6.4), and up to INNER_MAX_RETRY steps per ring solution converge most such traces.
INNER_MAX_RETRY = 4


class ContactGrid:
    """Shared arrays of a block's contact grid ``key`` (leading edge first, phi = 0 in the middle)."""

    def __init__(self, key, R, n_modes):
        start, h, count = key
        self.key, self.n_modes, self.N1 = key, n_modes, n_modes + 1
        self.phi = start + h * np.arange(count)
        self.R = R
        self.x = -R * self.phi
        self.sec = 1.0 / np.cos(self.phi)
        self.dx = R * h
        self.Vp = vertical_projection(key, n_modes)  # q -> [Re F, Im F] (Eq. 50 with Eq. 57)
        self.synthesis = contact_synthesis(key, n_modes)  # [Re C, -Im C] -> [R^2 K, W]
        self.nodes, self.Phi, self.Psi = _coarse_basis(count, max(2, int(round(_COARSE_SPACING_M / self.dx))))
        m = self.nodes.size
        self.hat_forces = self.Phi.T @ self.Vp  # modal forces of each hat load (m, 2(N+1))
        # The same hats for the compiled kernels: point j between nodes left[j], left[j] + 1 at t[j].
        j = np.arange(count)
        self.left = np.minimum(np.searchsorted(self.nodes, j, side="right") - 1, m - 1).astype(np.int64)
        span = np.diff(self.nodes)
        self.t = np.where(self.left < m - 1, (j - self.nodes[self.left]) / span[np.minimum(self.left, m - 2)], 0.0)
        self.inv_S = 1.0 / self.Phi.sum(axis=0)
        # Cubic (Catmull-Rom) interpolation of node values: point j from nodes i4[j] .. i4[j] + 3.
        # Ghost nodes beyond the ends are linear extrapolations, folded into the weights.
        tt = self.t
        cr = 0.5 * np.stack([-tt + 2 * tt**2 - tt**3, 2 - 5 * tt**2 + 3 * tt**3, tt + 4 * tt**2 - 3 * tt**3,
                             -tt**2 + tt**3], axis=1)
        base = np.clip(self.left - 1, 0, m - 4)
        w4 = np.zeros((count, 4))
        for c in range(4):
            node = self.left - 1 + c  # the stencil node of weight cr[:, c]
            ghost_lo, ghost_hi = node < 0, node > m - 1
            real = np.clip(node, 0, m - 1)
            # ghost -1 = 2 * node0 - node1; ghost m = 2 * node_{m-1} - node_{m-2}
            ghost = ghost_lo | ghost_hi
            near = np.where(ghost_lo, 0, np.where(ghost_hi, m - 1, real))
            far = np.where(ghost_lo, 1, np.where(ghost_hi, m - 2, real))
            for target, weight in ((near, np.where(ghost, 2.0, 1.0)), (far, np.where(ghost, -1.0, 0.0))):
                np.add.at(w4, (np.arange(count), target - base), weight * cr[:, c])
        self.i4, self.w4 = base.astype(np.int64), w4
        # [K, W] at node I under hat J, linear in 1/D: (2(N+1), 2 m m) = [Re 1/D, Im 1/D] -> values.
        # With F = Fr + i Fi the hat's forces and S the synthesis rows of [Re C, -Im C]:
        # value = Re(F / D) S_re - Im(F / D) S_im = Re(1/D) (Fr S_re - Fi S_im) - Im(1/D) (Fi S_re + Fr S_im).
        N1 = self.N1
        Fr, Fi = self.hat_forces[:, :N1].T, self.hat_forces[:, N1:].T  # (N+1, hat)
        S = self.synthesis[:, np.concatenate([self.nodes, count + self.nodes])].reshape(2, N1, 2, m)
        S_re, S_im = S[0], S[1]  # (N+1, which, node)
        T1 = Fr[:, None, None, :] * S_re[:, :, :, None] - Fi[:, None, None, :] * S_im[:, :, :, None]
        T2 = -(Fi[:, None, None, :] * S_re[:, :, :, None] + Fr[:, None, None, :] * S_im[:, :, :, None])
        self.hat_tensor = np.concatenate([T1, T2], axis=0).reshape(2 * N1, 2 * m * m)

    def vertical_forces(self, q):
        """Modal forces [N/m] (B, N+1) complex of the line pressure q (B, G)."""
        F = q @ self.Vp
        return F[:, :self.N1] + 1j * F[:, self.N1:]

    def synthesise(self, C):
        """R^2 K (the tip-path antiderivative of Sec. 6.2) and W on the grid from modal amplitudes C."""
        out = np.concatenate([C.real, -C.imag], axis=1) @ self.synthesis
        G = self.x.size
        return out[:, :G], out[:, G:]


def contact_grid(key, R, n_modes):
    """:class:`ContactGrid` of ``key``, shared by the blocks of one ring radius R [m] (read only)."""
    if np.ndim(R) == 0:
        return _cached_grid(key, float(R), n_modes)
    return ContactGrid(key, R, n_modes)


@lru_cache(maxsize=64)
def _cached_grid(key, R, n_modes):
    return ContactGrid(key, R, n_modes)


@lru_cache(maxsize=32)
def _coarse_basis(G, s):
    """Nodes (m,), hats Phi (G, m) every s points (symmetric about the middle point), Psi = Phi / column sums."""
    mid = (G - 1) // 2
    nodes = np.unique(np.clip(np.concatenate([mid - s * np.arange(mid // s + 1)[::-1],
                                              mid + s * np.arange(1, mid // s + 1)]),
                              0, G - 1))
    nodes = np.unique(np.concatenate([[0], nodes, [G - 1]]))
    Phi = np.zeros((G, nodes.size))
    j = np.arange(G)
    for I, jI in enumerate(nodes):
        w = np.zeros(G)
        if I > 0:
            lo = nodes[I - 1]
            w[lo:jI + 1] = (j[lo:jI + 1] - lo) / (jI - lo)
        if I < nodes.size - 1:
            hi = nodes[I + 1]
            w[jI:hi + 1] = (hi - j[jI:hi + 1]) / (hi - jI)
        w[jI] = 1.0
        Phi[:, I] = w
    Psi = Phi / Phi.sum(axis=0)
    for a in (nodes, Phi, Psi):
        a.setflags(write=False)
    return nodes, Phi, Psi


def preconditioner(grid, D):
    """(A, A_K) (B, m, m) each: the ring's W and R^2 K at the coarse nodes under each hat load, for
    the dynamic stiffness D (B, N+1); row: node, column: hat. One product with 1 / D: the hat
    forces and the node synthesis are shared by the block (:attr:`ContactGrid.hat_tensor`)."""
    m = grid.nodes.size
    inv = 1.0 / D
    out = np.concatenate([inv.real, inv.imag], axis=1) @ grid.hat_tensor
    out = out.reshape(D.shape[0], 2, m, m)
    return np.ascontiguousarray(out[:, 1]), np.ascontiguousarray(out[:, 0])


def window_half_length(p, Fz, pressure, R0, n_modes):
    """Load-grid half-width [m] (B, 1) expected to hold the contact: a starting window only.

    From the undamped ring's centre deflection under the load concentrated at the centre, rho_1
    (above the distributed load's), the half-chord sqrt(2 R0 rho_1) of the unloaded tread at that
    depth, times _WINDOW_CHORD (the conforming contact of the default tyre spans 0.4-0.55 of it
    over the dataset's loads). A contact that reaches the window's ends is solved again in a wider
    one (:mod:`physics.simulate`), so this sets the cost, not the answer.
    """
    n = np.arange(1, n_modes + 1)
    K = static_stiffness(p, pressure, n)
    rho_1 = Fz * np.sum(n**2 / K, axis=-1, keepdims=True) / (np.pi * p["R"])  # F_n = i n F_z / (pi R)
    return _WINDOW_CHORD * np.sqrt(2.0 * R0 * rho_1)


def newton_factors(B, m):
    """Storage of the contact Newton matrix's LU factors per trace: (LU, pivots, signature)."""
    return np.zeros((B, m + 1, m + 1)), np.zeros((B, m + 1), np.int64), np.full((B, 3), -2, np.int64)


def initial_pressure(grid, Fz, a):
    """A parabolic line pressure of resultant F_z over |x| < a [N/m] (B, G): the Newton start."""
    u = grid.x / a
    return np.where(np.abs(u) < 1.0, 0.75 * Fz / a * (1.0 - u**2), 0.0)


def solve_vertical(grid, D, Fz, R0, k_t, a0):
    """The contact under the vertical load alone, roughly: the start of the coupled solve.

    Fz, R0, k_t, a0 are (B, 1) columns. Newton steps from a parabola until the contact's exact
    residual is below VERTICAL_TOL F_z / (2a): the coupled stages go on converging it. Returns
    ``(q, rho, A, A_K, LU, piv, sig, x_le, x_te, overflow)``: the Newton iterate [N/m] and hub drop
    (B,) [m], the preconditioner (:func:`preconditioner`) with the Newton matrix's factors
    (:func:`newton_factors`), the contact edges (B,) [m] and the traces whose contact reached the
    grid's ends (not solved: they need a wider grid).
    """
    from .kernels import VERTICAL, conforming_step

    A, A_K = preconditioner(grid, D)
    B, G = a0.shape[0], grid.x.size
    LU, piv, sig = newton_factors(B, A.shape[1])
    q = initial_pressure(grid, Fz, a0)
    mid = (G - 1) // 2
    tol = VERTICAL_TOL * Fz[:, 0] / (2 * a0[:, 0])
    rho, x_le, x_te, overflow = np.empty(B), np.empty(B), np.empty(B), np.zeros(B, bool)
    cols = [np.ascontiguousarray(v[:, 0]) for v in (Fz, R0, k_t)]
    act = np.arange(B)  # the traces still iterating: a finished one takes no further step
    for it in range(_VERTICAL_MAX_ITER):
        n = act.size
        C = grid.vertical_forces(q[act]) / D[act]
        _, W = grid.synthesise(C)
        if it == 0:
            rho[:] = q[:, mid] / k_t[:, 0] - W[:, mid]
        qa, rho_a, one = q[act], rho[act], np.ones(n)
        q_w, g, slide = np.empty((n, G)), np.empty((n, G)), np.empty((n, G))
        le, te, res, step, over = np.empty(n), np.empty(n), np.empty(n), np.empty(n), np.zeros(n, bool)
        conforming_step(VERTICAL, W, W, np.ascontiguousarray(C.real), np.ascontiguousarray(C.imag), qa, rho_a, q_w,
                        *(v[act] for v in cols), one, one, one.copy(), np.zeros(n, bool), one, one, one, one, one, act,
                        A, A_K, LU, piv, sig, grid.x, grid.sec, grid.dx, grid.R, grid.left, grid.t, grid.inv_S,
                        grid.i4, grid.w4, INNER_GAIN, tol[act], INNER_MAX_VERTICAL, g, slide, le, te, over, res, step)
        q[act], rho[act], x_le[act], x_te[act], overflow[act] = qa, rho_a, le, te, over
        act = act[~((res <= tol[act]) | over)]
        if act.size == 0:
            return q, rho, A, A_K, LU, piv, sig, x_le, x_te, overflow
    raise RuntimeError("conforming contact: the Newton iteration did not converge")


def final_pressure(grid, q_w, Fz):
    """The converged Winkler pressure scaled to sum q dx = F_z exactly (a change below CONTACT_TOL)."""
    return q_w * (Fz / (grid.dx * np.sum(q_w, axis=1, keepdims=True)))
