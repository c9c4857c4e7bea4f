"""Drive-level tread-depth estimators: one estimate and interval from all revolutions of a drive.

Every estimator gives, per drive, the tread depth [mm] and its standard deviation; the report
and the runtime turn them into a physical estimate and 90 % interval (:func:`physical_interval`:
the Gaussian on the tyre's range 0 .. new depth, so that nothing impossible is ever reported).

**Fusion** (:class:`DriveFusion`) of per-trace estimates m_i with predictive standard deviations
s_i (the CNN's Gaussian-NLL head). A per-trace estimator trained with a squared or Gaussian loss
returns something close to a posterior mean, shrunk towards the middle of its training range
(more so the less one trace says), and the per-trace errors of one tyre are not independent: the
tyre's own nuisances (stiffness spread, footprint shape, the installed gauge's gain and offset)
are the same in every revolution. The error model is

    m_i = a + b t + u + e_i,   e_i ~ N(0, c s_i^2),   u ~ N(0, (b tau)^2)   (u: one value per tyre)

with the shrinkage line (a, b), the variance calibration c of the head and the tyre-level error
tau [mm] fitted on validation drives of the training wear levels. The fused estimate inverts the
line after the inverse-variance mean, and its variance keeps the tyre term, which no number of
revolutions averages away:

    t_hat = (m - a) / b,   m = sum(m_i / v_i) / sum(1 / v_i),   v_i = c s_i^2,
    var(t_hat) = 1 / (b^2 sum(1 / v_i)) + tau^2.

Each per-trace estimate is calibrated for its own operating conditions (the CNN is trained over
the whole operating envelope), so the fusion does not depend on which car made the drive: it is
the robust estimator, and the fallback of the others. The strata pooling
(:mod:`learn.models.drive_strata`) and the mean-embedding pooling (:mod:`learn.models.drive_pool`)
build on it; :mod:`learn.models.drive_graph` wraps them with the CNN into one exportable graph.
"""


from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd

__all__ = ["DriveFusion", "Z90", "RIDGE_ALPHAS", "small_sample_scale", "fuse", "sub_drive_means", "interval_frame",
           "physical_interval"]

#: Two-sided 90 % normal quantile.
Z90 = 1.6448536269514722
#: Ridge penalties tried for the pooling heads (on standardised drive features) [-].
RIDGE_ALPHAS = tuple(10.0 ** np.arange(-3.0, 3.5, 0.5))


def small_sample_scale(n_tyres: int, n_fitted: int = 0) -> float:
    """Factor on a predictive standard deviation calibrated on ``n_tyres`` tyres (``n_fitted`` mean
    parameters fitted on the same ones): t_0.95(n_tyres - n_fitted) / z_0.95, so that the 90 %
    interval mean +- Z90 sd is Student's. A spread estimated from a few tyres is itself uncertain:
    1.005 at 200 tyres, 1.05 at 20, 1.10 at 10 (1.13 with a fitted line), 3.8 with one degree of freedom."""
    from scipy.stats import t

    return float(t.ppf(0.95, max(int(n_tyres) - int(n_fitted), 1)) / Z90)


def fuse(mean, var, drive_ids):
    """Inverse-variance mean and its statistical variance per drive.

    Returns a frame indexed by drive id with ``mean``, ``var_stat`` and ``n_traces``.
    """
    frame = pd.DataFrame({"d": np.asarray(drive_ids), "w": 1.0 / np.asarray(var, float),
                          "wm": np.asarray(mean, float) / np.asarray(var, float)})
    g = frame.groupby("d", sort=True)
    out = pd.DataFrame({"sum_w": g["w"].sum(), "sum_wm": g["wm"].sum(), "n_traces": g.size()})
    return pd.DataFrame({"mean": out["sum_wm"] / out["sum_w"], "var_stat": 1.0 / out["sum_w"],
                         "n_traces": out["n_traces"]})


