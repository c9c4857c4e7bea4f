"""Shared fixtures. ``tiny_dataset``: a real generated dataset (96 traces, 3 shards, 256 angles);
``tiny_drive_dataset``: a real drive dataset (4 drives of 60 s on 2 tyres, 2 shards, 256 angles)."""

import pytest

from learn.data import make_tiny_dataset, make_tiny_drive_dataset


@pytest.fixture(scope="session")
def tiny_dataset(tmp_path_factory):
    """A :class:`learn.data.StrainDataset` made by the real pipeline with the default configs."""
    return make_tiny_dataset(tmp_path_factory.mktemp("tiny") / "data", n_traces=96, seed=0)


@pytest.fixture(scope="session")
def tiny_drive_dataset(tmp_path_factory):
    """A drive-layout :class:`learn.data.StrainDataset` (``conf/generate_drives.yaml`` defaults)."""
    return make_tiny_drive_dataset(tmp_path_factory.mktemp("tiny_drives") / "data", n_drives=4, seed=0,
                                   overrides=("tyres.drives_per_tyre=2",))
