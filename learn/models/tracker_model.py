"""The tracker's state model: transition, rate constraint, forecast, and the drive-error model fit.

State (:mod:`learn.models.tracker`): s = (d, m, delta, u, beta): tread depth [mm], the tyre's mean
wear rate and the current deviation from it [mm per 1000 km], and the drive estimator's error
line of this tyre, u + beta w at wear w [mm] (u [mm] at new, beta [mm/mm]). numpy / scipy only.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.special import erfcx

__all__ = ["N_STATE", "D", "M", "V", "U", "B", "RATE", "transition", "ou_moments", "truncate", "truncate_rate",
           "measurement_row", "forecast_odometer", "rts_smooth", "bias_at", "fit_error_model"]

N_STATE = 5
D, M, V, U, B = range(N_STATE)              # depth, mean rate, rate deviation, offset at new, offset slope
RATE = np.array([0.0, 1.0, 1.0, 0.0, 0.0])  # the current wear rate m + delta
_MEAN_RATE = np.array([0.0, 1.0, 0.0, 0.0, 0.0])


def ou_moments(delta, ell: float, sig2: float):
    """(e, ell (1 - e), Var n_1, Var n_2, Cov(n_1, n_2)) of the rate deviation over ``delta`` [1000 km]
    (Gillespie, Phys. Rev. E 54, 2084, 1996: the exact Ornstein-Uhlenbeck process and its integral)."""
    delta = np.asarray(delta, float)
    e = np.exp(-delta / ell)
    v2 = sig2 * ell**2 * (2 * delta / ell - 3 + 4 * e - e**2)
    return e, ell * (1 - e), sig2 * (1 - e**2), np.maximum(v2, 0.0), sig2 * ell * (1 - e) ** 2


def transition(delta: float, ell: float, sig2: float) -> tuple[np.ndarray, np.ndarray]:
    """F, Q of the state over ``delta`` [1000 km]: d -= m delta + integral of the deviation."""
    e, b, v1, v2, c12 = (float(v) for v in ou_moments(delta, ell, sig2))
    F = np.eye(N_STATE)
    F[D, M], F[D, V], F[V, V] = -delta, -b, e
    Q = np.zeros((N_STATE, N_STATE))
    Q[D, D], Q[V, V] = v2, v1
    Q[D, V] = Q[V, D] = -c12
    return F, Q


def measurement_row(wear_mm: float) -> np.ndarray:
    """H of a drive at (predicted) wear w: the estimate measures d + u + beta w."""
    h = np.zeros(N_STATE)
    h[D], h[U], h[B] = 1.0, 1.0, max(float(wear_mm), 0.0)
    return h


def truncate(mean: np.ndarray, cov: np.ndarray, c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mean and covariance of N(mean, cov) truncated to c . s >= 0: the exact moments of the
    truncated Gaussian of y = c . s; the state follows through its linear regression on y."""
    mu, var = float(c @ mean), float(c @ cov @ c)
    if var <= 0:
        return mean.copy(), cov.copy()
    sd = math.sqrt(var)
    alpha = -mu / sd
    if alpha < -8:  # the constraint holds with probability 1 - 6e-16: nothing to do
        return mean.copy(), cov.copy()
    lam = math.sqrt(2 / math.pi) / float(erfcx(alpha / math.sqrt(2)))  # phi(alpha) / (1 - Phi(alpha))
    t_mean = mu + sd * lam
    t_var = var * max(1 + alpha * lam - lam**2, 1e-12)
    pc = cov @ c
    return mean + pc / var * (t_mean - mu), cov - np.outer(pc, pc) / var * (1 - t_var / var)


