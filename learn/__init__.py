"""Datasets, models, experiments and deployment for tread-wear estimation (docs/architecture.md).

Layers, lowest first: :mod:`learn.config`, :mod:`learn.io`, :mod:`learn.targets`,
:mod:`learn.tracking`; then :mod:`learn.dataset` (``scripts/generate.py``, docs/dataset.md),
:mod:`learn.models`, :mod:`learn.experiment` (``scripts/train.py`` / ``scripts/evaluate.py``,
docs/learning.md) and :mod:`learn.deploy` (``scripts/export.py`` / ``scripts/predict.py``,
docs/export.md). ``from learn.data import open_dataset`` keeps working.
"""
