"""Files that are never half-written, JSON, hashing, provenance: the one home of each.

Every file the project writes goes through :class:`atomic_write`: the bytes go to a temporary
file in the target's directory, named ``.<name>.<pid>.<random>.tmp<suffix>`` (unique across
processes and threads; the target's suffix stays last, for writers that check or append it),
which is renamed over the target with :func:`os.replace` only when writing succeeded. A reader
therefore sees the old file or the new one, never a partial one, and two processes writing the
same target never share a temporary file.

>>> import tempfile
>>> d = Path(tempfile.mkdtemp())
>>> with atomic_write(d / "a.txt") as tmp:
...     _ = tmp.write_text("hello")
>>> (d / "a.txt").read_text(), sorted(p.name for p in d.iterdir())
('hello', ['a.txt'])
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import secrets
from collections.abc import Mapping
from pathlib import Path

import numpy as np

__all__ = ["atomic_write", "is_temp_file", "write_json", "read_json", "json_default", "sha256_file",
           "flatten", "package_version", "provenance", "TEMP_SUFFIX"]

#: Suffix of every temporary file :class:`atomic_write` makes.
TEMP_SUFFIX = ".tmp"


def temp_path(path: Path) -> Path:
    """A fresh temporary name next to ``path``: ``.<name>.<pid>.<random hex>.tmp<suffix>``."""
    path = Path(path)
    return path.with_name(f".{path.name}.{os.getpid()}.{secrets.token_hex(4)}{TEMP_SUFFIX}{path.suffix}")


_TEMP_NAME = re.compile(r"^\.(?P<name>.+)\.(?P<pid>\d+)\.[0-9a-f]{8}" + re.escape(TEMP_SUFFIX) + r"(\.[^.]*)?$")


def is_temp_file(path: Path, pid: int | None = None) -> bool:
    """True for a temporary file of :class:`atomic_write` (of process ``pid`` when given).

    >>> is_temp_file(temp_path(Path("a.npz"))), is_temp_file(Path(".notes.tmp"))
    (True, False)
    """
    m = _TEMP_NAME.match(Path(path).name)
    return bool(m) and (pid is None or int(m["pid"]) == pid)


class atomic_write:  # noqa: N801 - used like open()
    """Context manager giving a unique temporary path next to ``path``; renamed on success only.

    On an exception the temporary file is removed and the target
    is left as it was.
    """

    def __init__(self, path):
        self.path = Path(path)
        self.tmp = temp_path(self.path)

    def __enter__(self) -> Path:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        return self.tmp

    def __exit__(self, exc_type, exc, tb):
        if exc_type is None:
            os.replace(self.tmp, self.path)
        else:
            self.tmp.unlink(missing_ok=True)
        return False


def json_default(o):
    """``json.dumps`` fallback for numpy scalars and arrays and paths."""
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def write_json(path, obj) -> Path:
    """Write ``obj`` as indented, key-sorted JSON, atomically; returns the path."""
    with atomic_write(path) as tmp:
        tmp.write_text(json.dumps(obj, indent=2, sort_keys=True, default=json_default) + "\n")
    return Path(path)


def read_json(path):
    """Parsed JSON of ``path``."""
    return json.loads(Path(path).read_text())


def sha256_file(path, chunk: int = 1 << 22) -> str:
    """Hex SHA-256 of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        while block := f.read(chunk):
            h.update(block)
    return h.hexdigest()


def flatten(d: Mapping, prefix: str = "") -> dict:
    """Nested mapping -> one level with dotted keys.

    >>> flatten({"a": {"b": 1}, "c": [1, 2]})
    {'a.b': 1, 'c': [1, 2]}
    """
    out = {}
    for k, v in d.items():
        if isinstance(v, Mapping):
            out.update(flatten(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def package_version() -> str | None:
    """The installed ``treadwear`` version, or None when the package is not installed."""
    from importlib import metadata

    try:
        return metadata.version("treadwear")
    except metadata.PackageNotFoundError:  # pragma: no cover - not installed
        return None


def provenance() -> dict:
    """Package version, git commit and library versions (for manifests and cards)."""
    import platform
    import subprocess

    import pandas as pd
    import scipy

    root = Path(__file__).resolve().parents[1]

    def git(*args):
        try:
            out = subprocess.run(["git", "-C", str(root), *args], capture_output=True, text=True,
                                 timeout=10, check=True)
            return out.stdout.strip()
        except (OSError, subprocess.SubprocessError):
            return None

    status = git("status", "--porcelain", "--untracked-files=no")
    return {"package": "treadwear", "version": package_version(), "git_commit": git("rev-parse", "HEAD"),
            "git_dirty": None if status is None else bool(status),
            "python": platform.python_version(), "numpy": np.__version__,
            "scipy": scipy.__version__, "pandas": pd.__version__}
