"""The slip ratio a tyre needs for a demanded longitudinal force: F_x(kappa) inverted, vectorised.

:func:`solve_demands` is the entry point. A demand well inside the friction limit (below
:data:`FORCE_SHARE` of full sliding, mu_d F_z: almost every revolution of a drive) is solved by
the physics itself, :func:`physics.simulate_batch_at_force` (Newton steps of the slip ratio
inside the ring-brush fixed point: one simulation per trace). The others (hard braking or
traction on a wet road), and any trace whose force solve misses the tolerance, take the general
path, which assumes nothing of how the physics computes F_x, only that F_x(kappa) rises through
the demanded value between its minimum and maximum; it has two stages, both through the public
:func:`physics.simulate_batch`:

1. :func:`tabulate`: for each group of traces that share a tyre and an operating condition
   (here: one drive, i.e. one tyre at one pressure), F_x on a grid of ``n_loads`` wheel loads
   x :data:`KAPPA_NODES` slip ratios, stored as the normalised curve f = F_x / (mu_s F_z) over
   kappa / mu_s. :meth:`SlipTable.invert` interpolates the curve at each trace's load (linear
   in F_z), makes it monotone between its minimum and maximum, and inverts it by linear
   interpolation for the trace's friction mu_s (the brush law F_x(kappa; mu) = mu F_x(kappa /
   mu; 1) makes one table serve every road section; it is only a starting guess where the
   physics does not obey it). A demand beyond the curve's extreme is *saturated*: the trace
   gets the kappa of the extreme and the flag.
2. :func:`solve`: Newton steps with the table's slope inside a bracket [lo, hi] that every
   evaluation narrows (bisection whenever a step would leave it), each step one
   ``evaluate(rows, kappa)`` call for the traces not yet within ``tolerance_N``. The bracket
   is ordered (F(lo) < demand < F(hi)), so the iteration converges to a true crossing even
   where the discretised brush force has small downward steps (a grid point that starts to
   slide). The caller's ``evaluate`` is the real simulation, so the force it returns at the
   final kappa is the one stored with the trace.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from physics import simulate_batch

__all__ = ["KAPPA_NODES", "FORCE_SHARE", "SlipTable", "tabulate", "solve", "solve_demands"]

#: Normalised slip ratios kappa / mu_s of the table [-]: 49 nodes on [-0.3, 0.3], dense near
#: zero (spacing 0.004 there, 0.04 at the ends). The brush tyre saturates at |kappa| ~ 0.23 mu_s.
KAPPA_NODES = 0.3 * np.sinh(3.0 * np.linspace(-1.0, 1.0, 49)) / np.sinh(3.0)
_MIN_SLOPE = 0.05  # floor of the normalised slope d f / d(kappa / mu) in a Newton step [-]
#: |F_x| / (mu_d F_z) below which a demand is solved by the physics' own force solve [-]: below full
#: sliding F_x(kappa) has one root on its rising branch, and well below it the solve converges fast.
FORCE_SHARE = 0.8


@dataclass(frozen=True)
class SlipTable:
    """Normalised F_x(kappa) curves of ``G`` groups at ``J`` loads.

    Attributes
    ----------
    load_nodes_N : ndarray (G, J)
        Wheel loads of each group's curves [N], ascending.
    f : ndarray (G, J, K)
        F_x / (mu_ref F_z) at kappa = mu_ref * :data:`KAPPA_NODES` [-].
    """

    load_nodes_N: np.ndarray
    f: np.ndarray

    def curves(self, group: np.ndarray, load_N: np.ndarray) -> np.ndarray:
        """Each trace's normalised curve at its load (linear in F_z, clamped), (n, K)."""
        nodes = self.load_nodes_N[group]
        J = nodes.shape[1]
        j = np.clip(np.sum(nodes <= load_N[:, None], axis=1) - 1, 0, J - 2)
        rows = np.arange(len(group))
        lo, hi = nodes[rows, j], nodes[rows, j + 1]
        w = np.clip((load_N - lo) / (hi - lo), 0.0, 1.0)[:, None]
        return (1 - w) * self.f[group, j] + w * self.f[group, j + 1]

    def invert(self, group, load_N, mu_s, target_N) -> dict:
        """Table inversion: ``kappa`` [-], bracket ``lo``, ``hi`` [-], ``saturated`` per trace.

        The bracket ends are the slip ratios of the curve's minimum and maximum (the branch on
        which F_x is inverted); a saturated trace gets the end nearest its demand.
        """
        c = self.curves(group, load_N)
        n, K = c.shape
        i_lo, i_hi = np.argmin(c, axis=1), np.argmax(c, axis=1)
        bad = i_lo >= i_hi
        if np.any(bad):
            raise ValueError("F_x(kappa) does not rise between its minimum and maximum "
                             f"({int(bad.sum())} trace(s)); the slip cannot be inverted")
        mono = _monotone(c, i_lo, i_hi)
        g = target_N / (mu_s * load_N)
        rows = np.arange(n)
        low, high = g <= c[rows, i_lo], g >= c[rows, i_hi]
        idx = np.clip(np.sum(mono <= g[:, None], axis=1) - 1, i_lo, i_hi - 1)
        f0, f1 = mono[rows, idx], mono[rows, idx + 1]
        x0, x1 = KAPPA_NODES[idx], KAPPA_NODES[idx + 1]
        frac = np.clip(np.divide(g - f0, f1 - f0, out=np.zeros(n), where=f1 > f0), 0.0, 1.0)
        x = x0 + frac * (x1 - x0)
        x = np.where(low, KAPPA_NODES[i_lo], np.where(high, KAPPA_NODES[i_hi], x))
        return {"kappa": mu_s * x, "lo": mu_s * KAPPA_NODES[i_lo], "hi": mu_s * KAPPA_NODES[i_hi],
                "saturated": low | high, "curves": mono}

    @staticmethod
    def slope_N(curves, load_N, mu_s, kappa) -> np.ndarray:
        """dF_x / dkappa [N] of the (monotone) table curves at ``kappa``, floored above zero."""
        x = kappa / mu_s
        i = np.clip(np.searchsorted(KAPPA_NODES, x) - 1, 0, len(KAPPA_NODES) - 2)
        rows = np.arange(len(x))
        s = (curves[rows, i + 1] - curves[rows, i]) / (KAPPA_NODES[i + 1] - KAPPA_NODES[i])
        return np.maximum(s, _MIN_SLOPE) * load_N


