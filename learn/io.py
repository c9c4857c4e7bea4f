"""Files that are never half-written, JSON, hashing, provenance, skops: the one home of each.

Every file the project writes goes through :class:`atomic_write`: the bytes go to a temporary
file in the target's directory, named ``.<name>.<pid>.<random>.tmp<suffix>`` (unique across
processes and threads; the target's suffix stays last, for writers that check or append it),
which is renamed over the target with :func:`os.replace` only when writing succeeded. A reader
therefore sees the old file or the new one, never a partial one, and two processes writing the
same target never share a temporary file. ``atomic_write(path, exclusive=True)`` publishes the
file only if ``path`` does not exist yet (a hard link, atomic: of two writers exactly one wins).
:class:`FileLock` is the one ``fcntl.flock`` lock of the project (one writer per dataset).

>>> import tempfile
>>> d = Path(tempfile.mkdtemp())
>>> with atomic_write(d / "a.txt") as tmp:
...     _ = tmp.write_text("hello")
>>> (d / "a.txt").read_text(), sorted(p.name for p in d.iterdir())
('hello', ['a.txt'])
"""

from __future__ import annotations

import errno
import fcntl
import hashlib
import json
import os
import re
import secrets
import socket
import sys
import zipfile
import zlib
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path

import numpy as np

from .config import UserError

__all__ = ["atomic_write", "is_temp_file", "temp_target", "remove_temp_files", "write_json", "read_json",
           "json_default", "sha256_file", "flatten", "package_version", "provenance", "TEMP_SUFFIX",
           "FileLock", "LockedError", "CORRUPT_ARCHIVE_ERRORS", "skops_io"]

#: What reading a corrupted ``.npz`` member raises (zlib.error: bad deflated data), for the readers
#: that turn it into a one-line refusal.
CORRUPT_ARCHIVE_ERRORS = (zipfile.BadZipFile, OSError, EOFError, zlib.error)

#: Suffix of every temporary file :class:`atomic_write` makes.
TEMP_SUFFIX = ".tmp"


def temp_path(path: Path) -> Path:
    """A fresh temporary name next to ``path``: ``.<name>.<pid>.<random hex>.tmp<suffix>``."""
    path = Path(path)
    return path.with_name(f".{path.name}.{os.getpid()}.{secrets.token_hex(4)}{TEMP_SUFFIX}{path.suffix}")


_TEMP_NAME = re.compile(r"^\.(?P<name>.+)\.(?P<pid>\d+)\.[0-9a-f]{8}" + re.escape(TEMP_SUFFIX) + r"(\.[^.]*)?$")


def temp_target(path: Path) -> tuple[str, int] | None:
    """``(target name, writer pid)`` of a temporary file of :class:`atomic_write`, else None.

    >>> temp_target(Path(".a.npz.4242.0123abcd.tmp.npz")), temp_target(Path(".notes.tmp"))
    (('a.npz', 4242), None)
    """
    m = _TEMP_NAME.match(Path(path).name)
    return (m["name"], int(m["pid"])) if m else None


def is_temp_file(path: Path, pid: int | None = None) -> bool:
    """True for a temporary file of :class:`atomic_write` (of process ``pid`` when given).

    >>> is_temp_file(temp_path(Path("a.npz"))), is_temp_file(Path(".notes.tmp"))
    (True, False)
    """
    t = temp_target(path)
    return t is not None and (pid is None or t[1] == pid)


def remove_temp_files(directory: Path, pids: Iterable[int] | None = None,
                      names: Callable[[str], bool] | None = None) -> list[Path]:
    """Remove the temporary files in ``directory`` (not below) written by ``pids`` (None: any
    writer) for targets whose name passes ``names`` (None: any); return the removed paths.

    Only names of :func:`temp_path`'s pattern are candidates, never a user's own ``.x.tmp``.
    """
    directory = Path(directory)
    pids = None if pids is None else set(pids)
    removed = []
    try:
        entries = list(directory.iterdir())
    except FileNotFoundError:
        return removed
    for p in entries:
        t = temp_target(p)
        if t is None or (pids is not None and t[1] not in pids) or (names is not None and not names(t[0])):
            continue
        p.unlink(missing_ok=True)
        removed.append(p)
    return removed


