"""A dataset written by ``scripts/generate.py``, opened and split by wear level (``conf/data``).

:class:`WearData` is what every model family trains on: the memory-mapped dataset
(:func:`learn.dataset.open_dataset`, checksums verified once), the split's train / validation /
held-out indices (:class:`learn.experiment.splits.WearLevelSplit`: held-out wear levels never
reach training or validation) and the CNN's normalisation sample. It needs neither torch nor
Lightning, so that the feature models do not pay their import; the CNN trains on
:class:`learn.experiment.datamodule.WearDataModule`, the same data with Lightning's loaders.
"""

from __future__ import annotations

import numpy as np

from ..config import ConfigError, integer
from ..targets import TARGETS
from .inputs import open_checked
from .splits import SplitIndices, WearLevelSplit

__all__ = ["WearData"]


class WearData:
    """The dataset at ``path`` split by wear level.

    Parameters
    ----------
    path : str
        Dataset directory (``open_dataset``).
    split : WearLevelSplit
        Held-out levels and validation share.
    batch_size : int
        Traces per batch of the CNN's loaders, >= 1.
    num_workers : int
        The CNN's DataLoader workers, >= 0 (0 on small CPU machines).
    max_train_traces : int, optional
        Cap on training traces (seeded subsample), for quick runs.
    norm_traces : int
        Training traces used for the CNN's normalisation constants.
    seed : int
        Seed of the training-loader shuffle and of the subsamples.
    verify_checksums : bool
        Check the SHA-256 of every dataset file before use (once per dataset, cached:
        :func:`learn.dataset.integrity.verify_once`); false skips it.
    """

    def __init__(self, path, split: WearLevelSplit, batch_size: int = 128, num_workers: int = 0,
                 max_train_traces: int | None = None, norm_traces: int = 8192, seed: int = 0,
                 verify_checksums: bool = True):
        super().__init__()  # cooperative: WearDataModule's Lightning base comes next in its MRO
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

    def settings(self) -> dict:
        """The constructor's arguments (a :class:`WearDataModule` of the same data: ``of``)."""
        return {"path": self.path, "split": self.split, "batch_size": self.batch_size,
                "num_workers": self.num_workers, "max_train_traces": self.max_train_traces,
                "norm_traces": self.norm_traces, "seed": self.seed,
                "verify_checksums": self.verify_checksums}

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
