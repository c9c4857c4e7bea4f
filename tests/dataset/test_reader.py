"""The reader: open_dataset, memory-mapped sharded strain, labels aligned with traces."""

import pickle

import numpy as np
import pandas as pd
import pytest

from learn.data import ShardedArray, make_tiny_dataset, open_dataset
from learn.dataset.passage import shift
from learn.dataset.sampling import physics_inputs
from physics import PAPER_205_55R16, simulate_batch

REQUIRED = ["wear_mm", "tread_depth_mm", "load_N", "pressure_kPa", "speed_kmh", "slip_ratio"]


def test_fields_shapes_and_types(tiny_dataset):
    ds = tiny_dataset
    assert len(ds) == 96 and ds.strain.shape == (96, 256) and ds.strain.dtype == np.float32
    assert isinstance(ds.strain.shards[0], np.memmap)
    assert isinstance(ds.labels, pd.DataFrame) and len(ds.labels) == 96
    assert set(REQUIRED) <= set(ds.labels.columns)
    np.testing.assert_allclose(ds.phi, -np.pi + 2 * np.pi * np.arange(256) / 256, rtol=0, atol=1e-12)
    np.testing.assert_allclose(ds.labels.tread_depth_mm, 10.76 - ds.labels.wear_mm, atol=1e-9)
    assert (ds.labels.shard * 32 + ds.labels.row == ds.labels.trace_id).all()
    assert ds.wear_levels_mm == [0.5 * i for i in range(13)]
    assert ds.clean is None


def test_indexing_matches_a_full_read(tiny_dataset):
    a = tiny_dataset.strain
    full = np.asarray(a)
    assert full.shape == (96, 256)
    np.testing.assert_array_equal(a[40], full[40])
    np.testing.assert_array_equal(a[-1], full[95])
    np.testing.assert_array_equal(a[5:9], full[5:9])          # inside one shard
    assert isinstance(a[5:9], np.memmap)                      # a view, no copy
    np.testing.assert_array_equal(a[20:70:3], full[20:70:3])  # across shards
    idx = np.array([95, 0, 33, 33, 64])
    np.testing.assert_array_equal(a[idx], full[idx])
    mask = (tiny_dataset.labels.wear_mm == 3.0).to_numpy()
    np.testing.assert_array_equal(a[mask], full[mask])
    np.testing.assert_array_equal(a[idx, 100:110], full[idx, 100:110])
    with pytest.raises(IndexError):
        a[96]


def test_pickles_as_paths_not_data(tiny_dataset):
    blob = pickle.dumps(tiny_dataset.strain)
    assert len(blob) < 2000  # a DataLoader worker reopens the memory maps itself
    b = pickle.loads(blob)
    assert isinstance(b, ShardedArray)
    np.testing.assert_array_equal(b[[3, 50]], tiny_dataset.strain[[3, 50]])


def test_traces_match_their_labels(tmp_path):
    """With an ideal sensor, stored traces are the physics of their label row (float32)."""
    ds = make_tiny_dataset(tmp_path / "ideal", n_traces=40, shard_size=16, overrides=("sensor=ideal",))
    rows = [0, 17, 39]
    labels = {k: ds.labels[k].to_numpy()[rows] for k in ds.labels.columns}
    ref = simulate_batch(PAPER_205_55R16, **physics_inputs(labels), n_angles=256)
    np.testing.assert_allclose(ds.strain[rows], ref.strain, rtol=0, atol=1e-9)
    # The load grid spans the largest contact of a block, so Fx differs at round-off level.
    np.testing.assert_allclose(ds.labels.Fx_N.to_numpy()[rows], ref.Fx_N, rtol=1e-6)


def test_store_clean_keeps_the_pre_sensor_trace(tmp_path):
    ds = make_tiny_dataset(tmp_path / "c", n_traces=32, overrides=("storage.store_clean=true",))
    assert ds.clean is not None and ds.clean.shape == ds.strain.shape
    # The stored trace is referenced at its detected passage (sensor.trigger=passage), the clean one
    # at the contact centre: shifted by the recorded trigger shift they differ by the sensor errors.
    clean = shift(np.asarray(ds.clean, dtype=float), np.radians(ds.labels["trigger_shift_deg"].to_numpy()))
    resid = np.asarray(ds.strain, dtype=float) - clean
    assert 1e-6 < np.sqrt(np.mean(resid**2)) < 1e-4  # the sensor errors: present, modest


def test_incomplete_directory_is_refused(tmp_path):
    with pytest.raises(FileNotFoundError, match="manifest.json"):
        open_dataset(tmp_path)
