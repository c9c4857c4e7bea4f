"""Drive-level tread-depth estimators: one estimate and interval from all revolutions of a drive.

Two estimators share one output: per drive, the tread depth [mm] and its standard deviation.

**Fusion** (:class:`DriveFusion`) of per-trace estimates m_i with predictive standard deviations
s_i (the CNN's Gaussian-NLL head). The per-trace errors of one tyre are not independent: the
tyre's own nuisances (stiffness spread, footprint shape, the installed gauge's gain and offset)
are the same in every revolution. The error model is

    m_i = t + b + e_i,   e_i ~ N(0, c s_i^2),   b ~ N(0, tau^2)   (b: one value per tyre)

with c (variance calibration of the head) and tau (tyre-level error) fitted on validation
drives of the training wear levels. The fused estimate is the inverse-variance mean, and its
variance keeps the tyre term, which no number of revolutions averages away:

    m = sum(m_i / v_i) / sum(1 / v_i),   var(m) = 1 / sum(1 / v_i) + tau^2,   v_i = c s_i^2.

**Learned pooling** (:class:`DriveSetNet`): the CNN trunk's per-trace embedding, attention-pooled
over the drive (a DeepSets model with learned weights), then a head giving the mean and the
log-variance; trained with a Gaussian NLL on random sub-drives of training-level drives.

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

__all__ = ["DriveFusion", "DriveSetNet", "DriveGraph", "Z90", "fuse"]

#: Two-sided 90 % normal quantile.
Z90 = 1.6448536269514722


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


@dataclass
class DriveFusion:
    """Calibrated inverse-variance fusion with a tyre-level error term (see module doc).

    Attributes
    ----------
    variance_scale : float
        c: the factor on the head's per-trace variance [-].
    tyre_std_mm : float
        tau: the tyre-level error [mm].
    min_std_mm : float
        Floor on per-trace standard deviations [mm] (a head that is over-confident on one trace
        must not dominate a drive).
    """

    variance_scale: float = 1.0
    tyre_std_mm: float = 0.0
    min_std_mm: float = 0.05

    def fit(self, mean, std, truth, drive_ids) -> DriveFusion:
        """Fit c and tau on validation drives: c from the per-trace z-scores (median of z^2
        over its chi^2_1 median, robust to the tyre offsets), tau from the fused errors'
        excess over their statistical variance."""
        std = np.maximum(np.asarray(std, float), self.min_std_mm)
        z2 = ((np.asarray(mean, float) - np.asarray(truth, float)) / std) ** 2
        self.variance_scale = float(np.median(z2) / 0.454936)  # median of chi^2_1
        fused = fuse(mean, self.variance_scale * std**2, drive_ids)
        t = pd.Series(np.asarray(truth, float)).groupby(np.asarray(drive_ids)).first().loc[fused.index]
        excess = (fused["mean"] - t) ** 2 - fused["var_stat"]
        self.tyre_std_mm = float(math.sqrt(max(float(excess.mean()), 0.0)))
        return self

    def predict(self, mean, std, drive_ids) -> pd.DataFrame:
        """Per drive: ``tread_depth_mm``, ``tread_depth_std_mm``, 90 % ``lo`` / ``hi``, ``n_traces``."""
        std = np.maximum(np.asarray(std, float), self.min_std_mm)
        fused = fuse(mean, self.variance_scale * std**2, drive_ids)
        sd = np.sqrt(fused["var_stat"] + self.tyre_std_mm**2)
        return pd.DataFrame({"drive_id": fused.index, "tread_depth_mm": fused["mean"].to_numpy(),
                             "tread_depth_std_mm": sd.to_numpy(),
                             "tread_depth_lo_mm": (fused["mean"] - Z90 * sd).to_numpy(),
                             "tread_depth_hi_mm": (fused["mean"] + Z90 * sd).to_numpy(),
                             "n_traces": fused["n_traces"].to_numpy()})

    def as_dict(self) -> dict:
        return {"variance_scale": self.variance_scale, "tyre_std_mm": self.tyre_std_mm,
                "min_std_mm": self.min_std_mm}


class DriveSetNet(nn.Module):
    """Attention pooling of per-trace embeddings over a drive -> (mean [mm], log-variance).

    Parameters
    ----------
    n_embed : int
        Size of the CNN trunk's embedding.
    hidden : int
        Width of the per-trace encoder and the head.
    target_mean, target_std : float
        Scaling of the tread depth [mm] (the net works on standardised depth).
    """

    def __init__(self, n_embed: int, hidden: int = 64, target_mean: float = 0.0, target_std: float = 1.0):
        super().__init__()
        self.encode = nn.Sequential(nn.Linear(n_embed, hidden), nn.GELU(), nn.Linear(hidden, hidden), nn.GELU())
        self.score = nn.Linear(hidden, 1)
        self.head = nn.Sequential(nn.Linear(hidden + 1, hidden), nn.GELU(), nn.Linear(hidden, 2))
        self.register_buffer("embed_mean", torch.zeros(n_embed))
        self.register_buffer("embed_std", torch.ones(n_embed))
        self.register_buffer("target_mean", torch.tensor(float(target_mean)))
        self.register_buffer("target_std", torch.tensor(float(target_std)))

    def forward(self, embed, mask=None):
        """Embeddings (D, N, E) (mask (D, N) True for real traces) -> (mean (D,), log-variance (D,))
        of the standardised tread depth."""
        h = self.encode((embed - self.embed_mean) / self.embed_std)
        score = self.score(h).squeeze(-1)
        if mask is not None:
            score = score.masked_fill(~mask, -1e9)
            n = mask.sum(-1, keepdim=True).float()
        else:
            n = torch.full(score.shape[:1] + (1,), float(score.shape[1]), device=score.device)
        w = torch.softmax(score, dim=-1)
        pooled = (w.unsqueeze(-1) * h).sum(1)
        out = self.head(torch.cat([pooled, torch.log(n)], dim=-1))
        return out[:, 0], out[:, 1].clamp(-12.0, 6.0)

    def predict_mm(self, embed, mask=None):
        """(tread depth [mm] (D,), its standard deviation [mm] (D,))."""
        mu, log_var = self(embed, mask)
        return mu * self.target_std + self.target_mean, torch.exp(0.5 * log_var) * self.target_std


class DriveGraph(nn.Module):
    """One drive's traces (N, K) [-], pressure (N,) [kPa], speed (N,) [km/h] -> tread depth [mm]
    and its standard deviation [mm] (each shape (1,)), for export.

    ``pooling`` is a :class:`DriveFusion` (needs a Gaussian-NLL CNN) or a :class:`DriveSetNet`.
    """

    def __init__(self, cnn, pooling):
        super().__init__()
        self.cnn = cnn
        if isinstance(pooling, DriveFusion):
            self.kind = "fusion"
            self.register_buffer("variance_scale", torch.tensor(float(pooling.variance_scale)))
            self.register_buffer("tyre_var", torch.tensor(float(pooling.tyre_std_mm) ** 2))
            self.register_buffer("min_std", torch.tensor(float(pooling.min_std_mm)))
            self.pool = None
        else:
            self.kind = "learned"
            self.pool = pooling

    def forward(self, strain, pressure_kPa, speed_kmh):
        if self.pool is None:
            mean, std = self.cnn.predict_physical(strain, pressure_kPa, speed_kmh)
            var = self.variance_scale * torch.clamp(std[:, 0], min=self.min_std) ** 2
            w = 1.0 / var
            m = (w * mean[:, 0]).sum() / w.sum()
            sd = torch.sqrt(1.0 / w.sum() + self.tyre_var)
            return m.reshape(1), sd.reshape(1)
        mean, sd = self.pool.predict_mm(self.cnn.embed(strain, pressure_kPa, speed_kmh).unsqueeze(0))
        return mean, sd
