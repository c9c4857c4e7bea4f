"""Training of :class:`learn.models.cnn.StrainCNN` with Lightning: loss, epoch metrics, optimiser.

:class:`WearCNN` trains on standardised targets with an MSE loss or, with the net's
``gaussian_nll=True``, a Gaussian negative log-likelihood whose second head gives a standard
deviation per prediction. The epoch RMSEs [target units] are accumulated by ``torchmetrics``
over every sample of the epoch (the root of the epoch's mean squared error, not a mean of
per-batch RMSEs) and synchronised across processes under DDP.

Each stage's loss and RMSEs are logged once per epoch, not at every step (one ``self.log`` costs
about 1.4 ms, 12 % of a training epoch of the default CNN for three per step): the training
epoch's at its last batch, so that callbacks read them at the epoch's end (Lightning calls the
callbacks' ``on_train_epoch_end`` before the module's), the validation epoch's in
``on_validation_epoch_end``.
"""

from __future__ import annotations

import math

import lightning as L
import torch
from torch import nn
from torchmetrics import MeanSquaredError

from .cnn import StrainCNN

__all__ = ["WearCNN"]

#: Epoch metrics, one per target (same order as :data:`learn.targets.TARGETS`).
_RMSE_NAMES = ("tread_depth_rmse_mm", "load_rmse_N")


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
        # One RMSE per stage and target, in target units: tread depth [mm], load [N].
        # ("train" is an nn.Module method, so the stage is a key prefix, not a nested dict.)
        self.rmse = nn.ModuleDict({f"{stage}_{name}": MeanSquaredError(squared=False)
                                   for stage in ("train", "val") for name in _RMSE_NAMES})
        self._loss_sums: dict = {}  # stage -> (sum of batch loss x batch size, traces) of the epoch so far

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
        total, n = self._loss_sums.get(stage, (0.0, 0))
        self._loss_sums[stage] = (total + loss.detach().double() * y.shape[0], n + y.shape[0])
        pred = (mu.detach() * net.target_std + net.target_mean).float()
        for i, name in enumerate(_RMSE_NAMES):
            self.rmse[f"{stage}_{name}"].update(pred[:, i], batch["targets"][:, i].float())
        return loss

    def _log_epoch(self, stage):
        """The epoch's mean loss (over its traces, then over DDP processes) and RMSEs (torchmetrics
        syncs them over the processes), logged once; a no-op when nothing was accumulated."""
        total, n = self._loss_sums.pop(stage, (None, 0))
        if n == 0:
            return
        self.log(f"{stage}/loss", (total / n).float(), prog_bar=True, on_epoch=True, on_step=False,
                 batch_size=1, sync_dist=True)
        for i, name in enumerate(_RMSE_NAMES):
            metric = self.rmse[f"{stage}_{name}"]
            self.log(f"{stage}/{name}", metric.compute(), on_epoch=True, on_step=False, batch_size=1,
                     prog_bar=stage == "val" and i == 0)
            metric.reset()

    def training_step(self, batch, batch_idx):
        loss = self._step(batch, "train")
        if batch_idx == self.trainer.num_training_batches - 1:  # the epoch's last batch (see module doc)
            self._log_epoch("train")
        return loss

    def on_train_batch_end(self, outputs, batch, batch_idx):
        """The epoch's train metrics once ``trainer.max_steps`` ends it before its last batch (the
        optimiser step just taken was the last), so that the callbacks see them at the epoch's end."""
        if 0 <= self.trainer.max_steps <= self.trainer.global_step:
            self._log_epoch("train")

    def on_train_epoch_end(self):  # anything not logged yet (a no-op after the two hooks above)
        self._log_epoch("train")

    def validation_step(self, batch, batch_idx):
        return self._step(batch, "val")

    def on_validation_epoch_end(self):
        self._log_epoch("val")

    def predict_step(self, batch, batch_idx):
        mean, std = self.net.predict_physical(batch["strain"], batch["pressure_kPa"], batch["speed_kmh"])
        return {"mean": mean, "std": std}

    def configure_optimizers(self):
        opt = self.optimizer_factory(params=self.parameters())
        if self.scheduler_factory is None:
            return opt
        return {"optimizer": opt, "lr_scheduler": {"scheduler": self.scheduler_factory(opt),
                                                   "interval": "epoch"}}
