"""Drive-level tread-depth estimators: one estimate and interval from all revolutions of a drive.

Two estimators share one output: per drive, the tread depth [mm] and its standard deviation.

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

**Learned pooling** (:class:`DriveMeanPool`): a DeepSets model whose per-trace map is the CNN's
trunk (its embedding before the head) and whose drive map is linear: the mean embedding of the
drive, standardised, times ridge coefficients fitted in closed form on drives of many training
tyres (:func:`fit_mean_pool`). Pooling first lets the head see what one trace cannot: the tyre's
nuisances act the same way on every revolution while the operating conditions vary, so the mean
embedding separates them from wear far better than the mean of per-trace estimates. Its standard
deviation is sqrt(tau^2 + a / n) for a drive of n traces, with tau [mm] and a [mm^2] fitted on
validation tyres. A drive whose mean embedding lies farther from the fitting drives' (Mahalanobis)
than 99 % of the validation drives is outside the range that calibration holds for: its standard
deviation is multiplied by that distance ratio, so that its interval widens rather than lies.

:class:`DriveGraph` wraps either with the CNN into one exportable graph: all traces of a drive
(dynamic count) with their pressure and speed in, tread depth and its standard deviation out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd
import torch
from torch import nn

__all__ = ["DriveFusion", "DriveMeanPool", "DriveGraph", "Z90", "RIDGE_ALPHAS", "fuse", "fit_mean_pool",
           "sub_drive_means", "interval_frame"]

#: Two-sided 90 % normal quantile.
Z90 = 1.6448536269514722
#: Ridge penalties tried for the learned pooling's head (on standardised mean embeddings) [-].
RIDGE_ALPHAS = tuple(10.0 ** np.arange(-3.0, 3.5, 0.5))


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

    def fit(self, mean, std, truth, drive_ids) -> DriveFusion:
        """Fit (a, b), c and tau on validation drives: (a, b) by regressing the fused means on the
        truth (the fused mean does not depend on c), c from the per-trace z-scores about the line
        (median of z^2 over its chi^2_1 median, robust to the tyre offsets), tau from the errors'
        excess over their statistical variance."""
        mean, truth, drive_ids = np.asarray(mean, float), np.asarray(truth, float), np.asarray(drive_ids)
        std = np.maximum(np.asarray(std, float), self.min_std_mm)
        fused = fuse(mean, std**2, drive_ids)
        t = pd.Series(truth).groupby(drive_ids).first().loc[fused.index].to_numpy()
        if len(fused) >= 3 and np.ptp(t) > 0:
            self.slope, self.offset_mm = (float(v) for v in np.polyfit(t, fused["mean"].to_numpy(), 1))
            if self.slope <= 0.05:  # no usable trend: keep the identity rather than divide by ~0
                self.slope, self.offset_mm = 1.0, 0.0
        z2 = ((mean - self.offset_mm - self.slope * truth) / std) ** 2
        self.variance_scale = float(np.median(z2) / 0.454936)  # median of chi^2_1
        est = (fused["mean"].to_numpy() - self.offset_mm) / self.slope
        var_stat = self.variance_scale * fused["var_stat"].to_numpy() / self.slope**2
        self.tyre_std_mm = float(math.sqrt(max(float(np.mean((est - t) ** 2 - var_stat)), 0.0)))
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


class DriveMeanPool(nn.Module):
    """Mean of the per-trace embeddings over a drive -> linear head -> tread depth [mm] and its
    standard deviation sqrt(tau^2 + a / n) [mm] (see module doc). Fitted by :func:`fit_mean_pool`.

    Parameters
    ----------
    n_embed : int
        Size of the CNN trunk's embedding.
    """

    def __init__(self, n_embed: int):
        super().__init__()
        for name, size in (("embed_mean", n_embed), ("embed_std", n_embed), ("coef", n_embed)):
            self.register_buffer(name, torch.ones(size) if name == "embed_std" else torch.zeros(size))
        for name in ("intercept_mm", "tyre_var_mm2", "trace_var_mm2"):
            self.register_buffer(name, torch.tensor(0.0))
        # The training range: Mahalanobis distance of a drive's standardised mean embedding from
        # the fitting drives' (precision matrix) and its 99th percentile over validation drives.
        self.register_buffer("range_precision", torch.zeros(n_embed, n_embed))
        self.register_buffer("range_ref", torch.tensor(float("inf")))
        self.ridge_alpha = float("nan")

    def forward(self, embed, mask=None):
        """Embeddings (D, N, E) (mask (D, N) True for real traces) -> (tread depth [mm] (D,),
        its standard deviation [mm] (D,))."""
        if mask is None:
            n = torch.ones_like(embed[..., 0]).sum(dim=1)  # a tensor, so that export keeps N dynamic
            return self.head(embed.mean(dim=1), n)
        w = mask.to(embed.dtype)
        n = w.sum(dim=1)
        return self.head((embed * w.unsqueeze(-1)).sum(dim=1) / n.unsqueeze(-1), n)

    predict_mm = forward

    def head(self, pooled, n):
        """Mean embeddings (D, E) of drives of n (D,) traces -> (tread depth [mm], its std [mm]).

        Outside the training range (``range_ratio`` > 1) the standard deviation is multiplied by
        the ratio: the calibration of tau and a holds only inside it (a conservative choice, not
        a fitted widening)."""
        z = (pooled - self.embed_mean) / self.embed_std
        sd = torch.sqrt(self.tyre_var_mm2 + self.trace_var_mm2 / n)
        return z @ self.coef + self.intercept_mm, sd * torch.clamp(self._ratio(z), min=1.0)

    def _ratio(self, z):
        return torch.sqrt(((z @ self.range_precision) * z).sum(dim=-1).clamp(min=0.0)) / self.range_ref

    def predict(self, embed, drive_ids) -> pd.DataFrame:
        """Per-trace embeddings (n, E) of any number of drives -> the frame of :func:`interval_frame`
        plus ``range_ratio`` per drive (the same numbers as ``forward`` per drive)."""
        pooled = pd.DataFrame(np.asarray(embed, np.float32)).groupby(np.asarray(drive_ids), sort=True)
        means, n = pooled.mean(), pooled.size().to_numpy()
        z = torch.tensor(means.to_numpy(np.float32))
        with torch.no_grad():
            m, sd = self.head(z, torch.tensor(n.astype(np.float32)))
            ratio = self.range_ratio(z).numpy()
        return interval_frame(means.index, m.numpy(), sd.numpy(), n).assign(range_ratio=ratio)

    def range_ratio(self, pooled):
        """Distance of mean embeddings (D, E) from the fitting drives over its validation 99th
        percentile (D,) [-]: above 1 a drive lies outside the range the interval is calibrated on."""
        return self._ratio((pooled - self.embed_mean) / self.embed_std)

    def as_dict(self) -> dict:
        return {"ridge_alpha": self.ridge_alpha, "tyre_std_mm": math.sqrt(float(self.tyre_var_mm2)),
                "trace_std_mm": math.sqrt(float(self.trace_var_mm2)), "range_ref": float(self.range_ref)}


def fit_mean_pool(embed, truth, drive_ids, tyre_ids, val, *, seed: int,
                  alphas=RIDGE_ALPHAS, n_sub: int = 4) -> DriveMeanPool:
    """Fit a :class:`DriveMeanPool` on per-trace embeddings (n, E) of training drives.

    The ridge head is fitted on the drives of the tyres where ``val`` is False (whole drives and
    random sub-drives), its alpha chosen by 5-fold cross-validation grouped by tyre; tau and a are
    fitted on the drives where ``val`` is True (non-negative least squares of the squared errors
    of their sub-drive means on 1 and 1/n). The training range is the Ledoit-Wolf covariance of
    the fitting drives' whole-drive means, its reference distance the 99th percentile over the
    validation drives (:meth:`DriveMeanPool.range_ratio`).
    """
    from scipy.optimize import nnls
    from sklearn.covariance import LedoitWolf
    from sklearn.linear_model import Ridge
    from sklearn.model_selection import GroupKFold

    rng = np.random.default_rng(seed)
    truth, drive_ids, tyre_ids, val = (np.asarray(v) for v in (truth, drive_ids, tyre_ids, val))
    drive_truth = pd.Series(truth.astype(float)).groupby(drive_ids).first()
    drive_tyre = pd.Series(tyre_ids).groupby(drive_ids).first()
    X, who, n_fit = sub_drive_means(embed[~val], drive_ids[~val], rng=rng, n_sub=n_sub)
    whole = n_fit == pd.Series(n_fit).groupby(who).transform("max").to_numpy()
    y, groups = drive_truth.loc[who].to_numpy(), drive_tyre.loc[who].to_numpy()
    mu, sd = X.mean(0), X.std(0) + 1e-9
    Z = (X - mu) / sd
    folds = list(GroupKFold(n_splits=min(5, len(np.unique(groups)))).split(Z, y, groups))
    cv = [np.mean([np.mean((Ridge(alpha=a).fit(Z[tr], y[tr]).predict(Z[te]) - y[te]) ** 2) for tr, te in folds])
          for a in alphas]
    alpha = float(alphas[int(np.argmin(cv))])
    head = Ridge(alpha=alpha).fit(Z, y)
    pool = DriveMeanPool(X.shape[1])
    pool.ridge_alpha = alpha
    with torch.no_grad():
        for name, value in (("embed_mean", mu), ("embed_std", sd), ("coef", head.coef_)):
            getattr(pool, name).copy_(torch.from_numpy(np.asarray(value, np.float32)))
        pool.intercept_mm.fill_(float(head.intercept_))
        Xv, who_v, n_v = sub_drive_means(embed[val], drive_ids[val], rng=rng, n_sub=2 * n_sub)
        err2 = (head.predict((Xv - mu) / sd) - drive_truth.loc[who_v].to_numpy()) ** 2
        (tau2, a), _ = nnls(np.c_[np.ones(len(n_v)), 1.0 / n_v], err2)
        pool.tyre_var_mm2.fill_(float(tau2))
        pool.trace_var_mm2.fill_(float(a))
        precision = LedoitWolf(assume_centered=True).fit(Z[whole]).precision_
        zv = (Xv[n_v == pd.Series(n_v).groupby(who_v).transform("max").to_numpy()] - mu) / sd
        pool.range_precision.copy_(torch.from_numpy(precision.astype(np.float32)))
        pool.range_ref.fill_(float(np.percentile(np.sqrt(np.einsum("ij,jk,ik->i", zv, precision, zv)), 99)))
    return pool.eval()


class DriveGraph(nn.Module):
    """One drive's traces (N, K) [-], pressure (N,) [kPa], speed (N,) [km/h] -> tread depth [mm]
    and its standard deviation [mm] (each shape (1,)), for export.

    ``pooling`` is a :class:`DriveFusion` (needs a Gaussian-NLL CNN) or a :class:`DriveMeanPool`.
    """

    def __init__(self, cnn, pooling):
        super().__init__()
        self.cnn = cnn
        if isinstance(pooling, DriveFusion):
            self.kind = "fusion"
            for name, value in (("variance_scale", pooling.variance_scale), ("tyre_var", pooling.tyre_std_mm**2),
                                ("min_std", pooling.min_std_mm), ("offset", pooling.offset_mm),
                                ("slope", pooling.slope)):
                self.register_buffer(name, torch.tensor(float(value)))
            self.pool = None
        else:
            self.kind = "learned"
            self.pool = pooling

    def forward(self, strain, pressure_kPa, speed_kmh):
        if self.pool is None:
            mean, std = self.cnn.predict_physical(strain, pressure_kPa, speed_kmh)
            var = self.variance_scale * torch.clamp(std[:, 0], min=self.min_std) ** 2
            w = 1.0 / var
            m = ((w * mean[:, 0]).sum() / w.sum() - self.offset) / self.slope
            sd = torch.sqrt(1.0 / (w.sum() * self.slope**2) + self.tyre_var)
            return m.reshape(1), sd.reshape(1)
        return self.pool(self.cnn.embed(strain, pressure_kPa, speed_kmh).unsqueeze(0))
