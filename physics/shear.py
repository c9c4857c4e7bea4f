"""Tread bristles sheared by the belt's kinematics: stick/slip along the contact, free rolling.

Unit-free array kernels (SI in, SI out) on the contact grid of a block of traces, ordered from
the leading edge (j = 0) to the trailing edge; docs/physics.md, Sec. 6 derives them.

A bristle enters the contact undeflected at the leading edge. In adhesion its tip stays on the
road while its root, the belt, carries the unsheared tip position along at the tip speed
Omega (R0 + R z_t dkappa(phi)) (z_t = h/2 + l, dkappa the belt's curvature change); the road
moves at V = Omega R_e / (1 + kappa). Per unit road length the forward deflection grows by
(tip speed - road speed) / road speed, so from the leading edge (xi = a - x)

    e_adh(xi) = mu P(xi) - xi,     mu = (1 + kappa) / R_e,
    P(xi) = R0 xi + R^2 z_t (K(phi) - K(phi_le)),   K' = dkappa  (the tip's path per R_e),

and tau = k_x e is the road's force on the tyre per unit length (+ forward). Where |tau| would
exceed mu_s q_z the bristle slides with |tau| = mu_d q_z and the sign it had; it sticks again
where the adhesion tendency turns back inside the sliding bound (Eq. 23's adhesion/sliding
logic, generalised to a deflection that need not grow monotonically).
"""

from __future__ import annotations

import numpy as np

__all__ = ["BristleField"]