def truncate_rate(mean: np.ndarray, cov: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The posterior restricted to a non-negative current rate m + delta and mean rate m."""
    mean, cov = truncate(mean, cov, RATE)
    mean, cov = truncate(mean, cov, _MEAN_RATE)
    return mean, 0.5 * (cov + cov.T)


def forecast_odometer(means: np.ndarray, covs: np.ndarray, odometer_km, depth_limit_mm: float, ell: float,
                      sig2: float, z, horizon_km: float = 1e6) -> np.ndarray:
    """Odometer [km] where mu(x) + z sigma(x) first reaches ``depth_limit_mm``, per posterior (vectorised).

    ``means`` (n, 5) and ``covs`` (n, 5, 5) are posteriors after drives at ``odometer_km`` (n,);
    mu(x), sigma(x) are the predicted depth's mean and standard deviation at x. z = 0 gives the
    median of the crossing odometer, -1.645 its 5 % and +1.645 its 95 % quantile; a sequence of
    z gives one row each. Already there: the drive's odometer; no crossing within
    ``horizon_km``: inf.
    """
    means, covs = np.asarray(means, float), np.asarray(covs, float)
    odo = np.broadcast_to(np.asarray(odometer_km, float), (len(means),))
    d, m, v = means[:, D], means[:, M], means[:, V]
    pdd, pmm, pvv = covs[:, D, D], covs[:, M, M], covs[:, V, V]
    pdm, pdv, pmv = covs[:, D, M], covs[:, D, V], covs[:, M, V]

    def moments(delta, ix):
        """Mean and std of d(x) = d - m delta - ell (1 - e) dev - n_2 at delta [1000 km] ahead."""
        _, b, _, v2, _ = ou_moments(delta, ell, sig2)
        mu = d[ix] - m[ix] * delta - v[ix] * b
        var = (pdd[ix] + delta**2 * pmm[ix] + b**2 * pvv[ix] - 2 * delta * pdm[ix] - 2 * b * pdv[ix]
               + 2 * delta * b * pmv[ix] + v2)
        return mu - depth_limit_mm, np.sqrt(np.maximum(var, 0.0))

    every = np.arange(len(means))
    grid = np.concatenate([[0.0], np.geomspace(1e-3, horizon_km / 1000, 200)])  # [1000 km]
    gm, gs = zip(*(moments(np.full(len(means), x), every) for x in grid), strict=True)
    gm, gs = np.stack(gm), np.stack(gs)  # (grid, drives)
    rows = []
    for zz in np.atleast_1d(z):
        below = gm + zz * gs <= 0
        first = np.where(below.any(axis=0), below.argmax(axis=0), -1)
        out = np.full(len(means), np.inf)
        out[first == 0] = 0.0
        todo = np.flatnonzero(first > 0)
        lo, hi = grid[first[todo] - 1], grid[first[todo]]
        for _ in range(50):  # bisection of the first bracket with a crossing
            mid = 0.5 * (lo + hi)
            mu, sd = moments(mid, todo)
            reached = mu + zz * sd <= 0
            hi, lo = np.where(reached, mid, hi), np.where(reached, lo, mid)
        out[todo] = 0.5 * (lo + hi)
        rows.append(odo + 1000 * out)
    return rows[0] if np.ndim(z) == 0 else np.stack(rows)


def rts_smooth(history, ell: float, sig2: float) -> dict:
    """Rauch-Tung-Striebel smoothing of filtered posteriors ``[(odometer_km, mean, cov), ...]``.

    The smoothed rates are truncated to >= 0 like the filtered ones, and the depth path is the
    last drive's depth plus the rates integrated backwards (trapezoidal), so it never rises.
    Returns ``odometer_km``, ``tread_depth_mm``, ``tread_depth_std_mm``, ``wear_rate_mm_per_1000km``."""
    xs = np.array([h[0] for h in history])
    ms, Ps = [history[-1][1]], [history[-1][2]]
    for k in range(len(history) - 2, -1, -1):
        F, Q = transition((xs[k + 1] - xs[k]) / 1000.0, ell, sig2)
        m, P = history[k][1], history[k][2]
        pred, Ppred = F @ m, F @ P @ F.T + Q
        G = P @ F.T @ np.linalg.pinv(Ppred)
        mk, Pk = truncate_rate(m + G @ (ms[0] - pred), P + G @ (Ps[0] - Ppred) @ G.T)
        ms.insert(0, mk)
        Ps.insert(0, Pk)
    ms, Ps = np.array(ms), np.array(Ps)
    rate = ms @ RATE
    steps = np.diff(xs) / 1000.0 * 0.5 * (rate[:-1] + rate[1:])
    path = ms[-1, D] + np.concatenate([np.cumsum(steps[::-1])[::-1], [0.0]])
    return {"odometer_km": xs, "tread_depth_mm": path, "tread_depth_std_mm": np.sqrt(np.maximum(Ps[:, D, D], 0.0)),
            "wear_rate_mm_per_1000km": rate}


def bias_at(wear_mm, knots_mm, bias_mm) -> np.ndarray:
    """The estimator's common bias [mm] at wear ``wear_mm``: linear between the knots, flat beyond."""
    if not len(knots_mm):
        return np.zeros_like(np.asarray(wear_mm, float))
    return np.interp(np.asarray(wear_mm, float), np.asarray(knots_mm, float), np.asarray(bias_mm, float))


def fit_error_model(error_mm, wear_mm, tyre, std_mm, tyre_std_mm, min_drives: int = 5,
                    min_wear_span_mm: float = 1.0, bin_mm: float = 0.5, iterations: int = 4) -> dict:
    """The drive estimator's error on calibration tyres of known depth, as a common bias curve in
    wear plus a random line per tyre:

        error_jk = g(w_jk) + u_j + beta_j w_jk + e_jk,  (u_j, beta_j) ~ N(mean, Sigma),
        e_jk ~ N(0, sigma_e^2 + max(s_jk^2 - tau^2, 0))

    (s_jk: the drive estimator's std; s^2 - tau^2 its per-revolution part (tau: a float, or per
    drive the tau of the estimator that answered it), which longer drives
    average away; sigma_e: the drive-to-drive part that they do not). g is the residual's mean in
    ``bin_mm`` wear bins (at the bins' mean wear, linear in between), with its mean and linear
    trend removed (those belong to the line's mean); it is fitted alternately with the lines.
    Method of moments: per tyre least squares gives (u_j, beta_j) and its sampling covariance V_j;
    Sigma = cov over tyres minus mean V_j (eigenvalues floored at 0), sigma_e^2 = mean residual
    variance minus the mean per-revolution part. Tyres with fewer than ``min_drives`` drives or a
    wear span below ``min_wear_span_mm`` are skipped.

    Returns the :class:`learn.models.tracker.TrackerConfig` fields ``offset_mean_mm``,
    ``offset_std_mm``, ``slope_mean``, ``slope_std``, ``offset_slope_corr``, ``drive_std_mm``,
    ``bias_wear_mm``, ``bias_mm``, plus ``n_tyres`` and ``n_drives`` used.
    """
    err, wear, tyre, std = (np.asarray(v) for v in (error_mm, wear_mm, tyre, std_mm))
    keep = np.zeros(len(err), bool)
    for t in np.unique(tyre):
        sel = tyre == t
        keep |= sel & (sel.sum() >= min_drives) & (np.ptp(wear[sel]) >= min_wear_span_mm)
    err, wear, tyre, std = err[keep], wear[keep], tyre[keep], std[keep]
    tyres = np.unique(tyre)
    if len(tyres) < 3:
        raise ValueError(f"the tracker's error model needs at least 3 calibration tyres with >= {min_drives} drives "
                         f"over >= {min_wear_span_mm:g} mm of wear, got {len(tyres)}")
    which = np.floor(wear / bin_mm).astype(int)
    bins = np.unique(which)
    knots = np.array([wear[which == b].mean() for b in bins])
    curve = np.zeros(len(bins))

    def lines(target):
        out = []
        for t in tyres:
            sel = tyre == t
            A = np.c_[np.ones(sel.sum()), wear[sel]]
            theta, *_ = np.linalg.lstsq(A, target[sel], rcond=None)
            out.append((sel, A, theta, target[sel] - A @ theta))
        return out

    for _ in range(iterations):
        fits = lines(err - bias_at(wear, knots, curve))
        resid = np.empty(len(err))
        for sel, _, _, r in fits:
            resid[sel] = r
        curve = curve + np.array([resid[which == b].mean() for b in bins])
        trend = np.polyfit(knots, curve, 1, w=np.array([np.sum(which == b) for b in bins], float))
        curve = curve - np.polyval(trend, knots)  # mean and trend belong to the lines
    fits = lines(err - bias_at(wear, knots, curve))
    thetas = np.array([f[2] for f in fits])
    s2 = np.array([float(r @ r) / (len(r) - 2) for *_, r in fits])
    covs = [v * np.linalg.inv(A.T @ A) for v, (_, A, _, _) in zip(s2, fits, strict=True)]
    tau = np.broadcast_to(np.asarray(tyre_std_mm, float), keep.shape)[keep]  # per drive: who answered
    trace = [np.mean(np.maximum(std[sel] ** 2 - tau[sel] ** 2, 0.0)) for sel, *_ in fits]
    sigma = np.cov(thetas.T) - np.mean(covs, axis=0)
    vals, vecs = np.linalg.eigh(0.5 * (sigma + sigma.T))
    sigma = (vecs * np.maximum(vals, 0.0)) @ vecs.T
    sd = np.sqrt(np.maximum(np.diag(sigma), 0.0))
    corr = float(sigma[0, 1] / (sd[0] * sd[1])) if sd[0] > 0 and sd[1] > 0 else 0.0
    return {"offset_mean_mm": float(thetas[:, 0].mean()), "offset_std_mm": float(sd[0]),
            "slope_mean": float(thetas[:, 1].mean()), "slope_std": float(sd[1]),
            "offset_slope_corr": float(np.clip(corr, -0.99, 0.99)),
            "drive_std_mm": float(math.sqrt(max(np.mean(s2) - np.mean(trace), 0.0))),
            "bias_wear_mm": knots.round(6).tolist(), "bias_mm": curve.round(6).tolist(),
            "n_tyres": len(tyres), "n_drives": int(len(err))}
