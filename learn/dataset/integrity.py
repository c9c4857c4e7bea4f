"""Is a dataset what its manifest says? Cheap checks at every open, checksums once per dataset.

- :func:`read_manifest`: ``manifest.json`` parsed, or a :class:`DatasetError` naming the file
  (missing: generation not finished; not JSON: truncated, re-run the generate command).
- :func:`check_files` (every :func:`learn.dataset.open_dataset`): each shard's ``.npy`` header
  (float32, C order, the manifest's shape) and every listed file's size, naming the file. Costs
  one small read per shard.
- :func:`verify_once` (training and evaluation, before use): the SHA-256 of every listed file
  (:func:`learn.dataset.storage.verify_dataset`). A success is remembered in the process and in
  ``.verified.json`` in the dataset directory, keyed by the manifest's bytes and each file's
  size and modification time, so a dataset costs one pass until a file changes. A read-only
  dataset is verified once per process.
"""

from __future__ import annotations

import hashlib
import json
import time
from pathlib import Path

import numpy as np

from ..io import write_json
from .storage import FORMAT_VERSION, MANIFEST, DatasetError, npy_header, shard_paths, verify_dataset

__all__ = ["IncompleteDatasetError", "VERIFIED", "read_manifest", "check_files", "verify_once"]

#: The checksum cache of a dataset directory.
VERIFIED = ".verified.json"
_VERIFIED_IN_PROCESS: set[str] = set()


class IncompleteDatasetError(DatasetError, FileNotFoundError):
    """The directory has no manifest: not a dataset, or generation has not finished."""


def _fix(path: Path) -> str:
    return f"re-run the command that generated {path}: it remakes what is damaged"


def read_manifest(path: Path) -> dict:
    """The parsed ``manifest.json`` of dataset ``path`` (format checked)."""
    path = Path(path)
    mpath = path / MANIFEST
    if not path.is_dir():
        raise IncompleteDatasetError(f"{path} is not a directory (no dataset there)")
    if not mpath.is_file():
        raise IncompleteDatasetError(
            f"{path} is not a complete dataset (no {MANIFEST}); run or re-run scripts/generate.py")
    try:
        manifest = json.loads(mpath.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise DatasetError(f"{mpath} is not valid JSON (truncated or corrupted: {err}); "
                           f"{_fix(path)}") from None
    if not isinstance(manifest, dict) or manifest.get("format_version") != FORMAT_VERSION:
        version = manifest.get("format_version") if isinstance(manifest, dict) else None
        raise DatasetError(f"{mpath}: format_version {version!r} is not supported (expected "
                           f"{FORMAT_VERSION})")
    for key in ("shards", "n_angles", "files", "phi"):
        if key not in manifest:
            raise DatasetError(f"{mpath} lacks {key!r} (not a manifest of this format); {_fix(path)}")
    return manifest


def check_files(path: Path, manifest: dict) -> None:
    """Headers (dtype, shape) and sizes of every file the manifest lists; raise naming the file."""
    path = Path(path)
    k = int(manifest["n_angles"])
    arrays = ["strain", "clean"] if manifest.get("store_clean") else ["strain"]
    for shard in manifest["shards"]:
        repair = _fix(path)
        for kind in arrays:
            _check_array(shard_paths(path, shard["index"])[kind], (int(shard["n_traces"]), k), repair)
        for name, info in shard["files"].items():  # arrays of other shapes (streams): their recorded shape
            if "shape" in info and name.endswith(".npy"):
                _check_array(path / name, tuple(info["shape"]), repair)
    _check_sizes(path, manifest)


def _check_array(f: Path, expected: tuple, repair: str) -> None:
    """A float32 C-order ``.npy`` file of shape ``expected`` whose size its header accounts for."""
    if not f.is_file():
        raise DatasetError(f"{f} is missing (listed in {f.parent / MANIFEST}); {repair}")
    try:
        shape, fortran, dtype, offset = npy_header(f)
    except (ValueError, OSError, SyntaxError) as err:
        raise DatasetError(f"{f} has no valid .npy header ({err}); {repair}") from None
    if dtype != np.dtype("<f4") or fortran or tuple(shape) != expected:
        raise DatasetError(f"{f}: header says {dtype} {'Fortran' if fortran else 'C'}-order {tuple(shape)}, "
                           f"the manifest float32 C-order {expected}; the file is corrupted; {repair}")
    size, need = f.stat().st_size, offset + 4 * int(np.prod(expected))
    if size != need:
        raise DatasetError(f"{f} has {size:,} bytes, its header needs {need:,} (truncated?); {repair}")


def _listed(manifest: dict) -> dict:
    files = dict(manifest.get("files", {}))
    for shard in manifest.get("shards", []):
        files.update(shard["files"])
    return files


def _check_sizes(path: Path, manifest: dict) -> None:
    for name, info in sorted(_listed(manifest).items()):
        f = path / name
        if not f.is_file():
            raise DatasetError(f"{f} is missing (listed in {path / MANIFEST}); {_fix(path)}")
        if f.stat().st_size != info["bytes"]:
            raise DatasetError(f"{f} has {f.stat().st_size:,} bytes, the manifest says "
                               f"{info['bytes']:,} (truncated or replaced); {_fix(path)}")


def _signature(path: Path) -> str:
    """Digest of the manifest's bytes and every listed file's (name, size, mtime, ctime)."""
    h = hashlib.sha256((path / MANIFEST).read_bytes())
    manifest = json.loads((path / MANIFEST).read_text())
    for name in sorted(_listed(manifest)):
        st = (path / name).stat()
        h.update(f"{name}:{st.st_size}:{st.st_mtime_ns}:{st.st_ctime_ns};".encode())
    return h.hexdigest()


def verify_once(path, progress: bool = False, opt_out: str = "data.verify_checksums=false") -> None:
    """Raise :class:`DatasetError` unless every file of dataset ``path`` matches its checksum.

    Costs one read of the dataset the first time and nothing afterwards while no file changes
    (module doc). ``opt_out`` is the setting named in the message that skips the check.
    """
    path = Path(path)
    read_manifest(path)
    key = f"{path.resolve()}|{_signature(path)}"
    if key in _VERIFIED_IN_PROCESS:
        return
    try:
        cached = json.loads((path / VERIFIED).read_text()).get("signature")
    except (OSError, ValueError, AttributeError):
        cached = None
    if cached != key:
        problems = verify_dataset(path, progress=progress)
        if problems:
            more = f" (and {len(problems) - 1} more)" if len(problems) > 1 else ""
            raise DatasetError(f"{path} is corrupted: {problems[0]}{more}; `python scripts/generate.py "
                               f"verify={path}` lists every problem; delete the named shard's "
                               f"shard-NNNNN.json and {_fix(path)} ({opt_out} skips this check)")
        try:
            write_json(path / VERIFIED, {"signature": key, "files": len(_listed(read_manifest(path))),
                                         "verified_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())})
        except OSError:  # a read-only dataset: verified again by the next process
            pass
    _VERIFIED_IN_PROCESS.add(key)