def _monotone(c, i_lo, i_hi):
    """c made non-decreasing: -inf before the minimum, running max, +inf after the maximum."""
    k = np.arange(c.shape[1])[None, :]
    m = np.maximum.accumulate(np.where(k >= i_lo[:, None], c, -np.inf), axis=1)
    return np.where(k > i_hi[:, None], np.inf, m)


def tabulate(params, groups: dict, load_min_N, load_max_N, n_loads: int = 3,
             load_grid: int = 2048) -> SlipTable:
    """F_x(kappa) curves of each group at ``n_loads`` loads, one :func:`simulate_batch` call.

    Parameters
    ----------
    params : physics.TireParameters
        The tyre.
    groups : dict
        Per-group inputs of :func:`simulate_batch`, arrays of length G: ``pressure_Pa``,
        ``speed_mps``, ``wear_m`` and per-trace tyre fields (``mu_d`` as the ratio mu_d / mu_s:
        the table is computed at mu_s = 1).
    load_min_N, load_max_N : array_like (G,)
        Load range of each group's traces [N]; the nodes span it evenly.
    n_loads : int
        Load nodes per group (>= 2).
    load_grid : int
        The physics' contact-load grid, as used for the traces (F_x depends on it slightly).
    """
    lo, hi = np.asarray(load_min_N, dtype=float), np.asarray(load_max_N, dtype=float)
    pad = np.maximum(0.01 * hi, 1.0) * (hi - lo < 1.0)  # a single load still spans an interval
    nodes = np.linspace(lo - pad, hi + pad, n_loads, axis=1)  # (G, J)
    G, J, K = nodes.shape[0], n_loads, len(KAPPA_NODES)
    rep = lambda v: np.repeat(np.asarray(v, dtype=float), J * K)  # noqa: E731
    kwargs = {k: rep(v) for k, v in groups.items()}
    kwargs["mu_s"] = np.ones(G * J * K)
    res = simulate_batch(params, load_N=np.repeat(nodes.ravel(), K),
                         slip_ratio=np.tile(KAPPA_NODES, G * J),
                         n_angles=2 * params.n_modes + 2, load_grid=load_grid, **kwargs)
    f = res.Fx_N.reshape(G, J, K) / nodes[:, :, None]
    return SlipTable(nodes, f)


