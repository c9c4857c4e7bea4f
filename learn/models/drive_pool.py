"""Mean-embedding pooling: the drive's mean CNN embedding -> a ridge head (the first learned drive model).

A DeepSets model whose per-trace map is the CNN's trunk (its embedding before the head) and whose
drive map is linear: the mean embedding of the drive, standardised, times ridge coefficients fitted
in closed form on drives of many training tyres (:func:`fit_mean_pool`). Its standard deviation is
sqrt(tau^2 + a / n) for a drive of n traces, with tau [mm] and a [mm^2] fitted on validation tyres.
A drive whose mean embedding lies farther from the fitting drives' (Mahalanobis) than 99 % of the
validation drives is outside the range that calibration holds for: its standard deviation is
multiplied by that distance ratio.

It holds for the one car and wheel its fitting drives came from, and fails on another: the mean
embedding moves with the operating mix (load, slip, the driven axle) along directions the fit never
saw, and a linear head extrapolates them (docs/learning.md). It is kept as the reference that the
report compares the strata pooling (:mod:`learn.models.drive_strata`) with, never chosen.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import torch
from torch import nn

from .drive import RIDGE_ALPHAS, interval_frame, small_sample_scale, sub_drive_means

__all__ = ["DriveMeanPool", "fit_mean_pool"]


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
        scale2 = small_sample_scale(len(np.unique(tyre_ids[val]))) ** 2  # calibrated on these tyres
        pool.tyre_var_mm2.fill_(float(tau2) * scale2)
        pool.trace_var_mm2.fill_(float(a) * scale2)
        precision = LedoitWolf(assume_centered=True).fit(Z[whole]).precision_
        zv = (Xv[n_v == pd.Series(n_v).groupby(who_v).transform("max").to_numpy()] - mu) / sd
        pool.range_precision.copy_(torch.from_numpy(precision.astype(np.float32)))
        pool.range_ref.fill_(float(np.percentile(np.sqrt(np.einsum("ij,jk,ik->i", zv, precision, zv)), 99)))
    return pool.eval()