def interval_frame(drive_id, mean, sd, n) -> pd.DataFrame:
    """Per drive: ``drive_id``, ``tread_depth_mm``, its std, the 90 % ``lo`` / ``hi`` [mm], ``n_traces``."""
    mean, sd = np.asarray(mean, float), np.asarray(sd, float)
    return pd.DataFrame({"drive_id": np.asarray(drive_id), "tread_depth_mm": mean, "tread_depth_std_mm": sd,
                         "tread_depth_lo_mm": mean - Z90 * sd, "tread_depth_hi_mm": mean + Z90 * sd,
                         "n_traces": np.asarray(n, np.int64)})


@dataclass
class DriveFusion:
    """Calibrated inverse-variance fusion with a tyre-level error term (see module doc).

    Attributes
    ----------
    variance_scale : float
        c: the factor on the head's per-trace variance [-].
    tyre_std_mm : float
        tau: the tyre-level error of the fused estimate [mm].
    min_std_mm : float
        Floor on per-trace standard deviations [mm] (a head that is over-confident on one trace
        must not dominate a drive).
    offset_mm, slope : float
        a [mm] and b [-]: the per-trace estimates' shrinkage line, mean of m_i = a + b t.
    """

    variance_scale: float = 1.0
    tyre_std_mm: float = 0.0
    min_std_mm: float = 0.05
    offset_mm: float = 0.0
    slope: float = 1.0

    def fit(self, mean, std, truth, drive_ids, tyre_ids=None) -> DriveFusion:
        """Fit (a, b), c and tau on validation drives: (a, b) by regressing the fused means on the
        truth (the fused mean does not depend on c; only with three depths or more), c from the
        per-trace z-scores about the line (median of z^2 over its chi^2_1 median, robust to the
        tyre offsets), tau from the errors' excess over their statistical variance, with the
        degrees of freedom the line took. Both then carry :func:`small_sample_scale` of the
        calibration's tyres (``tyre_ids``; default: one per drive), so that a few tyres give wide
        intervals rather than confident wrong ones."""
        mean, truth, drive_ids = np.asarray(mean, float), np.asarray(truth, float), np.asarray(drive_ids)
        std = np.maximum(np.asarray(std, float), self.min_std_mm)
        fused = fuse(mean, std**2, drive_ids)
        t = pd.Series(truth).groupby(drive_ids).first().loc[fused.index].to_numpy()
        n_tyres = len(np.unique(np.asarray(drive_ids if tyre_ids is None else tyre_ids)))
        line = 0
        if np.unique(t).size >= 3:  # two depths give a line through two means: no error left to see
            self.slope, self.offset_mm = (float(v) for v in np.polyfit(t, fused["mean"].to_numpy(), 1))
            line = 2
            if self.slope <= 0.05:  # no usable trend: keep the identity rather than divide by ~0
                self.slope, self.offset_mm, line = 1.0, 0.0, 0
        z2 = ((mean - self.offset_mm - self.slope * truth) / std) ** 2
        self.variance_scale = float(np.median(z2) / 0.454936)  # median of chi^2_1
        est = (fused["mean"].to_numpy() - self.offset_mm) / self.slope
        var_stat = self.variance_scale * fused["var_stat"].to_numpy() / self.slope**2
        dof = n_tyres / max(n_tyres - line, 1)  # residuals about a fitted line understate the error
        tau2 = max(float(np.mean((est - t) ** 2 - var_stat)) * dof, 0.0)
        scale = small_sample_scale(n_tyres, line)
        self.variance_scale *= scale**2
        self.tyre_std_mm = float(math.sqrt(tau2)) * scale
        return self

    def predict(self, mean, std, drive_ids) -> pd.DataFrame:
        """Per drive: ``tread_depth_mm``, ``tread_depth_std_mm``, 90 % ``lo`` / ``hi``, ``n_traces``."""
        std = np.maximum(np.asarray(std, float), self.min_std_mm)
        fused = fuse(mean, self.variance_scale * std**2, drive_ids)
        est = (fused["mean"] - self.offset_mm) / self.slope
        sd = np.sqrt(fused["var_stat"] / self.slope**2 + self.tyre_std_mm**2)
        return interval_frame(fused.index, est, sd, fused["n_traces"])

    def as_dict(self) -> dict:
        return {"variance_scale": self.variance_scale, "tyre_std_mm": self.tyre_std_mm,
                "min_std_mm": self.min_std_mm, "offset_mm": self.offset_mm, "slope": self.slope}