def solve(table: SlipTable, group, load_N, mu_s, target_N, evaluate, tolerance_N: float = 1.0,
          max_iterations: int = 40) -> dict:
    """Slip ratios whose simulated F_x is within ``tolerance_N`` of ``target_N``.

    Parameters
    ----------
    table : SlipTable
    group, load_N, mu_s, target_N : ndarray (n,)
        Table group, wheel load [N], static friction [-] and demanded F_x [N] of each trace.
    evaluate : callable
        ``evaluate(rows, kappa) -> Fx_N``: simulates traces ``rows`` at slip ratios ``kappa``
        (the real traces: the caller keeps each row's latest result) and returns F_x [N].
    tolerance_N : float
        Largest accepted |F_x - target| [N].
    max_iterations : int
        Evaluations per trace at most; a trace still outside the tolerance is flagged
        saturated (its demand is not reachable on the branch).

    Returns
    -------
    dict
        ``slip_ratio`` [-], ``Fx_N`` (the last evaluation) [N], ``saturated`` (bool),
        ``evaluations`` (per trace) [-].
    """
    inv = table.invert(group, load_N, mu_s, target_N)
    kappa, lo, hi = inv["kappa"].copy(), inv["lo"].copy(), inv["hi"].copy()
    saturated = inv["saturated"].copy()
    n = len(kappa)
    fx = np.full(n, np.nan)
    count = np.zeros(n, dtype=np.int64)
    active = np.arange(n)
    for it in range(max_iterations):
        f = evaluate(active, kappa[active])
        fx[active] = f
        count[active] += 1
        err = f - target_N[active]
        done = saturated[active] | (np.abs(err) <= tolerance_N)
        below = err < 0
        lo[active] = np.where(below, kappa[active], lo[active])
        hi[active] = np.where(below, hi[active], kappa[active])
        step = kappa[active] - err / table.slope_N(inv["curves"][active], load_N[active],
                                                     mu_s[active], kappa[active])
        a, b = lo[active], hi[active]
        inside = (step > a) & (step < b)
        nxt = np.where(inside, step, 0.5 * (a + b))
        collapsed = (b - a) <= 1e-12 * np.maximum(1.0, np.abs(b))
        stop = done | collapsed
        if it == max_iterations - 1:
            stop[:] = True
        saturated[active[stop & ~done]] = True
        kappa[active] = np.where(stop, kappa[active], nxt)
        active = active[~stop]
        if active.size == 0:
            break
    return {"slip_ratio": kappa, "Fx_N": fx, "saturated": saturated, "evaluations": count}


def solve_demands(group, load_N, mu_s, mu_d, target_N, evaluate, evaluate_at_force, table_of,
                  tolerance_N: float = 1.0, max_iterations: int = 40) -> dict:
    """Slip ratios whose simulated F_x is within ``tolerance_N`` of ``target_N``, each trace by the
    cheapest path that is safe for it (the module's docstring).

    Parameters
    ----------
    group, load_N, mu_s, mu_d, target_N : ndarray (n,)
        Table group, wheel load [N], static and dynamic friction [-] and demanded F_x [N] of each trace.
    evaluate : callable
        ``evaluate(rows, kappa) -> Fx_N``, as for :func:`solve`.
    evaluate_at_force : callable or None
        ``evaluate_at_force(rows, Fx_N) -> (kappa, Fx_N)``: simulates traces ``rows`` at demanded
        forces (the caller keeps each row's latest result); None where the physics has no force
        solve (the slip-only brush): every trace takes the general path.
    table_of : callable
        ``table_of(groups) -> SlipTable`` of the sorted unique groups ``groups`` (their rows in that order).
    tolerance_N, max_iterations : float, int
        As for :func:`solve`.

    Returns
    -------
    dict
        As :func:`solve`: ``slip_ratio``, ``Fx_N``, ``saturated``, ``evaluations``.
    """
    n = len(target_N)
    out = {"slip_ratio": np.zeros(n), "Fx_N": np.full(n, np.nan), "saturated": np.zeros(n, bool),
           "evaluations": np.zeros(n, dtype=np.int64)}
    easy = np.abs(target_N) < FORCE_SHARE * mu_d * load_N if evaluate_at_force is not None else np.zeros(n, bool)
    rows = np.flatnonzero(easy)
    if rows.size:
        try:
            kappa, fx = evaluate_at_force(rows, target_N[rows])
        except RuntimeError:  # a fixed point without a solution (rare): the general path for these traces
            kappa, fx = np.zeros(rows.size), np.full(rows.size, np.inf)
        out["slip_ratio"][rows], out["Fx_N"][rows], out["evaluations"][rows] = kappa, fx, 1
        easy[rows] = np.abs(fx - target_N[rows]) <= tolerance_N
    rest = np.flatnonzero(~easy)
    if rest.size:
        groups, local = np.unique(group[rest], return_inverse=True)
        res = solve(table_of(groups), local, load_N[rest], mu_s[rest], target_N[rest],
                    lambda r, k: evaluate(rest[r], k), tolerance_N, max_iterations)
        for k in ("slip_ratio", "Fx_N", "saturated"):
            out[k][rest] = res[k]
        out["evaluations"][rest] += res["evaluations"]
    return out
