"""New MLflow sqlite stores without MLflow's schema migrations in every test.

A new sqlite store costs MLflow its full chain of Alembic migrations: 3-7 s of CPU on the test
machines, in each of the ~20 tests and fixtures that make one. :func:`build_template` runs them
once per test run (:func:`prepare`, from ``tests/conftest.py``: the first xdist worker builds it,
the other goes on meanwhile) into a store from which the default experiment is then deleted.
:func:`install` makes every new sqlite store of this process start as a copy of that template;
:func:`seed_store` puts one in place before a subprocess (an app run) opens it. Opening the copy,
MLflow finds its tables at the head revision and no experiment, and creates the default
experiment with the opening process's artifact root, as it does on a new store: what the tests
see is a new store.
"""

from __future__ import annotations

import functools
import os
import shutil
import sqlite3
from pathlib import Path

#: The template's path, for the processes of this test run (set by :func:`install`).
TEMPLATE_ENV = "TREADWEAR_TEST_MLFLOW_TEMPLATE"


def build_template(db: Path) -> None:
    """A migrated, empty sqlite store (no experiment) at ``db``, which appears complete (a rename)."""
    from mlflow.store.tracking.sqlalchemy_store import SqlAlchemyStore

    db = Path(db)
    db.parent.mkdir(parents=True, exist_ok=True)
    part = db.with_name(f".{db.name}.{os.getpid()}.part")
    store = SqlAlchemyStore(f"sqlite:///{part}", str(db.parent / "mlruns"))
    store.engine.dispose()
    con = sqlite3.connect(part)
    with con:  # the default experiment: made again by whoever opens a copy
        con.execute("DELETE FROM experiment_tags")
        con.execute("DELETE FROM experiments")
    con.close()
    os.replace(part, db)


def prepare(tmp_path_factory) -> Path:
    """The template of this test run (``mlflow_template/mlflow.db`` in the run's base temporary
    directory, common to the xdist workers): built here unless another worker holds the lock, in
    which case this one goes on at once (its stores are migrated as usual until the file appears)."""
    from learn.io import FileLock, LockedError

    base = tmp_path_factory.getbasetemp()
    root = base if os.environ.get("PYTEST_XDIST_WORKER") is None else base.parent
    db = root / "mlflow_template" / "mlflow.db"
    try:
        with FileLock(root / "mlflow_template.lock", what="the MLflow template store"):
            if not db.exists():
                build_template(db)
    except LockedError:
        pass
    return db


def seed_store(db) -> None:
    """Copy the template to ``db`` unless it exists (or its directory does not: MLflow's own error
    then stays that of a missing directory)."""
    template = os.environ.get(TEMPLATE_ENV)
    db = Path(db)
    if template and Path(template).is_file() and not db.exists() and db.parent.is_dir():
        shutil.copyfile(template, db)


def _sqlite_path(uri: str) -> Path | None:
    if not uri.startswith("sqlite:///"):
        return None
    path = uri[len("sqlite:///"):].split("?", 1)[0]
    return Path(path) if path and path != ":memory:" else None


def install(template: Path) -> None:
    """Seed every new sqlite store that MLflow opens in this process from ``template``."""
    from mlflow.store.tracking.sqlalchemy_store import SqlAlchemyStore

    os.environ[TEMPLATE_ENV] = str(template)
    if getattr(SqlAlchemyStore.__init__, "_seeded", False):
        return
    original = SqlAlchemyStore.__init__

    @functools.wraps(original)
    def __init__(self, db_uri, *args, **kwargs):
        path = _sqlite_path(db_uri)
        if path is not None:
            seed_store(path)
        original(self, db_uri, *args, **kwargs)

    __init__._seeded = True
    SqlAlchemyStore.__init__ = __init__
