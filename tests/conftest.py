"""Shared fixtures. ``tiny_dataset``: a real generated dataset (96 traces, 3 shards, 256 angles)."""

import pytest

from learn.data import make_tiny_dataset


@pytest.fixture(scope="session")
def tiny_dataset(tmp_path_factory):
    """A :class:`learn.data.StrainDataset` made by the real pipeline with the default configs."""
    return make_tiny_dataset(tmp_path_factory.mktemp("tiny") / "data", n_traces=96, seed=0)
