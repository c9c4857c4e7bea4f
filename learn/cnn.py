"""1D-CNN that regresses tread depth [mm] and wheel load [N] from one strain trace.

:class:`StrainCNN` is a plain ``nn.Module`` whose ``forward(strain, pressure_kPa, speed_kmh)``
takes physical units (strain [-], pressure [kPa], speed [km/h]) and returns
``(tread_depth_mm, load_N)``. Every scaling constant (per-angle strain mean / std in
microstrain, scalar and target means / stds) is a registered buffer, so the graph exported by
``torch.export`` / ONNX contains all of its input and output scaling.

:class:`WearCNN` is the ``LightningModule`` around it: it trains on standardised targets with an
MSE loss or, with ``gaussian_nll=True``, a Gaussian negative log-likelihood whose second head
gives a standard deviation per prediction.
"""

from __future__ import annotations

import math

import lightning as L
import torch
from torch import nn

__all__ = ["StrainCNN", "WearCNN", "PackedInputs", "TARGETS"]

#: Regression targets, in output order.
TARGETS = ("tread_depth_mm", "load_N")
_MICRO = 1e6


class StrainCNN(nn.Module):
    """Strided 1D convolutions over the trace, fused with the known scalars by an MLP.

    Parameters
    ----------
    n_angles : int
        Samples per trace (divisible by 2**len(channels)).
    channels : sequence of int
        Output channels of the conv blocks; each block halves the length.
    kernel_size : int
        Odd convolution kernel size [samples].
    hidden : int
        Width of the fusion MLP.
    dropout : float
        Dropout before the output layer, in [0, 1).
    gaussian_nll : bool
        Add a log-variance head (uncertainty per prediction).
    remove_offset : bool
        Subtract each trace's mean over the revolution first: the gauge's zero offset
        (tens of microstrain, as large as the wear signal) then cannot masquerade as wear.
    """

    def __init__(self, n_angles: int = 1024, channels=(16, 32, 48, 64, 64), kernel_size: int = 7,
                 hidden: int = 128, dropout: float = 0.0, gaussian_nll: bool = False,
                 remove_offset: bool = True):
        super().__init__()
        channels = tuple(int(c) for c in channels)
        if not channels or min(channels) < 1:
            raise ValueError(f"model.channels must be a non-empty list of positive ints, got {channels}")
        if kernel_size < 1 or kernel_size % 2 == 0:
            raise ValueError(f"model.kernel_size must be a positive odd integer, got {kernel_size}")
        if n_angles % (2 ** len(channels)) != 0:
            raise ValueError(
                f"n_angles={n_angles} must be divisible by 2**len(model.channels)={2 ** len(channels)}")
        if not 0 <= dropout < 1:
            raise ValueError(f"model.dropout must lie in [0, 1), got {dropout}")
        self.n_angles = int(n_angles)
        self.gaussian_nll = bool(gaussian_nll)
        self.remove_offset = bool(remove_offset)
        blocks, c_in = [], 1
        for c in channels:
            blocks += [nn.Conv1d(c_in, c, kernel_size, stride=2, padding=kernel_size // 2,
                                 padding_mode="circular", bias=False),
                       nn.BatchNorm1d(c), nn.GELU()]
            c_in = c
        self.features = nn.Sequential(*blocks)
        n_flat = c_in * (n_angles // 2 ** len(channels))
        n_out = len(TARGETS) * (2 if gaussian_nll else 1)
        # The scalars enter both fusion layers, so that they can gate the trace features.
        self.fuse1 = nn.Linear(n_flat + 2, hidden)
        self.fuse2 = nn.Linear(hidden + 2, hidden)
        self.act = nn.GELU()
        self.drop = nn.Dropout(dropout)
        self.out = nn.Linear(hidden, n_out)
        # Normalisation constants (set from the training split by set_normalisation).
        self.register_buffer("strain_mean_ue", torch.zeros(n_angles))
        self.register_buffer("strain_std_ue", torch.ones(n_angles))
        self.register_buffer("scalar_mean", torch.zeros(2))  # pressure_kPa, speed_kmh
        self.register_buffer("scalar_std", torch.ones(2))
        self.register_buffer("target_mean", torch.zeros(len(TARGETS)))
        self.register_buffer("target_std", torch.ones(len(TARGETS)))

    @torch.no_grad()
    def set_normalisation(self, strain_mean_ue, strain_std_ue, scalar_mean, scalar_std,
                          target_mean, target_std):
        """Copy scaling constants (microstrain per angle, scalars, targets) into the buffers."""
        for name, value in [("strain_mean_ue", strain_mean_ue), ("strain_std_ue", strain_std_ue),
                            ("scalar_mean", scalar_mean), ("scalar_std", scalar_std),
                            ("target_mean", target_mean), ("target_std", target_std)]:
            buf = getattr(self, name)
            value = torch.as_tensor(value, dtype=buf.dtype)
            if value.shape != buf.shape:
                raise ValueError(f"{name} must have shape {tuple(buf.shape)}, got {tuple(value.shape)}")
            if name.endswith("std") or name.endswith("std_ue"):
                if not torch.all(value > 0):
                    raise ValueError(f"{name} must be > 0")
            buf.copy_(value)

    def scale_inputs(self, strain, pressure_kPa, speed_kmh):
        """Physical inputs -> (standardised trace (B, 1, K), standardised scalars (B, 2))."""
        ue = strain * _MICRO
        if self.remove_offset:
            ue = ue - ue.mean(dim=-1, keepdim=True)
        x = (ue - self.strain_mean_ue) / self.strain_std_ue
        s = torch.stack([pressure_kPa, speed_kmh], dim=-1)
        return x.unsqueeze(1), (s - self.scalar_mean) / self.scalar_std

    def forward_scaled(self, x, s):
        """Standardised inputs -> (standardised means (B, 2), log-variances (B, 2) or None)."""
        h = self.features(x).flatten(1)
        h = self.act(self.fuse1(torch.cat([h, s], dim=1)))
        h = self.act(self.fuse2(torch.cat([h, s], dim=1)))
        out = self.out(self.drop(h))
        if self.gaussian_nll:
            mu, log_var = out[:, :len(TARGETS)], out[:, len(TARGETS):].clamp(-12.0, 6.0)
            return mu, log_var
        return out, None

    def predict_physical(self, strain, pressure_kPa, speed_kmh):
        """Means and standard deviations (None without the NLL head) in target units."""
        mu, log_var = self.forward_scaled(*self.scale_inputs(strain, pressure_kPa, speed_kmh))
        mean = mu * self.target_std + self.target_mean
        std = None if log_var is None else torch.exp(0.5 * log_var) * self.target_std
        return mean, std

    def forward(self, strain, pressure_kPa, speed_kmh):
        """Strain [-] (B, n_angles), pressure [kPa] (B,), speed [km/h] (B,) ->
        (tread_depth_mm (B,), load_N (B,))."""
        mean, _ = self.predict_physical(strain, pressure_kPa, speed_kmh)
        return mean[:, 0], mean[:, 1]


class WearCNN(L.LightningModule):
    """Lightning wrapper: loss on standardised targets, optimiser from config.

    Parameters
    ----------
    net : StrainCNN
        The network (built from ``model.net`` in the config).
    optimizer : callable
        ``functools.partial`` of a torch optimiser (Hydra ``_partial_: true``).
    scheduler : callable, optional
        Partial of a torch LR scheduler taking the optimiser; stepped every epoch.
    target_weights : sequence of float
        Loss weight of (tread_depth_mm, load_N).
    """

    def __init__(self, net: StrainCNN, optimizer, scheduler=None, target_weights=(1.0, 1.0)):
        super().__init__()
        self.save_hyperparameters(ignore=["net"], logger=False)
        self.net = net
        self.optimizer_factory = optimizer
        self.scheduler_factory = scheduler
        self.register_buffer("target_weights", torch.as_tensor(target_weights, dtype=torch.float32))

    def forward(self, strain, pressure_kPa, speed_kmh):
        return self.net(strain, pressure_kPa, speed_kmh)

    def _step(self, batch, stage):
        net = self.net
        x, s = net.scale_inputs(batch["strain"], batch["pressure_kPa"], batch["speed_kmh"])
        y = (batch["targets"] - net.target_mean) / net.target_std
        mu, log_var = net.forward_scaled(x, s)
        sq = (mu - y) ** 2
        if log_var is None:
            per = sq
        else:
            per = 0.5 * (log_var + sq * torch.exp(-log_var) + math.log(2 * math.pi))
        loss = (per.mean(0) * self.target_weights).sum() / self.target_weights.sum()
        bs = y.shape[0]
        self.log(f"{stage}/loss", loss, prog_bar=True, on_epoch=True, on_step=False,
                 batch_size=bs, sync_dist=stage != "train")
        with torch.no_grad():
            err = (mu - y) * net.target_std
            rmse = torch.sqrt((err**2).mean(0))
        self.log(f"{stage}/tread_depth_rmse_mm", rmse[0], on_epoch=True, on_step=False,
                 batch_size=bs, prog_bar=stage == "val", sync_dist=stage != "train")
        self.log(f"{stage}/load_rmse_N", rmse[1], on_epoch=True, on_step=False,
                 batch_size=bs, sync_dist=stage != "train")
        return loss

    def training_step(self, batch, batch_idx):
        return self._step(batch, "train")

    def validation_step(self, batch, batch_idx):
        return self._step(batch, "val")

    def predict_step(self, batch, batch_idx):
        mean, std = self.net.predict_physical(batch["strain"], batch["pressure_kPa"], batch["speed_kmh"])
        return {"mean": mean, "std": std}

    def configure_optimizers(self):
        opt = self.optimizer_factory(params=self.parameters())
        if self.scheduler_factory is None:
            return opt
        return {"optimizer": opt, "lr_scheduler": {"scheduler": self.scheduler_factory(opt),
                                                   "interval": "epoch"}}


class PackedInputs(nn.Module):
    """One-tensor view of :class:`StrainCNN` for MLflow's pytorch flavour.

    Input (B, n_angles + 2): the strain trace [-], then pressure [kPa] and speed [km/h];
    output (B, 2): tread depth [mm], load [N]. All scaling stays in the wrapped net's buffers.
    """

    def __init__(self, net: StrainCNN):
        super().__init__()
        self.net = net

    @staticmethod
    def pack(strain, pressure_kPa, speed_kmh):
        """NumPy arrays (B, K), (B,), (B,) -> (B, K + 2) float32."""
        import numpy as np

        return np.concatenate([np.asarray(strain, np.float32),
                               np.asarray(pressure_kPa, np.float32)[:, None],
                               np.asarray(speed_kmh, np.float32)[:, None]], axis=1)

    def forward(self, packed):
        td, load = self.net(packed[:, :-2], packed[:, -2], packed[:, -1])
        return torch.stack([td, load], dim=1)
