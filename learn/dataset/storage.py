"""On-disk format of a strain-trace dataset (format version 1; ``docs/dataset.md``).

A dataset is a directory::

    plan.json                     the data-defining config and its hash (written first)
    shard-00000.strain.npy        float32 (n, n_angles) measured strain [-], np.save format
    shard-00000.clean.npy         float32 clean strain [-] (only with storage.store_clean)
    shard-00000.labels.parquet    one row per trace: drawn values and physics outputs
    shard-00000.json              shard record: row count, file sizes and SHA-256 (written last)
    ...
    labels.parquet                all shards' labels plus ``shard`` and ``row`` columns
    datacard.md, figures/         human-readable summary
    manifest.json                 config, versions, tyre, per-file checksums (written last)

Every file is written under a unique temporary name in the same directory
(:func:`learn.io.atomic_write`) and renamed with :func:`os.replace` once complete, so a reader
never sees half a file. A shard is complete when
its ``.json`` record exists: that file is renamed last. One process writes one shard, so shards
can be made by any number of processes or machines at once.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from ..io import read_json, sha256_file, temp_path, write_json

__all__ = [
    "FORMAT_VERSION", "MANIFEST", "PLAN", "LABELS", "shard_paths", "ShardWriter", "shard_record",
    "verify_dataset",
]

FORMAT_VERSION = 1
MANIFEST = "manifest.json"
PLAN = "plan.json"
LABELS = "labels.parquet"


def shard_paths(out_dir: Path, index: int) -> dict[str, Path]:
    """Final paths of shard ``index``: keys ``strain``, ``clean``, ``labels``, ``record``."""
    stem = Path(out_dir) / f"shard-{index:05d}"
    return {
        "strain": stem.with_name(stem.name + ".strain.npy"),
        "clean": stem.with_name(stem.name + ".clean.npy"),
        "labels": stem.with_name(stem.name + ".labels.parquet"),
        "record": stem.with_name(stem.name + ".json"),
    }


class ShardWriter:
    """Write one shard: memory-mapped temporary arrays, then renames, then the record (last).

    Parameters
    ----------
    out_dir : Path
        Dataset directory.
    index : int
        Shard index [-].
    n_traces, n_angles : int
        Shape of the shard's strain array.
    plan_hash : str
        Hash of the data-defining config; a record from another plan is not complete.
    store_clean : bool
        Also provide ``clean`` (the pre-sensor strain).

    Use as a context manager: fill ``strain[...]`` (and ``clean[...]``) with strain [-], set
    ``labels`` (a DataFrame with ``n_traces`` rows) and ``extra`` (more record fields). On a
    clean exit the files are renamed into place and the record is written; on an exception the
    temporary files are removed and nothing of the shard becomes visible.
    """

    def __init__(self, out_dir: Path, index: int, n_traces: int, n_angles: int, plan_hash: str,
                 store_clean: bool = False):
        self.paths = shard_paths(out_dir, index)
        self.index, self.plan_hash, self.n_traces = index, plan_hash, n_traces
        self.arrays = ["strain", "clean"] if store_clean else ["strain"]
        self._tmp = {k: temp_path(self.paths[k]) for k in (*self.arrays, "labels")}
        self._shape = (n_traces, n_angles)
        self.labels = None
        self.extra: dict = {}
        self.record = None

    def __enter__(self):
        self.paths["strain"].parent.mkdir(parents=True, exist_ok=True)
        for k in self.arrays:
            setattr(self, k, np.lib.format.open_memmap(self._tmp[k], mode="w+", dtype=np.float32,
                                                       shape=self._shape))
        return self

    def __exit__(self, exc_type, exc, tb):
        try:
            if exc_type is None:
                self._commit()
        finally:
            for k in self.arrays:
                if hasattr(self, k):
                    delattr(self, k)
            for tmp in self._tmp.values():
                tmp.unlink(missing_ok=True)
        return False

    def _commit(self):
        if self.labels is None or len(self.labels) != self.n_traces:
            raise ValueError(f"shard {self.index}: labels must have {self.n_traces} rows")
        for k in self.arrays:
            getattr(self, k).flush()
        self.labels.to_parquet(self._tmp["labels"], index=False, engine="pyarrow", compression="zstd")
        files = {}
        for k in (*self.arrays, "labels"):
            files[self.paths[k].name] = {"bytes": self._tmp[k].stat().st_size,
                                         "sha256": sha256_file(self._tmp[k])}
        for k in (*self.arrays, "labels"):
            os.replace(self._tmp[k], self.paths[k])
        self.record = {"format_version": FORMAT_VERSION, "shard": self.index,
                       "n_traces": int(self.n_traces), "plan_hash": self.plan_hash,
                       "files": files, **self.extra}
        write_json(self.paths["record"], self.record)


def shard_record(out_dir: Path, index: int, plan_hash: str) -> dict | None:
    """The shard's record if the shard is complete for ``plan_hash``, else None.

    Complete means: record present, written for this plan, and every listed file present with
    the recorded size (checksums are left to :func:`verify_dataset`).
    """
    path = shard_paths(out_dir, index)["record"]
    try:
        record = read_json(path)
    except (FileNotFoundError, json.JSONDecodeError):
        return None
    if record.get("plan_hash") != plan_hash:
        return None
    for name, info in record.get("files", {}).items():
        f = Path(out_dir) / name
        if not f.is_file() or f.stat().st_size != info["bytes"]:
            return None
    return record


def verify_dataset(path: Path, progress: bool = False) -> list[str]:
    """Check every file listed in the manifest against its size and SHA-256.

    Returns
    -------
    list of str
        Problems found; empty when the dataset is intact.
    """
    path = Path(path)
    try:
        manifest = read_json(path / MANIFEST)
    except FileNotFoundError:
        return [f"{path / MANIFEST} not found (generation not finished?)"]
    except json.JSONDecodeError as err:
        return [f"{path / MANIFEST} is not valid JSON: {err}"]
    files = dict(manifest.get("files", {}))
    for shard in manifest.get("shards", []):
        files.update(shard["files"])
    problems = []
    names = sorted(files)
    if progress:
        from tqdm.auto import tqdm
        names = tqdm(names, desc="verify", unit="file")
    for name in names:
        info, f = files[name], path / name
        if not f.is_file():
            problems.append(f"{name}: missing")
        elif f.stat().st_size != info["bytes"]:
            problems.append(f"{name}: size {f.stat().st_size} != {info['bytes']} bytes")
        elif sha256_file(f) != info["sha256"]:
            problems.append(f"{name}: SHA-256 mismatch (corrupted)")
    return problems
