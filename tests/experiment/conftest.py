"""Fixtures of the experiment tests: ``tiny``, a real generated dataset of 520 traces (built once per test run)."""

import pytest

from learn.data import make_tiny_dataset
from tests.helpers.shared import shared_dir


@pytest.fixture(scope="session")
def tiny(tmp_path_factory):
    root = shared_dir(tmp_path_factory, "tiny520", lambda p: make_tiny_dataset(
        p / "tiny", n_traces=520, seed=5, n_angles=256, shard_size=256))
    return root / "tiny"