def sub_drive_means(embed, drive_ids, *, rng, n_sub: int = 4, min_traces: int = 10):
    """Mean embedding of every drive and of ``n_sub`` random sub-drives of it (sizes log-uniform
    between ``min_traces`` and the drive's length), so that a head fitted on them has seen the
    noise of short drives: (means (M, E), drive id (M,), traces per mean (M,))."""
    embed, drive_ids = np.asarray(embed, np.float64), np.asarray(drive_ids)
    order = np.argsort(drive_ids, kind="stable")
    ids, start, count = np.unique(drive_ids[order], return_index=True, return_counts=True)
    means, who, sizes = [], [], []
    for d, s, c in zip(ids, start, count, strict=True):
        csum = np.cumsum(embed[rng.permutation(order[s:s + c])], axis=0)
        lo = math.log(min(min_traces, c))
        for n in {int(c), *np.round(np.exp(rng.uniform(lo, math.log(c), n_sub))).astype(int).tolist()}:
            means.append(csum[n - 1] / n)
            who.append(d)
            sizes.append(n)
    return np.asarray(means), np.asarray(who), np.asarray(sizes)




def physical_interval(mean, sd, new_depth_mm, level: float = 0.9):
    """(estimate, lower, upper) [mm]: a drive's Gaussian N(mean, sd^2) on the tyre's range [0, new depth].

    The range is a uniform prior (a tread is never deeper than new nor below zero), so the
    posterior is the Gaussian truncated to it. The estimate is its most probable depth, the mean
    clipped to the range (inside the range: the estimator's own mean), and the interval its
    highest-density ``level`` interval: the shortest one holding that share of the truncated mass,
    the Gaussian's own +-1.645 sd far from the ends and one-sided at an end, so that a new or a
    fully worn tyre is covered as often as any other.
    """
    from scipy.special import ndtr
    from scipy.stats import truncnorm

    m, s = np.broadcast_arrays(np.asarray(mean, float), np.maximum(np.asarray(sd, float), 1e-9))
    m, s, top = m.astype(float).copy(), s.astype(float).copy(), float(new_depth_mm)
    a, b = -m / s, (top - m) / s
    lo, hi = np.empty_like(m), np.empty_like(m)
    below, above = m <= 0, m >= top
    inside = ~(below | above)
    if below.any():  # the mode at 0: [0, the level quantile]
        lo[below] = 0.0
        hi[below] = truncnorm.ppf(level, a[below], b[below], loc=m[below], scale=s[below])
    if above.any():  # the mode at the new depth
        hi[above] = top
        lo[above] = truncnorm.ppf(1 - level, a[above], b[above], loc=m[above], scale=s[above])
    if inside.any():  # |x - mean| <= r within the range, r by bisection on the truncated mass
        mi, si = m[inside], s[inside]
        target = level * (ndtr(b[inside]) - ndtr(a[inside]))
        r_lo, r_hi = np.zeros_like(mi), np.minimum(np.maximum(mi, top - mi), 10 * si)
        for _ in range(60):
            r = 0.5 * (r_lo + r_hi)
            mass = ndtr(np.minimum(top - mi, r) / si) - ndtr(np.maximum(-mi, -r) / si)
            r_hi, r_lo = np.where(mass >= target, r, r_hi), np.where(mass >= target, r_lo, r)
        lo[inside], hi[inside] = np.maximum(0.0, mi - r_hi), np.minimum(top, mi + r_hi)
    return np.clip(m, 0.0, top), np.clip(lo, 0.0, top), np.clip(hi, 0.0, top)
