"""Shared fixtures. ``_mlflow_template`` (autouse): new MLflow sqlite stores without the schema
migrations; ``tiny_dataset``: a real generated dataset (96 traces, 3 shards, 256 angles);
``tiny_drive_dataset``: a real drive dataset (4 drives of 60 s on 2 tyres, 2 shards, 256 angles)."""

import os

# One thread per process, set before numpy, scikit-learn or torch load their thread pools: `make test`
# runs 2 xdist workers on 2 cores, so a second OpenMP / BLAS thread per worker only oversubscribes
# the cores, and OpenMP threads that spin-wait for a descheduled peer cost 3-5x the CPU time
# (measured on the feature-model tests). Subprocesses of the tests inherit it.
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
# A subprocess running scripts/<name>.py has scripts/ first on sys.path, so it imports the installed
# `learn` (an editable install may point at another checkout): put this checkout first, for all of them.
_ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
os.environ["PYTHONPATH"] = os.pathsep.join([_ROOT, *filter(None, [os.environ.get("PYTHONPATH")])])

import pytest  # noqa: E402

from learn.data import make_tiny_dataset, make_tiny_drive_dataset, open_dataset  # noqa: E402
from tests.helpers import mlflow_store  # noqa: E402
from tests.helpers.shared import shared_dir  # noqa: E402


@pytest.fixture(scope="session", autouse=True)
def _mlflow_template(tmp_path_factory):
    """New MLflow sqlite stores start as copies of one migrated store (tests/helpers/mlflow_store.py)."""
    mlflow_store.install(mlflow_store.prepare(tmp_path_factory))


@pytest.fixture(scope="session")
def tiny_dataset(tmp_path_factory):
    """A :class:`learn.data.StrainDataset` made by the real pipeline with the default configs."""
    root = shared_dir(tmp_path_factory, "tiny", lambda p: make_tiny_dataset(p / "data", n_traces=96, seed=0))
    return open_dataset(root / "data")


@pytest.fixture(scope="session")
def tiny_drive_dataset(tmp_path_factory):
    """A drive-layout :class:`learn.data.StrainDataset` (``conf/generate_drives.yaml`` defaults)."""
    root = shared_dir(tmp_path_factory, "tiny_drives", lambda p: make_tiny_drive_dataset(
        p / "data", n_drives=4, seed=0, overrides=("tyres.drives_per_tyre=2",)))
    return open_dataset(root / "data")
