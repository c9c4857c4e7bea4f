"""Fixtures of the experiment tests: ``tiny``, a real generated dataset of 520 traces."""

import pytest

from learn.data import make_tiny_dataset


@pytest.fixture(scope="session")
def tiny(tmp_path_factory):
    path = tmp_path_factory.mktemp("data") / "tiny"
    make_tiny_dataset(path, n_traces=520, seed=5, n_angles=256, shard_size=256)
    return path
