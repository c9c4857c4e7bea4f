"""Datasets, features, models, training, evaluation and export for tread-wear estimation.

Datasets: ``learn.data.open_dataset`` (``scripts/generate.py`` writes them, docs/dataset.md).
Models: ``learn.features`` + ``learn.models`` (scikit-learn), ``learn.cnn`` (the 1D-CNN),
trained and evaluated on held-out wear levels by ``scripts/train.py`` / ``scripts/evaluate.py``
(docs/learning.md); exported by ``learn.export`` and used by ``learn.predict`` (docs/export.md).
"""
