"""Lightning data module over a dataset written by ``scripts/generate.py`` (the CNN's loaders).

The dataset is opened and split by :class:`learn.experiment.wear_data.WearData`. Each
``DataLoader`` worker opens its own handle on first use (:class:`TraceDataset` drops the handle
when pickled), and batches are read with one sorted fancy-index per batch
(``__getitems__``), so an epoch never loads the whole array and workers stay independent.

Splits come from :class:`learn.experiment.splits.WearLevelSplit`: held-out wear levels never enter the
train or validation loaders; the normalisation constants of the CNN are computed from the
training traces only.

Under DDP (``trainer=ddp_cpu`` / ``ddp``) Lightning replaces each loader's sampler by a
``DistributedSampler`` (``use_distributed_sampler``, on by default): process ``r`` of ``W``
reads every ``W``-th trace of the epoch's permutation (seeded by ``seed`` and the epoch), so
the shards are disjoint and cover the set; a set whose size is not a multiple of ``W`` is
padded with its first traces. ``batch_size`` is per process: the optimiser step sees
``W * batch_size`` traces.
"""

from __future__ import annotations

import lightning as L
import numpy as np
import torch
from torch.utils.data import DataLoader, Dataset

from ..config import ConfigError
from ..targets import TARGETS
from .inputs import open_checked
from .wear_data import WearData

__all__ = ["TraceDataset", "WearDataModule", "WearData", "open_checked"]


def _collate(batch):
    """Batches are assembled by ``TraceDataset.__getitems__``; pass them through."""
    return batch


class TraceDataset(Dataset):
    """Traces ``indices`` of the dataset at ``path`` as dicts of float32 tensors.

    Items: ``strain`` (n_angles,) [-], ``pressure_kPa``, ``speed_kmh`` (scalars), ``targets``
    (tread_depth_mm, load_N) and ``index`` (the trace's row in the dataset, int64). Use with
    ``collate_fn=_collate`` (batched reads).
    """

    def __init__(self, path, indices, dataset=None):
        self.path = str(path)
        self.indices = np.asarray(indices, dtype=np.int64)
        self._ds = dataset
        self._cols = None

    def __getstate__(self):  # workers re-open the memory map themselves
        state = dict(self.__dict__)
        state["_ds"] = None
        state["_cols"] = None
        return state

    def _open(self):
        if self._ds is None:
            self._ds = open_checked(self.path)
        if self._cols is None:
            lab = self._ds.labels
            self._cols = {
                "pressure_kPa": lab["pressure_kPa"].to_numpy(np.float32),
                "speed_kmh": lab["speed_kmh"].to_numpy(np.float32),
                "targets": lab[list(TARGETS)].to_numpy(np.float32),
            }
        return self._ds

    def __len__(self):
        return len(self.indices)

    def __getitems__(self, items):
        ds = self._open()
        rows = self.indices[np.asarray(items, dtype=np.int64)]
        order = np.argsort(rows, kind="stable")  # sorted reads from the memory map
        sorted_rows = rows[order]
        strain = np.empty((len(rows), ds.strain.shape[1]), np.float32)
        strain[order] = np.asarray(ds.strain[sorted_rows], dtype=np.float32)
        out = {"strain": torch.from_numpy(strain)}
        for k, v in self._cols.items():
            out[k] = torch.from_numpy(v[rows])
        out["index"] = torch.from_numpy(rows)
        return out

    def __getitem__(self, item):
        batch = self.__getitems__([item])
        return {k: v[0] for k, v in batch.items()}


class WearDataModule(WearData, L.LightningDataModule):
    """:class:`WearData` with Lightning's train / val / held-out loaders (the CNN's data).

    Takes :class:`WearData`'s parameters; :meth:`of` makes one from a :class:`WearData` (what
    ``conf/data`` instantiates), sharing its opened dataset and indices.
    """

    @classmethod
    def of(cls, data: WearData) -> WearDataModule:
        if isinstance(data, cls):
            return data
        module = cls(**data.settings())
        module.dataset, module.indices = data.dataset, data.indices
        return module

    def _loader(self, indices, shuffle):
        ds = TraceDataset(self.path, indices, dataset=self.dataset if self.num_workers == 0 else None)
        gen = torch.Generator().manual_seed(self.seed)
        return DataLoader(ds, batch_size=self.batch_size, shuffle=shuffle, generator=gen,
                          num_workers=self.num_workers, collate_fn=_collate,
                          persistent_workers=self.num_workers > 0, drop_last=False)

    def train_dataloader(self):
        self.setup()
        return self._loader(self.indices.train, shuffle=True)

    def val_dataloader(self):
        self.setup()
        return self._loader(self.indices.val, shuffle=False)

    def heldout_dataloader(self, name):
        self.setup()
        if name not in self.indices.heldout:
            raise ConfigError(f"unknown held-out set {name!r}; valid: {sorted(self.indices.heldout)}")
        return self._loader(self.indices.heldout[name], shuffle=False)