class BristleField:
    """Stick and slip of the bristles of a block of traces on one contact grid.

    Parameters
    ----------
    inside : ndarray of bool (B, G)
        Grid points in the contact (one contiguous run per trace), leading edge first.
    bs, bd : ndarray (B, G)
        Static and sliding deflection bounds mu_s q_z / k_x, mu_d q_z / k_x [m].
    """

    def __init__(self, inside, bs, bd, _derived=None):
        B, G = inside.shape
        self.inside, self.bs, self.bd = inside, bs, bd
        self.idx = np.arange(G)
        if _derived is None:
            self.first = np.argmax(inside, axis=1)
            self.last = np.where(inside.any(axis=1), G - 1 - np.argmax(inside[:, ::-1], axis=1), -1)
            self.dbd = np.diff(bd, axis=1, prepend=bd[:, :1])
        else:
            self.first, self.last, self.dbd = _derived

    def take(self, rows):
        """The same field restricted to some traces (index array or boolean mask)."""
        return BristleField(self.inside[rows], self.bs[rows], self.bd[rows],
                            (self.first[rows], self.last[rows], self.dbd[rows]))

    def deflection(self, E, P=None):
        """Bristle deflection along the contact from its adhesion value, with stick and slip.

        Parameters
        ----------
        E : ndarray (B, G)
            Deflection the bristle would have in adhesion from the leading edge on, e_adh [m].
        P : ndarray (B, G), optional
            d E / d mu [m^2] (the tip path of the module docstring), for the Newton derivative.

        Returns
        -------
        e : ndarray (B, G)
            Bristle deflection [m] (zero outside the contact). At the first point of a sliding
            stretch it is sigma (theta bs + (1 - theta) bd), theta in [0, 1] the position of the
            stick-to-slip crossing inside the preceding grid interval (0 at the point before, 1
            at this one): the discrete stress is then continuous in every parameter and stays
            within the friction bound (docs/physics.md, Sec. 6.3).
        dedmu : ndarray (B, G) or None
            d e / d mu with the stick and slip pattern held fixed [m^2] (None without ``P``).
        slide : ndarray (B, G)
            Sliding weight of each point in [0, 1].
        """
        inside, bs, bd, idx, last = self.inside, self.bs, self.bd, self.idx, self.last
        B, G = E.shape
        ar = np.arange(B)
        # First stretch: adhesion from the leading edge, every trace at once.
        exceed = np.abs(E) > bs
        exceed &= inside
        has = exceed.any(axis=1)
        j_s = np.where(has, np.argmax(exceed, axis=1), last + 1)
        stick = idx < j_s[:, None]
        stick &= inside
        e = E * stick
        dedmu = None if P is None else P * stick
        if not has.any():
            return e, dedmu, np.zeros((B, G), E.dtype)
        # First sliding stretch, every trace at once (it is empty where `has` is False).
        dE = np.empty((B, G), E.dtype)
        dE[:, 0] = 0.0
        np.subtract(E[:, 1:], E[:, :-1], out=dE[:, 1:])
        j_c = np.minimum(j_s, G - 1)
        sigma = np.sign(E[ar, j_c])
        theta = self._crossing(E, np.zeros(B), j_c, has)
        dE *= sigma[:, None]  # sigma dE: the tip's push in the sliding direction
        stops = dE <= self.dbd
        stops &= inside
        stops &= idx > j_s[:, None]
        again = stops.any(axis=1)
        j_r = np.where(again, np.argmax(stops, axis=1), last + 1)
        sliding = idx >= j_s[:, None]
        sliding &= idx < j_r[:, None]
        slide = sliding.astype(E.dtype)
        push = bd * sigma[:, None]
        push *= slide
        e += push  # stick and slide points are disjoint; dedmu = 0 there
        sigma0 = sigma
        rows = np.flatnonzero(has)
        jr, sg, th = j_s[rows], sigma[rows], theta[rows]
        e[rows, jr] = sg * (th * bs[rows, jr] + (1 - th) * bd[rows, jr])
        slide[rows, jr] = 1 - th
        # Further stretches (re-adhesion, sliding again): the few traces that have them.
        rows = np.flatnonzero(again)
        j_r, sigma = j_r[rows], sigma[rows]
        for _ in range(G + 1):  # every pass advances each trace by at least one point
            if rows.size == 0:
                break
            lst = last[rows]
            # Adhesion from j_r, starting from the sliding deflection at j_r - 1.
            c = sigma * bd[rows, j_r - 1] - E[rows, j_r - 1]
            ea = E[rows] + c[:, None]
            region = (idx >= j_r[:, None]) & (idx <= lst[:, None])
            exceed = region & (np.abs(ea) > bs[rows])
            has = exceed.any(axis=1)
            j_s = np.where(has, np.argmax(exceed, axis=1), lst + 1)
            stick = region & (idx < j_s[:, None])
            e[rows] = np.where(stick, ea, e[rows])
            if dedmu is not None:
                dedmu[rows] = np.where(stick, P[rows] - P[rows, j_r - 1][:, None], dedmu[rows])
            sel = np.flatnonzero(has)
            if sel.size == 0:
                break
            rows, j_s, c, lst = rows[sel], j_s[sel], c[sel], lst[sel]
            k = np.arange(rows.size)
            ea_s = E[rows, j_s] + c
            sigma = np.sign(ea_s)
            theta = self._crossing(E[rows], c, j_s, np.ones(rows.size, bool), rows)
            stops = (idx > j_s[:, None]) & (idx <= lst[:, None]) & (
                (sigma * sigma0[rows])[:, None] * dE[rows] <= self.dbd[rows])  # dE holds sigma0 dE
            again = stops.any(axis=1)
            j_r = np.where(again, np.argmax(stops, axis=1), lst + 1)
            sliding = (idx >= j_s[:, None]) & (idx < j_r[:, None])
            e_rows = np.where(sliding, sigma[:, None] * bd[rows], e[rows])
            e_rows[k, j_s] = sigma * (theta * bs[rows, j_s] + (1 - theta) * bd[rows, j_s])
            e[rows] = e_rows
            s_rows = np.where(sliding, 1.0, slide[rows])
            s_rows[k, j_s] = 1 - theta
            slide[rows] = s_rows
            if dedmu is not None:
                dedmu[rows] = np.where(sliding, 0.0, dedmu[rows])
            sel = np.flatnonzero(again)
            rows, j_r, sigma = rows[sel], j_r[sel], sigma[sel]
        return e, dedmu, slide

    def _crossing(self, E, c, j_s, valid, rows=None):
        """theta in [0, 1]: where |E + c| = bs is crossed in (j_s - 1, j_s] (0: at j_s - 1)."""
        bs = self.bs if rows is None else self.bs[rows]
        first = self.first if rows is None else self.first[rows]
        k = np.arange(j_s.size)
        prev = np.maximum(j_s - 1, 0)
        g_prev = np.abs(E[k, prev] + c) - bs[k, prev]
        g_now = np.abs(E[k, j_s] + c) - bs[k, j_s]
        ok = valid & (j_s > first) & (g_prev <= 0) & (g_now > g_prev)
        return np.where(ok, -g_prev / np.where(ok, g_now - g_prev, 1.0), 0.0)
