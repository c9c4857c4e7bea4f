"""Instruments of the DDP tests: what each rank read, and the one-process twin of a 2-rank run.

:class:`RecordTraces` is a Lightning callback the DDP test adds to the real ``scripts/train.py``
(``+callbacks.record._target_=tests.helpers.ddp.RecordTraces``): every process writes the trace
rows of its training batches and, per validation trace, its row, prediction and truth, so the
test can check the shards and recompute the synchronised epoch metric.

:class:`TwoRankOrderDataModule` feeds one process the batches of a 2-rank DDP epoch in step
order (rank 0's batch k, then rank 1's batch k, each drawn exactly as Lightning's
``DistributedSampler`` draws them); with ``trainer.accumulate_grad_batches=2`` the optimiser
then takes the same steps as the DDP run, up to float rounding.
"""

from __future__ import annotations

from pathlib import Path

import lightning as L
import numpy as np
import torch
from torch.utils.data import DataLoader, DistributedSampler, Sampler

from learn.experiment.datamodule import TraceDataset, WearDataModule


class RecordTraces(L.Callback):
    """Per process: ``train_index`` (rows of epoch 1's training batches, in order) and
    ``val_index`` / ``val_pred_mm`` / ``val_true_mm`` (tread depth of each validation trace)
    -> ``<out_dir>/rank<global rank>.npz`` at the end of fit."""

    def __init__(self, out_dir: str):
        self.out_dir = Path(out_dir)
        self.train, self.val_index, self.val_pred, self.val_true = [], [], [], []

    def on_train_batch_start(self, trainer, pl_module, batch, batch_idx):
        if trainer.current_epoch == 0:
            self.train.append(batch["index"].numpy().copy())

    def on_validation_batch_end(self, trainer, pl_module, outputs, batch, batch_idx, dataloader_idx=0):
        if trainer.current_epoch != 0:
            return
        with torch.no_grad():  # the weights and BatchNorm buffers this process validated with
            mean, _ = pl_module.net.predict_physical(batch["strain"], batch["pressure_kPa"], batch["speed_kmh"])
        self.val_index.append(batch["index"].numpy().copy())
        self.val_pred.append(mean[:, 0].numpy().copy())
        self.val_true.append(batch["targets"][:, 0].numpy().copy())

    def on_fit_end(self, trainer, pl_module):
        self.out_dir.mkdir(parents=True, exist_ok=True)
        np.savez(self.out_dir / f"rank{trainer.global_rank}.npz",
                 train_index=np.concatenate(self.train), val_index=np.concatenate(self.val_index),
                 val_pred_mm=np.concatenate(self.val_pred), val_true_mm=np.concatenate(self.val_true),
                 world_size=trainer.world_size)


def rank_shards(n: int, world: int, seed: int, epoch: int = 0) -> list[list[int]]:
    """Positions ``0..n-1`` that each rank reads in an epoch, as Lightning's DistributedSampler
    (``shuffle=True``, ``seed`` = ``PL_GLOBAL_SEED``) draws them."""
    shards = []
    for rank in range(world):
        sampler = DistributedSampler(range(n), num_replicas=world, rank=rank, shuffle=True, seed=seed)
        sampler.set_epoch(epoch)
        shards.append(list(sampler))
    return shards


class _StepOrder(Sampler):
    """Batches of a ``world``-rank epoch in step order (a batch sampler with ``set_epoch``)."""

    def __init__(self, n: int, batch_size: int, seed: int, world: int = 2):
        self.n, self.batch_size, self.seed, self.world, self.epoch = n, batch_size, seed, world, 0
        self.sampler = self  # Lightning calls batch_sampler.sampler.set_epoch(epoch)

    def set_epoch(self, epoch: int) -> None:
        self.epoch = int(epoch)

    def __iter__(self):
        shards = rank_shards(self.n, self.world, self.seed, self.epoch)
        for start in range(0, len(shards[0]), self.batch_size):
            for shard in shards:
                yield shard[start:start + self.batch_size]

    def __len__(self):
        per_rank = -(-self.n // self.world)
        return self.world * -(-per_rank // self.batch_size)


class TwoRankOrderDataModule(WearDataModule):
    """:class:`WearDataModule` whose training loader yields a 2-rank DDP epoch's batches in step order."""

    def train_dataloader(self):
        self.setup()
        ds = TraceDataset(self.path, self.indices.train, dataset=self.dataset)
        return DataLoader(ds, batch_sampler=_StepOrder(len(ds), self.batch_size, self.seed),
                          collate_fn=lambda batch: batch)
