"""The ring-brush fixed point's driver: Anderson(1) mixing per trace, row compaction, bistable stick/slip.

Used by :mod:`physics.coupled` (prescribed contact) and :mod:`physics.conforming` (conforming
contact). A map ``step(rows, x) -> (g, row_ok)`` takes the bristle deflection x (B, G) of the
rows still iterating to its next value; ``rows`` is a :class:`Rows` of per-trace arrays that the
map may update (mu, slide, contact pressure, ...). docs/physics.md, Sec. 6.4.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .shear import BristleField

__all__ = ["Rows", "solve_stage", "anderson", "MAX_ITER"]

MAX_ITER = 30  # converged traces need 4-12 steps; beyond this a trace cycles (see solve_stage) ...
#: ... unless its residual fell CONTRACTING-fold over the last _CHECK_EVERY steps: a slow contraction
#: (large slip on a nearly worn tread, say), which goes on, checked again every _CHECK_EVERY
#: steps, up to MAX_ITER_SLOW.
MAX_ITER_SLOW, _CHECK_EVERY, CONTRACTING = 150, 10, 10.0
#: A trace that no longer contracts goes on with its steps scaled by the first of these factors, then
#: by the next whenever it again fails to contract, before it counts as cycled: half steps (a tread
#: at the legal limit), quarter steps (1-1.5 mm of tread, heavy loads; docs/physics.md, Sec. 6.4).
DAMPING_STEPS = (0.5, 0.25)
_ROUNDING_ACCEPT = 30.0  # residual [tolerances] accepted after MAX_ITER: float32 rounding, not a cycle
#: Per-trace arrays besides ``prob.stored`` that a trace which cycled hands on to its retry.
_RETRY_STATE = ("first_step", "mu_D", "D")
#: Static friction used where the fixed point cycles, as fractions of the way from mu_d to mu_s.
_STATIC_FRICTION_STEPS = (0.9, 0.75, 0.5, 0.25, 0.0)


class Rows:
    """Per-trace arrays of a coupled problem; ``take`` restricts them to some traces.

    ``stored`` names the arrays that a finished trace writes back into the full problem;
    ``shared`` (optional) those that restriction passes on whole, to be indexed by ``rows``.
    """

    def __init__(self, **arrays):
        self.__dict__.update(arrays)

    def take(self, rows):
        out = Rows()
        shared = self.__dict__.get("shared", ())
        for k, v in self.__dict__.items():
            if k in shared:
                out.__dict__[k] = v
            elif k == "D_of":
                out.D_of = v.take(rows)
            elif isinstance(v, BristleField):
                out.__dict__[k] = v.take(rows)
            elif isinstance(v, (list, tuple)) and k not in ("stored", "shared"):
                out.__dict__[k] = type(v)(x[rows] for x in v)
            elif v is None or isinstance(v, (str, tuple, bool, int, float)):  # "stored" names, flags
                out.__dict__[k] = v
            else:
                out.__dict__[k] = v[rows]
        return out

    def put(self, rows, other, names):
        """Write ``names`` of the restricted ``other`` back into rows ``rows``."""
        for k in names:
            self.__dict__[k][rows] = other.__dict__[k]


def solve_stage(step, prob, x, what, mu_d):
    """:func:`anderson`, and for the traces whose fixed point cycles the stick/slip bistability fix.

    With mu_s > mu_d a bristle that touches the static bound anywhere drops to the sliding bound,
    so the stress can jump when the adhesion deflection grazes the bound (at the centre dip of a
    saddle footprint, say): the steady stick/slip state is then bistable and the iteration
    cycles (about one trace in 50,000 of the default dataset's ranges). Such traces are solved
    again with the static coefficient lowered towards mu_d in steps (``_STATIC_FRICTION_STEPS``)
    until the fixed point exists; ``prob.mu_s_used`` records what was used (docs/physics.md,
    Sec. 6.4). mu_s = mu_d has no hysteresis (it converges, except on a tread worn below about
    1 mm). A map that builds its bristle bounds itself reads ``rows.mu_s_used``; a fixed
    ``rows.bristles`` field is rescaled. A problem with ``retry_inner_max`` (the conforming
    contact) first solves such traces again at mu_s, with up to that many contact Newton steps between
    two ring solutions (``rows.inner_max``), and keeps them for the lowered coefficients: a tread
    worn below about 1 mm cycles in its stiff contact, not in its stick/slip state.
    """
    out, it, failed = anderson(step, prob, x, what)
    stored = prob.stored + ("mu_s_used",)
    inner = getattr(prob, "retry_inner_max", None)
    for f in ((1.0,) if inner is not None else ()) + _STATIC_FRICTION_STEPS:
        if not failed.any():
            break
        rows = np.flatnonzero(failed)
        sub = prob.take(rows)
        if inner is not None:
            sub.inner_max = inner
        mu_s_new = sub.mu_s_used if f == 1.0 else mu_d[rows] + f * (sub.mu_s_used - mu_d[rows])
        fixed = isinstance(getattr(sub, "bristles", None), BristleField)
        if fixed:
            bs = (sub.bristles.bs * (mu_s_new / sub.mu_s_used)).astype(sub.bristles.bs.dtype)  # mu_s q_z / k_x
            sub.bristles = BristleField(sub.bristles.inside, bs, sub.bristles.bd)
        sub.mu_s_used = mu_s_new
        sub.first_step[:] = False
        sub.weights = None  # from the D handed on
        sub_out, sub_it, sub_failed = anderson(step, sub, x[rows], what)
        ok = ~sub_failed
        out[rows[ok]] = sub_out[ok]
        prob.put(rows[ok], sub.take(ok), stored)
        if fixed:
            prob.bristles.bs[rows[ok]] = bs[ok]
        it = max(it, sub_it)
        failed[rows[ok]] = False
    if failed.any():
        raise RuntimeError(f"ring-brush fixed point ({what}): {np.count_nonzero(failed)} trace(s) did not "
                           f"converge even without static friction{_first_point(prob, failed)}")
    return out, it


def check_rolling(prob, mu, omega, what) -> None:
    """Raise RuntimeError for the traces whose fixed point reached no steady rolling: a rolling
    radius 1 / ``mu`` [m] outside (R0 / 2, 1.5 R0), or ``omega`` [rad/s] past the ring's critical
    speed (a k_n of Eq. 47 <= 0, ``prob.D_of.admits``). Only a spurious state of a nearly bald,
    overloaded tread does that (converged traces keep R_e within 0.96-1.0 R0); raising here keeps
    such a trace a failed solve instead of an error about Omega, which is not an input.
    """
    R_e, R0 = 1.0 / np.ravel(mu), np.ravel(prob.R0)
    bad = ~((R_e > 0.5 * R0) & (R_e < 1.5 * R0)) | ~prob.D_of.admits(np.reshape(omega, (-1, 1)))
    if bad.any():
        raise RuntimeError(f"ring-brush fixed point ({what}): {np.count_nonzero(bad)} trace(s) reached no "
                           "steady rolling (a rolling radius outside (R0/2, 1.5 R0), or the wheel past the "
                           f"ring's critical speed){_first_point(prob, bad)}")


def _first_point(prob, failed) -> str:
    """The operating point of the first trace in ``failed``, for the error message ('' if unknown)."""
    b = int(np.flatnonzero(failed)[0])
    named = {"load_N": getattr(prob, "Fz", None), "speed_mps": getattr(prob, "V", None),
             "slip_ratio": getattr(prob, "kappa", None)}
    parts = [f"{k}={float(np.ravel(v)[b] if np.size(v) > 1 else np.ravel(v)[0]):.6g}" for k, v in named.items()
             if v is not None and np.size(v) > 0]
    return f", e.g. {', '.join(parts)}" if parts else ""


def anderson(step, prob, x, what):
    """Fixed point x = g(x) of ``step(rows, x) -> (g, row_ok)`` with Anderson(1) mixing.

    Per trace: x_{k+1} = g_k - gamma_k (g_k - g_{k-1}), gamma_k = <f_k, df> / <df, df>,
    f = g - x, df = f_k - f_{k-1} (plain iteration for the first step). A trace is done when
    every |g - x| is below its tolerance ``prob.tol`` and ``row_ok`` holds; its g and the arrays
    ``prob.stored`` go back into ``prob`` and the remaining traces go on alone (so that rounding
    noise is not stirred by further mixing, and finished traces cost nothing). A trace whose
    residual stops shrinking (mixing can cycle on the stick/slip switches) goes on with the plain
    iteration, a contraction where the stick/slip map is continuous. After MAX_ITER steps a
    trace whose residual is within _ROUNDING_ACCEPT tolerances is kept (float32 rounding of the
    shear products), one whose residual still shrinks (CONTRACTING) goes on, and the others have
    cycled. Returns the g of every trace, the number of map evaluations and the traces that cycled.
    """
    depth = getattr(prob, "depth", 1)
    if depth > 1:
        return _anderson_m(step, prob, x, depth)
    B = x.shape[0]
    out = np.empty_like(x)
    rows = np.arange(B)
    r = prob
    f_prev = g_prev = r_prev = None
    plain = np.zeros(B, bool)
    finished = np.zeros(B, bool)  # done and stored; kept frozen until the rows are compacted
    failed = np.zeros(B, bool)
    mark = np.full(B, np.inf)  # the residual at the last check
    factors = np.array([1.0, *DAMPING_STEPS])  # full steps, then the damped ones in turn
    damped = np.zeros(B, np.int64)  # index into factors: 0 for full steps
    fallback = bool(getattr(prob, "plain_fallback", True))
    for it in range(MAX_ITER_SLOW):
        g, row_ok = step(r, x)
        if f_prev is None:  # plain step; f = g - x kept for the next mixing
            f_prev, g_prev, r_prev = np.empty_like(g), g, np.zeros(B)
        res = np.empty(x.shape[0])
        x_new = np.empty_like(g)
        _mix(g, x, f_prev, g_prev, r.tol[:, 0], it > 0, fallback, plain, r_prev, res, x_new)
        done = row_ok & (res <= 1.0)
        new = done & ~finished
        if new.any():
            out[rows[new]] = g[new]
            prob.put(rows[new], r.take(new), prob.stored)
            finished |= new
        if damped.any():  # shorter steps break the two-cycles of a very stiff (nearly worn) tread
            d = damped > 0
            x_new[d] = x[d] + factors[damped[d], None] * (x_new[d] - x[d])
        x = x_new
        x[finished] = g[finished]
        g_prev, r_prev = g, res
        n = it + 1
        if n >= MAX_ITER - _CHECK_EVERY and (n - MAX_ITER) % _CHECK_EVERY == 0:
            if n >= MAX_ITER:  # give up on what no longer contracts, once damped steps did not help
                stuck = ~finished & ((res > mark / CONTRACTING) | (n == MAX_ITER_SLOW))
                damp = stuck & (damped < factors.size - 1) & (n < MAX_ITER_SLOW)
                damped[damp] += 1
                stop = stuck & ~damp
                # still moving, but by less than _ROUNDING_ACCEPT tolerances: the float32 rounding
                # of the shear products, not a cycle; the last map output is kept if the map's own
                # checks hold (else a diverged mu = 1 / R_e would pass on a small shear residual)
                floor = stop & (res <= _ROUNDING_ACCEPT) & row_ok
                out[rows[stop]] = g[stop]
                prob.put(rows[floor], r.take(floor), prob.stored)
                cycled = stop & ~floor  # their state goes back too: the retry starts from it, however
                state = tuple(k for k in _RETRY_STATE if isinstance(getattr(prob, k, None), np.ndarray))
                prob.put(rows[cycled], r.take(cycled), prob.stored + state)  # the rows were compacted
                failed[rows[cycled]] = True
                finished |= stop
            mark = res.copy()
        if finished.all():
            return out, n, failed
        if finished.any() and (np.count_nonzero(finished) > 0.3 * finished.size or it >= 6):
            keep = ~finished
            rows, r, x, f_prev, g_prev, r_prev, plain, finished, mark, damped = (
                rows[keep], r.take(keep), x[keep], f_prev[keep], g_prev[keep], r_prev[keep], plain[keep],
                finished[keep], mark[keep], damped[keep])
    raise AssertionError("unreachable: every row stops by MAX_ITER_SLOW")


@njit(cache=True, nogil=True)
def _mix(g, x, f, g_prev, tol, mixing, fallback, plain, r_prev, res, x_new):
    """One Anderson(1) update per row, fused: f = g - x (into ``f``, which holds f_prev on entry),
    ``res`` = max |f| / tol, ``plain`` |= res > r_prev / 2 (with ``fallback``), and ``x_new`` =
    g - gamma (g - g_prev), gamma = <f, df> / <df, df> (0 for a plain row or without ``mixing``)."""
    B, G = g.shape
    for b in range(B):
        num = 0.0
        den = 0.0
        big = 0.0
        for j in range(G):
            fj = g[b, j] - x[b, j]
            if mixing:
                dfj = fj - f[b, j]
                num += fj * dfj
                den += dfj * dfj
            f[b, j] = fj
            big = max(big, abs(fj))
        res[b] = big / tol[b]
        if mixing and fallback and res[b] > 0.5 * r_prev[b]:
            plain[b] = True
        gamma = num / den if mixing and den > 0.0 and not plain[b] else 0.0
        for j in range(G):
            x_new[b, j] = g[b, j] - gamma * (g[b, j] - g_prev[b, j])


def _anderson_m(step, prob, x, depth):
    """:func:`anderson` with Anderson(m) mixing, m = ``depth``, and no plain fallback.

    x_{k+1} = g_k - dG gamma, gamma = argmin |f_k - dF gamma| over the last m differences dF, dG of
    f = g - x and g (normal equations per trace, regularised by 1e-10 of their trace).
    """
    B = x.shape[0]
    out = np.empty_like(x)
    rows = np.arange(B)
    r = prob
    dF, dG = [], []
    f_prev = g_prev = res = None
    finished = np.zeros(B, bool)
    for it in range(MAX_ITER):
        g, row_ok = step(r, x)
        f = g - x
        res = np.maximum(f.max(axis=1), -f.min(axis=1)) / r.tol[:, 0]
        new = row_ok & (res <= 1.0) & ~finished
        if new.any():
            out[rows[new]] = g[new]
            prob.put(rows[new], r.take(new), prob.stored)
            finished |= new
            if finished.all():
                return out, it + 1, np.zeros(B, bool)
        if f_prev is not None:
            dF.append(f - f_prev)
            dG.append(g - g_prev)
            if len(dF) > depth:
                dF.pop(0)
                dG.pop(0)
            m = len(dF)
            Fm = np.stack(dF, axis=1)  # (B, m, G)
            A = np.einsum("bik,bjk->bij", Fm, Fm)
            A += (1e-10 * np.trace(A, axis1=1, axis2=2) + 1e-300)[:, None, None] * np.eye(m)
            gamma = np.linalg.solve(A, np.einsum("bik,bk->bi", Fm, f)[:, :, None])[:, :, 0]
            x = g - np.einsum("bi,bik->bk", gamma, np.stack(dG, axis=1))
        else:
            x = g
        x[finished] = g[finished]
        f_prev, g_prev = f, g
        if finished.any() and (np.count_nonzero(finished) > 0.3 * finished.size or it >= 6):
            keep = ~finished
            rows, r, x, f_prev, g_prev, finished = rows[keep], r.take(keep), x[keep], f_prev[keep], g_prev[keep], \
                finished[keep]
            dF, dG = [d[keep] for d in dF], [d[keep] for d in dG]
    left = ~finished
    floor = left & (res <= _ROUNDING_ACCEPT)
    out[rows[left]] = g_prev[left]
    prob.put(rows[floor], r.take(floor), prob.stored)
    failed = np.zeros(B, bool)
    failed[rows[left & ~floor]] = True
    return out, MAX_ITER, failed
