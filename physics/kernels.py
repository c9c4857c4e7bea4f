"""Compiled per-trace kernels of the conforming contact's fixed point (numba; docs/physics.md, Sec. 6.4).

One call of :func:`conforming_step` does, for every trace of a block, the work between two ring
solutions: the contact's Newton steps (:mod:`physics.conforming`), its edges, the bristles' tip path,
the stick/slip pass and, at free rolling (or towards a demanded F_x), the Newton step of mu. The ring
(modal products shared by the block) stays in BLAS. The arithmetic is that of the numpy reference
code it replaces (:func:`physics.conforming.newton_step`, :class:`physics.shear.BristleField`),
point by point; tests compare them.

Hat functions: fine point j lies between coarse nodes left[j] and left[j] + 1 with weights
(1 - t[j], t[j]); hat I sums to S[I] over the grid (Psi_I = Phi_I / S_I). A smooth field known at
the nodes (the ring's W and K under the hat loads) is interpolated to point j by the cubic
(Catmull-Rom) weights w4[j] on nodes i4[j] .. i4[j] + 3 (:class:`physics.conforming.ContactGrid`).
"""

from __future__ import annotations

import numpy as np
from numba import njit, vectorize

__all__ = ["conforming_step", "modal_amplitudes", "stick_slip", "force_step", "FREE_ROLLING", "SLIPPING", "SLIP_ONLY",
           "VERTICAL", "FORCE"]

FREE_ROLLING, SLIPPING, SLIP_ONLY, VERTICAL, FORCE = 0, 1, 2, 3, 4
#: A step towards a demanded F_x moves kappa by at most FORCE_KAPPA_STEP or half of itself (a step from a
#: half-converged shear field must not throw it far), to |kappa| <= FORCE_KAPPA_MAX (roots: within ~0.5).
FORCE_KAPPA_STEP, FORCE_KAPPA_MAX = 0.03, 0.9


@vectorize(["float64(float64, float64, float64, float64)"], cache=True)
def force_step(residual, slope, mu, mu_free):
    """The step of mu towards a demanded F_x (mu -= step; both contacts), in the trust region above:
    Newton's, residual / slope; where all bristles slide (slope 0, F_x = mu_d F_z beyond every demand
    below it) kappa = mu / mu_free - 1 is halved."""
    st = residual / slope if slope > 0.0 else (0.5 * (mu - mu_free) if residual != 0.0 else 0.0)
    reach = mu_free * max(0.5 * abs(mu / mu_free - 1.0), FORCE_KAPPA_STEP)
    st = min(max(st, -reach), reach)
    return mu - min(max(mu - st, mu_free * (1.0 - FORCE_KAPPA_MAX)), mu_free * (1.0 + FORCE_KAPPA_MAX))


@njit(cache=True, nogil=True)
def _lu(M, piv, n):
    """LU factorisation of M in place with partial pivoting (row swaps in piv)."""
    for k in range(n):
        p, big = k, abs(M[k, k])
        for i in range(k + 1, n):
            if abs(M[i, k]) > big:
                big, p = abs(M[i, k]), i
        piv[k] = p
        if p != k:
            for j in range(n):
                M[k, j], M[p, j] = M[p, j], M[k, j]
        inv = 1.0 / M[k, k]
        for i in range(k + 1, n):
            f = M[i, k] * inv
            M[i, k] = f
            if f != 0.0:
                for j in range(k + 1, n):
                    M[i, j] -= f * M[k, j]


@njit(cache=True, nogil=True)
def _lu_solve(LU, piv, b, n):
    """Solve with the factors of :func:`_lu`, b overwritten by the solution."""
    for k in range(n):  # the row swaps first (the factors' rows are in their final order)
        p = piv[k]
        if p != k:
            b[k], b[p] = b[p], b[k]
    for k in range(n):
        for i in range(k + 1, n):
            b[i] -= LU[i, k] * b[k]
    for k in range(n - 1, -1, -1):
        s = b[k]
        for j in range(k + 1, n):
            s -= LU[k, j] * b[j]
        b[k] = s / LU[k, k]


