"""Datasets of strain traces: sampling plan, sensor model, generation, storage, reading, data card.

The layers below (``physics``, :mod:`learn.config`, :mod:`learn.io`) are all this package
uses: it never imports models, experiments or deployment.

>>> from learn.dataset import open_dataset      # the reader (numpy, pandas only)
"""

from .reader import ShardedArray, StrainDataset, drive_index, open_dataset

__all__ = ["ShardedArray", "StrainDataset", "open_dataset", "drive_index"]
