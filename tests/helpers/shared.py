"""Fixtures built once per test run and shared by its xdist workers.

``make test`` runs 2 workers; a session fixture runs once per worker, so an expensive one (a
dataset, an export) would be built twice. :func:`shared_dir` builds it once into the run's base
temporary directory (``pytest-N/``, the parent of every worker's own), under a lock; the other
worker waits for it and reuses the files. Without xdist it is an ordinary temporary directory.
A builder must only write into the directory it is given, and the tests must treat it as
read-only (as they do any session fixture).
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Callable
from pathlib import Path

from learn.io import FileLock


def shared_dir(tmp_path_factory, name: str, build: Callable[[Path], None]) -> Path:
    """``root/name`` after ``build(root/name)`` ran once in this test run (by whichever worker came first)."""
    if os.environ.get("PYTEST_XDIST_WORKER") is None:  # one process: nothing to share
        path = tmp_path_factory.mktemp(name)
        build(path)
        return path
    root = tmp_path_factory.getbasetemp().parent  # this run's, common to its workers
    path, done = root / name, root / f"{name}.done"
    with FileLock(root / f"{name}.lock", blocking=True, what=f"shared fixture {name}"):
        if not done.exists():
            shutil.rmtree(path, ignore_errors=True)  # a builder that failed in another worker
            path.mkdir()
            build(path)
            done.touch()
    return path