@njit(cache=True, nogil=True)
def modal_amplitudes(Fv, pr, w_lo, w_hi, ir, ii, cs):
    """C = (F_vert + F_shear) / D into cs = [Re C, -Im C] (B, 2(N+1)), the synthesis's input.

    Fv: [Re, Im] modal forces of the pressure (B, 2(N+1)); pr: the plain transform of the bristle
    deflection [Re T, Im T], m = -1..N+1 (B, 2(N+3)); F_shear,n = w_lo T_{n-1} + w_hi T_{n+1}
    (:func:`physics.bases.forces_from_transform`, k_x folded in); ir + i ii = 1 / D.
    """
    (B, N1), M = w_lo.shape, w_lo.shape[1] + 2
    for b in range(B):
        for n in range(N1):
            Fr = Fv[b, n] + w_lo[b, n] * pr[b, n] + w_hi[b, n] * pr[b, n + 2]
            Fi = Fv[b, N1 + n] + w_lo[b, n] * pr[b, M + n] + w_hi[b, n] * pr[b, M + n + 2]
            cs[b, n] = Fr * ir[b, n] - Fi * ii[b, n]
            cs[b, N1 + n] = -(Fr * ii[b, n] + Fi * ir[b, n])


@njit(cache=True, nogil=True)
def _interp(vec, i4, w4, j):
    """Cubic interpolation of coarse node values at fine point j."""
    k = i4[j]
    return w4[j, 0] * vec[k] + w4[j, 1] * vec[k + 1] + w4[j, 2] * vec[k + 2] + w4[j, 3] * vec[k + 3]


@njit(cache=True, nogil=True)
def _newton(W, q, rho, Fz, R0, kt, A, sec, dx, left, t, inv_S, i4, w4, q_out, qw, LU, piv, sig, rhs, Az, T, v):
    """One contact Newton step (see physics.conforming.newton_step); returns (residual, rho_new).

    The coarse correction z solves (I - Psi^T K Interp A) z - Psi^T K sec d_rho = Psi^T r with the
    force balance dx sum(q_new) = F_z; q_new = q_winkler + K (Interp A z + sec d_rho). The
    matrix depends on the contact points only: its factors LU, piv are kept with the points'
    signature sig = (first, last, count) and reused while they stay.
    """
    G = W.shape[0]
    m = A.shape[0]
    for i in range(m + 1):
        rhs[i] = 0.0
    f = Fz
    res = 0.0
    j0 = j1 = -1
    count = 0
    for j in range(G):
        d = R0 + W[j] - (R0 - rho) * sec[j]
        qwj = kt * d if d > 0.0 else 0.0
        qw[j] = qwj
        if d > 0.0:
            if j0 < 0:
                j0 = j
            j1 = j
            count += 1
        r = qwj - q[j]
        if abs(r) > res:
            res = abs(r)
        f -= dx * qwj
        I = left[j]
        rhs[I] += (1.0 - t[j]) * r * inv_S[I]
        if t[j] > 0.0:
            rhs[I + 1] += t[j] * r * inv_S[I + 1]
    rhs[m] = f
    if count == 0:  # lifted off (a far iterate): lower the axle until the deepest point touches
        deepest = 0
        for j in range(G):
            if R0 + W[j] - (R0 - rho) * sec[j] > R0 + W[deepest] - (R0 - rho) * sec[deepest]:
                deepest = j
        d = R0 + W[deepest] - (R0 - rho) * sec[deepest]
        for j in range(G):
            q_out[j] = 0.0
        return res, rho + (Fz / (kt * dx * G) - d) / sec[deepest]
    if not (sig[0] == j0 and sig[1] == j1 and sig[2] == count and count == j1 - j0 + 1):
        for i in range(m + 1):
            for k in range(m + 1):
                LU[i, k] = 0.0
        for i in range(m):
            v[i] = 0.0
            for k in range(m):
                T[i, k] = 0.0
        skc = 0.0
        for j in range(G):
            if qw[j] > 0.0:
                I = left[j]
                tj = t[j]
                a = 1.0 - tj
                kc = kt * sec[j]
                skc += kc
                k0 = i4[j]
                LU[I, m] -= kc * a * inv_S[I]
                if tj > 0.0:
                    LU[I + 1, m] -= kc * tj * inv_S[I + 1]
                for c in range(4):
                    kw = kt * w4[j, c]
                    v[k0 + c] += kw
                    T[I, k0 + c] += a * inv_S[I] * kw
                    if tj > 0.0:
                        T[I + 1, k0 + c] += tj * inv_S[I + 1] * kw
        for I in range(m):  # M = I - (Psi^T K Interp) A; Psi^T K Interp has bandwidth 3 (at the ends)
            row = LU[I]  # rows of A in the inner loop: the same sums, in the same order, contiguous
            for n in range(max(I - 3, 0), min(I + 4, m)):
                An = A[n]
                for J in range(m):
                    row[J] -= T[I, n] * An[J]
            row[I] += 1.0
        row = LU[m]
        for I in range(m):
            AI = A[I]
            for J in range(m):
                row[J] += v[I] * AI[J]
        for J in range(m):
            row[J] *= dx
        LU[m, m] = dx * skc
        # Scaled to O(1) entries: the unknown k_t d_rho [N/m], the force row per dx and contact point.
        for i in range(m + 1):
            LU[i, m] /= kt
        for k in range(m + 1):
            LU[m, k] /= dx * count
        _lu(LU, piv, m + 1)
        sig[0], sig[1], sig[2] = j0, j1, count
    rhs[m] /= dx * count
    _lu_solve(LU, piv, rhs, m + 1)
    d_rho = rhs[m] / kt
    for I in range(m):
        s = 0.0
        for J in range(m):
            s += A[I, J] * rhs[J]
        Az[I] = s
    for j in range(G):  # projected on q >= 0: a far iterate must not pull the belt down
        q_out[j] = (qw[j] + kt * (_interp(Az, i4, w4, j) + sec[j] * d_rho)) if qw[j] > 0.0 else 0.0
    return res, rho + d_rho


