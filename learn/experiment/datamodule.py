"""Lightning data module over a dataset written by ``scripts/generate.py``.

The dataset is opened with :func:`learn.dataset.open_dataset` (memory-mapped strain). Each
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

from ..config import ConfigError, integer
from ..targets import TARGETS
from .inputs import open_checked
from .splits import SplitIndices, WearLevelSplit

__all__ = ["TraceDataset", "WearDataModule", "open_checked"]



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


class WearDataModule(L.LightningDataModule):
    """Train / val / held-out loaders by wear level.

    Parameters
    ----------
    path : str
        Dataset directory (``open_dataset``).
    split : WearLevelSplit
        Held-out levels and validation share.
    batch_size : int
        Traces per batch, >= 1.
    num_workers : int
        DataLoader workers, >= 0 (0 on small CPU machines).
    max_train_traces : int, optional
        Cap on training traces (seeded subsample), for quick runs.
    norm_traces : int
        Training traces used for the normalisation constants.
    seed : int
        Seed of the training-loader shuffle and of the subsamples.
    verify_checksums : bool
        Check the SHA-256 of every dataset file before use (once per dataset, cached:
        :func:`learn.dataset.integrity.verify_once`); false skips it.
    """

    def __init__(self, path, split: WearLevelSplit, batch_size: int = 128, num_workers: int = 0,
                 max_train_traces: int | None = None, norm_traces: int = 8192, seed: int = 0,
                 verify_checksums: bool = True):
        super().__init__()
        if not isinstance(verify_checksums, bool):
            raise ConfigError(f"data.verify_checksums must be true or false, got {verify_checksums!r}")
        self.verify_checksums = verify_checksums
        if int(batch_size) != batch_size or batch_size < 1:
            raise ConfigError(f"data.batch_size must be an integer >= 1, got {batch_size!r}")
        if int(num_workers) != num_workers or num_workers < 0:
            raise ConfigError(f"data.num_workers must be an integer >= 0, got {num_workers!r}")
        if max_train_traces is not None:
            integer(max_train_traces, "data.max_train_traces", 2)  # or null: every trace
        integer(norm_traces, "data.norm_traces", 2)  # a standard deviation needs two
        self.path = str(path)
        self.split = split
        self.batch_size = int(batch_size)
        self.num_workers = int(num_workers)
        self.max_train_traces = max_train_traces
        self.norm_traces = int(norm_traces)
        self.seed = int(seed)
        self.dataset = None
        self.indices: SplitIndices | None = None

    def setup(self, stage=None):
        if self.dataset is not None:
            return
        self.dataset = open_checked(self.path, verify=self.verify_checksums)
        self.indices = self.split.split(self.dataset.labels["wear_mm"].to_numpy())
        if self.max_train_traces is not None and len(self.indices.train) > self.max_train_traces:
            rng = np.random.default_rng(self.seed)
            keep = np.sort(rng.choice(self.indices.train, int(self.max_train_traces), replace=False))
            self.indices = SplitIndices(keep, self.indices.val, self.indices.heldout,
                                        self.indices.heldout_levels_mm, self.indices.train_levels_mm)

    @property
    def n_angles(self) -> int:
        self.setup()
        return int(self.dataset.strain.shape[1])

    def normalisation_sample(self) -> dict:
        """A seeded subsample of the training traces (never held-out or validation ones) for
        :meth:`learn.cnn.StrainCNN.fit_normalisation`: strain [-], pressure_kPa, speed_kmh and
        targets (tread_depth_mm, load_N)."""
        self.setup()
        train = self.indices.train
        rng = np.random.default_rng(self.seed + 1)
        sub = np.sort(rng.choice(train, min(self.norm_traces, len(train)), replace=False))
        lab = self.dataset.labels.iloc[sub]
        return {
            "strain": np.asarray(self.dataset.strain[sub], dtype=np.float32),
            "pressure_kPa": lab["pressure_kPa"].to_numpy(np.float32),
            "speed_kmh": lab["speed_kmh"].to_numpy(np.float32),
            "targets": lab[list(TARGETS)].to_numpy(np.float32),
        }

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
