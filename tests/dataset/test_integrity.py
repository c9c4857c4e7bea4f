"""Reading verifies: corrupted shards, headers and labels are refused by name (issue 11, cases 4, 11)."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

import learn.dataset.integrity as integrity
from learn.data import open_dataset
from learn.dataset.generate import compose_config, run
from learn.dataset.storage import DatasetError
from learn.experiment.datamodule import WearDataModule, open_checked
from learn.experiment.splits import WearLevelSplit

ARGS = ["n_traces=96", "seed=0", "storage.n_angles=256", "storage.shard_size=32", "workers=1",
        "progress=false", "mlflow.enabled=false"]


#: One xdist worker for the module's tests, so that its module-scoped fixtures are made once.
pytestmark = pytest.mark.xdist_group("integrity-dataset")


@pytest.fixture(scope="module")
def pristine(tmp_path_factory):
    out = tmp_path_factory.mktemp("pristine") / "d"
    run(compose_config([f"out_dir={out}", *ARGS]))
    return out


@pytest.fixture
def data(pristine, tmp_path):
    """A private copy of the dataset, to damage."""
    out = tmp_path / "d"
    shutil.copytree(pristine, out)
    (out / integrity.VERIFIED).unlink(missing_ok=True)
    integrity._VERIFIED_IN_PROCESS.clear()
    return out


def _flip(path, offset, mask=0x01):
    with open(path, "r+b") as f:
        f.seek(offset)
        b = f.read(1)
        f.seek(offset)
        f.write(bytes([b[0] ^ mask]))


def test_a_shard_whose_header_says_int32_is_refused(data):
    shard = data / "shard-00001.strain.npy"
    raw = shard.read_bytes()
    assert b"'<f4'" in raw[:128]
    shard.write_bytes(raw.replace(b"'<f4'", b"'<i4'", 1))
    with pytest.raises(DatasetError, match=rf"^{shard}: header says int32 C-order \(32, 256\), the manifest float32"):
        open_dataset(data)


def test_a_truncated_shard_is_refused_by_name(data):
    shard = data / "shard-00002.strain.npy"
    with open(shard, "r+b") as f:
        f.truncate(shard.stat().st_size - 4096)
    with pytest.raises(DatasetError, match=rf"^{shard} has .* bytes, its header needs .* \(truncated\?\)"):
        open_dataset(data)


def test_a_flipped_byte_in_a_trace_is_caught_before_training(data):
    shard = data / "shard-00000.strain.npy"
    with open(shard, "r+b") as f:  # the sign/exponent byte of one float32 value: ~1e36
        f.seek(128 + 4 * 1000 + 3)
        f.write(b"\x7b")
    assert np.abs(open_dataset(data).strain[3]).max() > 1e30  # the cheap checks cannot see it
    with pytest.raises(DatasetError, match=rf"^{data} is corrupted: shard-00000.strain.npy: SHA-256 mismatch"):
        open_dataset(data, verify=True)
    split = WearLevelSplit()
    with pytest.raises(DatasetError, match="data.verify_checksums=false skips this check"):
        WearDataModule(data, split).setup()  # what training does first
    with pytest.raises(DatasetError, match="SHA-256 mismatch"):
        open_checked(data, verify=True)  # what evaluation does first
    WearDataModule(data, split, verify_checksums=False).setup()  # the opt-out


def test_bit_flipped_labels_are_caught(data):
    labels = data / "labels.parquet"
    _flip(labels, labels.stat().st_size // 2)
    with pytest.raises(DatasetError, match="labels.parquet"):
        open_dataset(data, verify=True)


def test_checksums_are_verified_once_per_dataset(data, monkeypatch):
    calls = []
    real = integrity.verify_dataset
    monkeypatch.setattr(integrity, "verify_dataset", lambda *a, **k: calls.append(1) or real(*a, **k))
    open_dataset(data, verify=True)
    open_dataset(data, verify=True)
    assert len(calls) == 1 and (data / integrity.VERIFIED).is_file()
    integrity._VERIFIED_IN_PROCESS.clear()  # a new process: the cache file answers
    open_dataset(data, verify=True)
    assert len(calls) == 1
    _flip(data / "shard-00002.strain.npy", 5000)  # a change invalidates the cache
    with pytest.raises(DatasetError, match="shard-00002.strain.npy: SHA-256 mismatch"):
        open_dataset(data, verify=True)
    assert len(calls) == 2


def test_a_truncated_manifest_is_named_and_repaired_by_a_rerun(data, capsys):
    manifest = data / "manifest.json"
    manifest.write_bytes(manifest.read_bytes()[:500])
    with pytest.raises(DatasetError, match=rf"^{manifest} is not valid JSON \(truncated"):
        open_dataset(data)
    assert run(compose_config([f"out_dir={data}", *ARGS]))["status"] == "complete"
    assert len(open_dataset(data, verify=True)) == 96


def test_verify_of_a_missing_directory_is_not_called_corrupted(tmp_path, capsys):
    with pytest.raises(DatasetError, match=rf"^{tmp_path / 'nope'} is not a directory"):
        run(compose_config([f"verify={tmp_path / 'nope'}", "progress=false"]))
    assert "CORRUPTED" not in capsys.readouterr().out