@njit(cache=True, nogil=True)
def stick_slip(E, P, bs, bd, j0, j1, g, dedmu, slide):
    """Bristle deflection g from the adhesion deflection E on points j0..j1 (physics.shear.BristleField).

    dedmu: d g / d mu with the stick and slip pattern fixed (P = d E / d mu); slide: sliding weight.
    """
    sliding = False
    sigma = 0.0
    c = 0.0
    cP = 0.0
    for j in range(j0, j1 + 1):
        if sliding and sigma * (E[j] - E[j - 1]) <= bd[j] - bd[j - 1]:
            sliding = False  # sticks again, from the sliding deflection at j - 1
            c = sigma * bd[j - 1] - E[j - 1]
            cP = -P[j - 1]
        if sliding:
            g[j] = sigma * bd[j]
            dedmu[j] = 0.0
            slide[j] = 1.0
            continue
        ea = E[j] + c
        if abs(ea) <= bs[j]:
            g[j] = ea
            dedmu[j] = P[j] + cP
            slide[j] = 0.0
            continue
        sliding = True
        sigma = 1.0 if ea > 0 else -1.0
        theta = 0.0
        if j > j0:
            g_prev = abs(E[j - 1] + c) - bs[j - 1]
            g_now = abs(ea) - bs[j]
            if g_prev <= 0.0 and g_now > g_prev:
                theta = -g_prev / (g_now - g_prev)
        g[j] = sigma * (theta * bs[j] + (1.0 - theta) * bd[j])
        dedmu[j] = 0.0
        slide[j] = 1.0 - theta


@njit(cache=True, nogil=True)
def _coarse_change(q_new, q, left, t, inv_S, z):
    """z = Psi^T (q_new - q): the coarse pressure change (m,)."""
    z[:] = 0.0
    for j in range(q.shape[0]):
        dq = q_new[j] - q[j]
        I = left[j]
        z[I] += (1.0 - t[j]) * dq * inv_S[I]
        if t[j] > 0.0:
            z[I + 1] += t[j] * dq * inv_S[I + 1]