class atomic_write:  # noqa: N801 - used like open()
    """Context manager giving a unique temporary path next to ``path``; renamed on success only.

    On an exception (in the block, or in the final rename, e.g. ``path`` is a directory) the
    temporary file is removed and the target is left as it was. With ``exclusive=True`` the
    file is published only if ``path`` does not exist (:class:`FileExistsError` otherwise):
    of two processes creating the same file at once, exactly one succeeds, and ``path`` is
    never seen half-written.
    """

    def __init__(self, path, exclusive: bool = False):
        self.path = Path(path)
        self.tmp = temp_path(self.path)
        self.exclusive = exclusive

    def __enter__(self) -> Path:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        return self.tmp

    def __exit__(self, exc_type, exc, tb):
        try:
            if exc_type is None:
                if self.exclusive:
                    os.link(self.tmp, self.path)  # atomic; FileExistsError when present
                else:
                    os.replace(self.tmp, self.path)
        finally:
            self.tmp.unlink(missing_ok=True)  # gone after a replace; removed in every other case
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


def write_json(path, obj, exclusive: bool = False) -> Path:
    """Write ``obj`` as indented, key-sorted JSON, atomically; returns the path.

    ``exclusive``: only if ``path`` does not exist yet (else :class:`FileExistsError`).
    """
    with atomic_write(path, exclusive=exclusive) as tmp:
        tmp.write_text(json.dumps(obj, indent=2, sort_keys=True, default=json_default) + "\n")
    return Path(path)


def read_json(path):
    """Parsed JSON of ``path``."""
    return json.loads(Path(path).read_text())


class LockedError(UserError):
    """A lock is held by another process (the message names the file and the holder)."""


class FileLock:
    """An ``fcntl.flock`` lock on ``path`` (created if absent), exclusive or shared.

    Never waits unless ``blocking``: a lock held elsewhere raises :class:`LockedError` naming
    ``what``, the lock file and, for an exclusive holder, its host and pid. The lock goes with
    the process (closed descriptor, exit, ``kill -9``), so a dead writer never blocks anyone.
    The file itself is left in place (removing a lock file races with its next user).

    >>> import tempfile
    >>> p = Path(tempfile.mkdtemp()) / ".lock"
    >>> with FileLock(p, what="the dataset"):
    ...     FileLock(p, what="the dataset").acquire()
    Traceback (most recent call last):
    ...
    learn.io.LockedError: the dataset is locked by another process ...
    """

    def __init__(self, path, shared: bool = False, blocking: bool = False, what: str = "this file"):
        self.path, self.shared, self.blocking, self.what = Path(path), shared, blocking, what
        self._fd = None

    def acquire(self) -> FileLock:
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        mode = (fcntl.LOCK_SH if self.shared else fcntl.LOCK_EX) | (0 if self.blocking else fcntl.LOCK_NB)
        try:
            fcntl.flock(fd, mode)
        except OSError as err:
            holder = os.pread(fd, 200, 0).decode(errors="replace").strip()
            os.close(fd)
            if err.errno not in (errno.EAGAIN, errno.EACCES, errno.EWOULDBLOCK):
                raise
            by = f" ({holder})" if holder else ""
            raise LockedError(f"{self.what} is locked by another process{by} (lock file {self.path}); "
                              "wait for it to finish, then re-run") from None
        if not self.shared:  # say who holds it, for the message of the next one
            os.ftruncate(fd, 0)
            os.pwrite(fd, f"pid {os.getpid()} on {socket.gethostname()}\n".encode(), 0)
        self._fd = fd
        return self

    def release(self) -> None:
        if self._fd is not None:
            if not self.shared:
                os.ftruncate(self._fd, 0)
            os.close(self._fd)  # closing releases the flock
            self._fd = None

    def __enter__(self) -> FileLock:
        return self.acquire()

    def __exit__(self, *exc):
        self.release()
        return False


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


class _NoTorch:
    """A meta-path finder under which ``import torch`` fails (see :func:`skops_io`)."""

    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] == "torch":
            raise ImportError("torch is kept out of skops's scan of scikit-learn")
        return None


def skops_io():
    """``skops.io``, imported without torch in a process that has not loaded it.

    skops lists its trusted types by importing every module of scikit-learn, among them an
    array-API shim that imports torch: 1.5-2 s of every feature model's training, evaluation and
    serving here. The shim holds no estimator, so the trusted types come out the same (a test
    compares them with a scan that imports torch)."""
    if "skops.io" not in sys.modules and "torch" not in sys.modules:
        blocker = _NoTorch()
        sys.meta_path.insert(0, blocker)
        try:
            import skops.io
        finally:
            sys.meta_path.remove(blocker)
    import skops.io

    return skops.io
