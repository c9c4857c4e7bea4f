"""Strata pooling: a drive's per-trace estimates within operating-condition strata -> a ridge head.

Why strata. A drive of another car, payload or wheel is a different *mix* of operating conditions
(load, traction or braking, speed): a pooled representation that averages over the whole drive
(the mean embedding of :mod:`learn.models.drive_pool`) moves with the mix, and a head fitted on one
mix extrapolates. The conditional mean of what a trace says, *given* its conditions, does not
depend on how many traces of each condition a drive happens to have. So the drive is described by
conditional means, within strata of the traction ratio F_x / F_z (the one condition that changes
most between cars and wheels: a driven wheel pulls, an undriven one only brakes):

    for each stratum s:  mean depth estimate m_s,  mean load estimate L_s [kN],  present_s

(a stratum without traces takes the drive's overall means, ``present_s = 0``). With every stratum
present the features, and so the estimate, do not change when the traces of one condition are
repeated or dropped in part: only the conditions a drive covers matter, not how often. The traction ratio
of a trace is read from the CNN's embedding by a linear map fitted on the fitting drives' labels
(it needs no sensor the car does not have). A ridge head on the standardised features gives the
tread depth [mm]: the differences between strata tell the tyre's nuisances (its gauge gain,
stiffness, footprint) from its wear, as the mean embedding does for one car, but for any mix.

Honest by construction: the ridge penalty and the interval are fitted across vehicle classes
(grouped cross-validation, one fold per class of the fitting drives), so that tau and a in
sd = sqrt(tau^2 + a / n) are those of a car class the head has not seen. A drive whose features lie
farther (Mahalanobis, Ledoit-Wolf covariance of the fitting drives) than 99 % of the validation
drives is outside the fitted envelope (``range_ratio`` > 1): the exported graph then falls back to
the fusion (:class:`learn.models.drive.DriveFusion`) and says so (``in_range`` false).
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import torch
from torch import nn

from .drive import RIDGE_ALPHAS, interval_frame, small_sample_scale

__all__ = ["StrataPool", "TRACTION_EDGES", "strata_features", "fit_strata_pool"]

#: Strata of the traction ratio F_x / F_z [-], hard braking .. hard traction: bin edges.
TRACTION_EDGES = (-0.1, -0.05, -0.02, -0.005, 0.01, 0.03, 0.06)


def strata_features(depth_mm, load_N, traction, drive_ids, edges=TRACTION_EDGES):
    """Per drive (sorted ids): the features of the module doc, (ids (D,), X (D, 3 S), n (D,)).

    ``depth_mm``, ``load_N`` and ``traction`` are per trace (the CNN's estimates and the traction
    readout), ``drive_ids`` the drive of each trace.
    """
    depth, load = np.asarray(depth_mm, float), np.asarray(load_N, float) / 1e3
    ids, d = np.unique(np.asarray(drive_ids), return_inverse=True)
    s = np.searchsorted(np.asarray(edges, float), np.asarray(traction, float), side="right")
    n_s = len(edges) + 1
    count = np.zeros((len(ids), n_s))
    sums = np.zeros((2, len(ids), n_s))
    np.add.at(count, (d, s), 1.0)
    for k, v in enumerate((depth, load)):
        np.add.at(sums[k], (d, s), v)
    n = count.sum(1)
    overall = sums.sum(2) / n  # (2, D)
    present = count > 0
    means = np.where(present, sums / np.maximum(count, 1.0), overall[:, :, None])
    return ids, np.hstack([means[0], means[1], present.astype(float)]), n


class StrataPool(nn.Module):
    """The strata pooling of the module doc for export (one or more drives, padded); fitted by
    :func:`fit_strata_pool`. ``forward(depth (D, N), load (D, N), embed (D, N, E), mask)`` ->
    (tread depth [mm] (D,), its standard deviation [mm] (D,), range ratio (D,)).

    Parameters
    ----------
    n_embed : int
        Size of the CNN trunk's embedding.
    edges : tuple of float
        Traction-ratio strata edges [-].
    """

    def __init__(self, n_embed: int, edges=TRACTION_EDGES):
        super().__init__()
        n_feat = 3 * (len(edges) + 1)
        self.register_buffer("edges", torch.tensor(edges, dtype=torch.float32))
        self.register_buffer("readout", torch.zeros(n_embed))
        for name in ("readout_bias", "intercept_mm", "tyre_var_mm2", "trace_var_mm2"):
            self.register_buffer(name, torch.tensor(0.0))
        self.register_buffer("feat_mean", torch.zeros(n_feat))
        self.register_buffer("feat_std", torch.ones(n_feat))
        self.register_buffer("coef", torch.zeros(n_feat))
        self.register_buffer("range_precision", torch.zeros(n_feat, n_feat))
        self.register_buffer("range_ref", torch.tensor(float("inf")))
        self.ridge_alpha = float("nan")

    def traction(self, embed):
        """Traction ratio F_x / F_z [-] of each trace from its embedding (..., E) -> (...)."""
        return embed @ self.readout + self.readout_bias

    def features(self, depth, load, embed, mask=None):
        """The (D, F) features of drives (D, N) (the torch twin of :func:`strata_features`)."""
        w = torch.ones_like(depth) if mask is None else mask.to(depth.dtype)
        s = (self.traction(embed).unsqueeze(-1) >= self.edges).to(depth.dtype).sum(-1)  # stratum index
        onehot = (s.unsqueeze(-1) == torch.arange(self.edges.numel() + 1, dtype=depth.dtype)).to(depth.dtype)
        onehot = onehot * w.unsqueeze(-1)
        count = onehot.sum(1)                                      # (D, S)
        n = w.sum(1)
        cols = []
        for v in (depth, load / 1e3):
            total = (v * w).sum(1)
            sums = (onehot * v.unsqueeze(-1)).sum(1)
            cols.append(torch.where(count > 0, sums / count.clamp(min=1.0), (total / n).unsqueeze(-1)))
        return torch.cat([*cols, (count > 0).to(depth.dtype)], dim=1), n

    def head(self, feats, n):
        """Features (D, F) of drives of n (D,) traces -> (tread depth [mm], its std [mm], range ratio)."""
        z = (feats - self.feat_mean) / self.feat_std
        sd = torch.sqrt(self.tyre_var_mm2 + self.trace_var_mm2 / n)
        ratio = torch.sqrt(((z @ self.range_precision) * z).sum(dim=-1).clamp(min=0.0)) / self.range_ref
        return z @ self.coef + self.intercept_mm, sd, ratio

    def forward(self, depth, load, embed, mask=None):
        return self.head(*self.features(depth, load, embed, mask))

    def predict(self, depth_mm, load_N, embed, drive_ids) -> pd.DataFrame:
        """Per-trace outputs of any number of drives -> the frame of :func:`interval_frame` plus
        ``range_ratio`` per drive (the same numbers as ``forward`` per drive)."""
        with torch.no_grad():
            traction = self.traction(torch.as_tensor(np.asarray(embed, np.float32))).numpy()
        ids, X, n = strata_features(depth_mm, load_N, traction, drive_ids, self.edges.numpy())
        with torch.no_grad():
            m, sd, ratio = self.head(torch.from_numpy(X.astype(np.float32)), torch.from_numpy(n.astype(np.float32)))
        return interval_frame(ids, m.numpy(), sd.numpy(), n).assign(range_ratio=ratio.numpy())

    def as_dict(self) -> dict:
        return {"ridge_alpha": self.ridge_alpha, "tyre_std_mm": math.sqrt(float(self.tyre_var_mm2)),
                "trace_std_mm": math.sqrt(float(self.trace_var_mm2)), "range_ref": float(self.range_ref),
                "traction_edges": [float(e) for e in self.edges]}


def _sub_drives(drive_ids, rng, n_sub: int, min_traces: int = 10):
    """Rows and ids of every drive and of ``n_sub`` random sub-drives of it (sizes log-uniform
    between ``min_traces`` and its length): (rows, sub-drive id of each row, parent drive id per sub-drive)."""
    drive_ids = np.asarray(drive_ids)
    order = np.argsort(drive_ids, kind="stable")
    ids, start, count = np.unique(drive_ids[order], return_index=True, return_counts=True)
    rows, sub, parent = [], [], []
    for d, s, c in zip(ids, start, count, strict=True):
        members = order[s:s + c]
        sizes = {int(c), *np.round(np.exp(rng.uniform(math.log(min(min_traces, c)), math.log(c), n_sub))).astype(int)}
        for size in sorted(sizes):
            rows.append(rng.permutation(members)[:size])
            sub.append(np.full(size, len(parent)))
            parent.append(d)
    return np.concatenate(rows), np.concatenate(sub), np.asarray(parent)


def fit_strata_pool(depth_mm, load_N, embed, traction_true, truth, drive_ids, tyre_ids, class_ids, val, *,
                    seed: int, alphas=RIDGE_ALPHAS, n_sub: int = 4) -> StrataPool:
    """Fit a :class:`StrataPool` on the per-trace outputs of fitting drives (module doc).

    ``traction_true`` is the labelled F_x / F_z of each trace (fits the readout), ``class_ids`` the
    vehicle class of each trace (the cross-validation groups; one class: groups by tyre). The head
    is fitted on the drives where ``val`` is False (whole drives and sub-drives), the range reference
    on the drives where it is True.
    """
    from scipy.optimize import nnls
    from sklearn.covariance import LedoitWolf
    from sklearn.linear_model import Ridge, RidgeCV
    from sklearn.model_selection import GroupKFold

    rng = np.random.default_rng(seed)
    embed = np.asarray(embed, np.float64)
    depth_mm, load_N, truth = (np.asarray(v, float) for v in (depth_mm, load_N, truth))
    drive_ids, tyre_ids, class_ids, val = (np.asarray(v) for v in (drive_ids, tyre_ids, class_ids, val))
    pool = StrataPool(embed.shape[1])
    mu, sd = embed[~val].mean(0), embed[~val].std(0) + 1e-9
    readout = RidgeCV(alphas=np.logspace(-1, 3, 9)).fit((embed[~val] - mu) / sd, np.asarray(traction_true)[~val])
    w = readout.coef_ / sd
    traction = embed @ w + (readout.intercept_ - mu @ w)
    fit = np.flatnonzero(~val)
    rows, sub, parent = _sub_drives(drive_ids[fit], rng, n_sub)
    rows = fit[rows]
    _, X, n = strata_features(depth_mm[rows], load_N[rows], traction[rows], sub, pool.edges.numpy())
    first = pd.DataFrame({"d": drive_ids, "t": truth, "tyre": tyre_ids, "c": class_ids}).groupby("d").first()
    y, groups = first.loc[parent, "t"].to_numpy(), first.loc[parent, "c"].to_numpy()
    if len(np.unique(groups)) < 3:
        groups = first.loc[parent, "tyre"].to_numpy()
    f_mu, f_sd = X.mean(0), X.std(0) + 1e-9
    Z = (X - f_mu) / f_sd
    folds = list(GroupKFold(n_splits=min(5, len(np.unique(groups)))).split(Z, y, groups))
    oof = {}
    for a in alphas:
        pred = np.empty_like(y)
        for tr, te in folds:
            pred[te] = Ridge(alpha=a).fit(Z[tr], y[tr]).predict(Z[te])
        oof[a] = pred
    alpha = min(alphas, key=lambda a: np.mean((oof[a] - y) ** 2))
    head = Ridge(alpha=alpha).fit(Z, y)
    (tau2, a_n), _ = nnls(np.c_[np.ones(len(n)), 1.0 / n], (oof[alpha] - y) ** 2)
    scale2 = small_sample_scale(len(np.unique(tyre_ids[~val]))) ** 2  # out-of-fold errors of these tyres
    tau2, a_n = tau2 * scale2, a_n * scale2
    whole = n == pd.Series(n).groupby(parent).transform("max").to_numpy()
    precision = LedoitWolf(assume_centered=True).fit(Z[whole]).precision_
    _, Xv, _ = strata_features(depth_mm[val], load_N[val], traction[val], drive_ids[val], pool.edges.numpy())
    zv = (Xv - f_mu) / f_sd
    ref = np.percentile(np.sqrt(np.einsum("ij,jk,ik->i", zv, precision, zv)), 99) if len(zv) else np.inf
    pool.ridge_alpha = float(alpha)
    with torch.no_grad():
        for name, value in (("readout", w), ("feat_mean", f_mu), ("feat_std", f_sd), ("coef", head.coef_),
                            ("range_precision", precision)):
            getattr(pool, name).copy_(torch.from_numpy(np.asarray(value, np.float32)))
        for name, value in (("readout_bias", readout.intercept_ - mu @ w), ("intercept_mm", head.intercept_),
                            ("tyre_var_mm2", tau2), ("trace_var_mm2", a_n), ("range_ref", ref)):
            getattr(pool, name).fill_(float(value))
    return pool.eval()