@njit(cache=True, nogil=True)
def _matvec(A, z, out):  # out = A z
    for I in range(A.shape[0]):
        s = 0.0
        for J in range(A.shape[1]):
            s += A[I, J] * z[J]
        out[I] = s


@njit(cache=True, nogil=True)
def conforming_step(mode, W, Kp, Cr, Ci, q, rho, q_w, Fz, R0, kt, kx, z_t, mu, first, mu_s, mu_d, kappa, e_force,
                    mu_free, rows, A, A_K, LU, piv, sig, x, sec, dx, R, left, t, inv_S, i4, w4, gain, tol_q, max_inner,
                    g, slide, x_le, x_te, overflow, res_q, step):
    """Everything between two ring solutions, for every trace (rows b) of a block.

    In: ``W``, ``Kp`` the ring's W and R^2 K at the grid (B, G) for the current pressure ``q`` and
    stress; ``Cr``, ``Ci`` its modal amplitudes (B, N+1). Updated in place: ``q``, ``rho``,
    ``mu``, ``first``. Mode FORCE drives mu from free rolling's ``mu_free`` towards a sum ``e_force``
    of the bristle deflections (F_x / (k_x dx); :func:`force_step`). Out: ``q_w`` (the Winkler
    pressure at the current iterate), ``g`` (next bristle deflection), ``slide``, ``x_le``, ``x_te``,
    ``overflow``, ``res_q`` (the contact's exact residual) and ``step`` (mu's Newton step; 0 but at
    free rolling and in FORCE). ``mode`` VERTICAL does the contact and its edges only. Trace b's
    preconditioner ``A``, ``A_K`` and factored Newton matrix ``LU``, ``piv``, ``sig`` (its contact
    points; sig[., 0] = -2: none yet) are row ``rows[b]`` of theirs.
    """
    (B, G), m, N1 = W.shape, A.shape[1], Cr.shape[1]
    T, v, rhs, Az, AzK, z = np.empty((m, m)), np.empty(m), np.empty(m + 1), np.empty(m), np.empty(m), np.empty(m)
    Wc, q_new, q_tmp, qw_tmp, P, E = np.empty(G), np.empty(G), np.empty(G), np.empty(G), np.empty(G), np.empty(G)
    bs, bd, dedmu, dK = np.empty(G), np.empty(G), np.empty(G), np.empty(G)
    for b in range(B):
        rb = rows[b]
        Ab = A[rb]
        # Newton step with the exact ring, then on the coarse ring update (physics.conforming).
        res0, rho1 = _newton(W[b], q[b], rho[b], Fz[b], R0[b], kt[b], Ab, sec, dx, left, t, inv_S, i4, w4,
                             q_new, q_w[b], LU[rb], piv[rb], sig[rb], rhs, Az, T, v)
        res_q[b] = res0
        goal = max(gain * res0, tol_q[b])
        res_prev = res0
        for _ in range(max_inner):
            _coarse_change(q_new, q[b], left, t, inv_S, z)
            _matvec(Ab, z, Az)
            for j in range(G):
                Wc[j] = W[b, j] + _interp(Az, i4, w4, j)
            res, rho2 = _newton(Wc, q_new, rho1, Fz[b], R0[b], kt[b], Ab, sec, dx, left, t, inv_S, i4, w4,
                                q_tmp, qw_tmp, LU[rb], piv[rb], sig[rb], rhs, Az, T, v)
            if res > res_prev:  # the coarse ring update no longer helps (far from the solution): stop
                break
            for j in range(G):
                q_new[j] = q_tmp[j]
            rho1 = rho2
            res_prev = res
            if res <= goal:
                break
        # The ring after the Newton steps (coarse update): W for the edges, K for the tip path.
        _coarse_change(q_new, q[b], left, t, inv_S, z)
        _matvec(Ab, z, Az)
        _matvec(A_K[rb], z, AzK)
        j0 = j1 = -1
        for j in range(G):
            Wc[j] = R0[b] + W[b, j] + _interp(Az, i4, w4, j) - (R0[b] - rho1) * sec[j]  # overlap delta
            if Wc[j] > 0.0:
                if j0 < 0:
                    j0 = j
                j1 = j
            q[b, j] = q_new[j]
            g[b, j] = 0.0
            slide[b, j] = 0.0
        rho[b] = rho1
        step[b] = 0.0
        if j0 <= 0 or j1 >= G - 1:
            overflow[b] = True
            j0 = max(j0, 1)
            j1 = min(max(j1, j0), G - 2)
        else:
            overflow[b] = False
        xl = x[j0] + (x[j0 - 1] - x[j0]) * Wc[j0] / (Wc[j0] - Wc[j0 - 1])
        xt = x[j1] + (x[j1 + 1] - x[j1]) * Wc[j1] / (Wc[j1] - Wc[j1 + 1])
        x_le[b] = xl
        x_te[b] = xt
        if mode == VERTICAL:
            continue
        # Tip path P = R0 xi + z_t R^2 (K - K_le) and the friction bounds on the contact hull.
        for j in range(j0 - 1, j1 + 2):
            dK[j] = _interp(AzK, i4, w4, j)
        phi_le = -xl / R
        c1, s1 = np.cos(phi_le), np.sin(phi_le)
        cn, sn = 1.0, 0.0  # cos(n phi_le), sin(n phi_le) by the rotation recurrence
        K_le = 0.0
        for n in range(N1):
            K_le += (1.0 - n * n) * (Cr[b, n] * cn - Ci[b, n] * sn)
            cn, sn = cn * c1 - sn * s1, sn * c1 + cn * s1
        tl = (x[j0 - 1] - xl) / (x[j0 - 1] - x[j0])
        K_le += dK[j0 - 1] * (1.0 - tl) + dK[j0] * tl
        sum_xi = 0.0
        sum_P = 0.0
        lever = 0.0
        for j in range(j0, j1 + 1):
            xi = xl - x[j]
            P[j] = R0[b] * xi + z_t[b] * (Kp[b, j] + dK[j] - K_le)
            qb = max(q_new[j], 0.0)
            bs[j] = mu_s[b] * qb / kx[b]
            bd[j] = mu_d[b] * qb / kx[b]
            sum_xi += xi
            sum_P += P[j]
            lever += x[j] * qb
        if mode == SLIP_ONLY:  # Eq. 23's adhesion kappa xi from the leading edge, Sec. 6.3's stick/slip:
            for j in range(j0, j1 + 1):  # on a saddle pressure a bristle sticks again where the
                E[j] = kappa[b] * (xl - x[j])  # bound outgrows it (convex: the paper's rule)
            stick_slip(E, P, bs, bd, j0, j1, g[b], dedmu, slide[b])
            continue
        target = 0.0
        if mode == FREE_ROLLING:  # zero wheel torque: F_x = -sum x q dx / (R0 - rho)
            target = -lever / ((R0[b] - rho1) * kx[b])
            if first[b] and sum_P > 0.0:
                mu[b] = (sum_xi + target) / sum_P
            first[b] = False
        elif mode == FORCE:  # a demanded F_x = k_x dx sum g: the same Newton step of mu, another target
            target = e_force[b]
        for j in range(j0, j1 + 1):
            E[j] = mu[b] * P[j] - (xl - x[j])
        stick_slip(E, P, bs, bd, j0, j1, g[b], dedmu, slide[b])
        if mode == FREE_ROLLING or mode == FORCE:
            sg = 0.0
            sd = 0.0
            for j in range(j0, j1 + 1):
                sg += g[b, j]
                sd += dedmu[j]
            free = (sg - target) / sd if sd > 0.0 else 0.0
            st = force_step(sg - target, sd, mu[b], mu_free[b]) if mode == FORCE else free
            mu[b] -= st
            step[b] = st
            for j in range(j0, j1 + 1):
                g[b, j] -= dedmu[j] * st
