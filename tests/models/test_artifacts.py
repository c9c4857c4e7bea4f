"""learn.models.artifacts: run / job directory layout, resolve_models, saved feature models."""

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from learn.models.artifacts import (
    JobDir,
    RunDir,
    load_feature_model,
    load_predictor,
    resolve_models,
    save_feature_model,
)
from learn.models.estimators import ridge
from learn.models.features import FEATURE_COLUMNS, feature_frame


def random_features(n=40, seed=0) -> tuple[pd.DataFrame, np.ndarray]:
    rng = np.random.default_rng(seed)
    X = pd.DataFrame(rng.normal(size=(n, len(FEATURE_COLUMNS))), columns=list(FEATURE_COLUMNS))
    y = np.stack([5 + X.iloc[:, 0] + 0.1 * rng.normal(size=n), 4000 + 300 * X.iloc[:, 1]], axis=1)
    return X, y


@pytest.fixture(scope="module")
def fitted():
    X, y = random_features()
    return ridge(alpha=1.0, degree=1).fit(X, y)


def touch(path: Path, text: str = "") -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return path


def feature_run(root: Path, est, name="ridge", smooth=5, metrics=None) -> Path:
    save_feature_model(est, name, smooth, root)
    if metrics is not None:
        touch(root / "metrics.json", json.dumps(metrics))
    return root


# ------------------------------------------------------------------------------------- RunDir

def test_run_dir_layout(tmp_path):
    run = RunDir(str(tmp_path))
    assert isinstance(run.path, Path) and run.path == tmp_path
    assert run.config == tmp_path / "config.yaml"
    assert run.metrics == tmp_path / "metrics.json"
    assert run.predictions == tmp_path / "predictions.parquet"
    assert run.model_dir == tmp_path / "model"
    assert run.cnn == tmp_path / "model" / "cnn.pt"
    assert run.features_meta == tmp_path / "model" / "features.json"
    assert run.checkpoints == tmp_path / "checkpoints"
    assert run.skops("gpr") == tmp_path / "model" / "gpr.skops"
    assert RunDir(tmp_path) == run  # value semantics (frozen dataclass)


def test_run_dir_family_detection(tmp_path):
    run = RunDir(tmp_path)
    assert run.family is None and not run.is_finished
    touch(run.features_meta, json.dumps({"name": "gpr"}))
    assert run.family == "features"
    assert run.model_file() == tmp_path / "model" / "gpr.skops"
    assert run.model_name() == "gpr"  # from features.json while metrics.json is missing
    touch(run.cnn)
    assert run.family == "cnn"  # a CNN file wins
    assert run.model_file() == run.cnn
    run.model_dir.joinpath("cnn.pt").unlink()
    run.cnn.mkdir()  # a directory of that name is no model
    assert run.family == "features"


def test_run_dir_metrics_and_name(tmp_path):
    run = RunDir(tmp_path)
    touch(run.metrics, json.dumps({"name": "ridge_deg2", "family": "features"}))
    assert run.is_finished
    assert run.read_metrics() == {"name": "ridge_deg2", "family": "features"}
    assert run.model_name() == "ridge_deg2"


def test_read_metrics_error_names_the_directory(tmp_path):
    run_path = tmp_path / "train_xyz"
    run_path.mkdir()
    with pytest.raises(ValueError, match="train_xyz.*no metrics.json"):
        RunDir(run_path).read_metrics()


def test_model_file_error_without_model(tmp_path):
    with pytest.raises(FileNotFoundError, match=str(tmp_path.name)):
        RunDir(tmp_path).model_file()


# ------------------------------------------------------------------------- resolve / JobDir

def test_resolve_models_of_a_run_dir(tmp_path, fitted):
    run = feature_run(tmp_path / "train_ridge", fitted, metrics={"name": "ridge", "dataset": "/data/d"})
    assert resolve_models(run) == {"models": {"ridge": str(run / "model" / "ridge.skops")},
                                   "train_dirs": {"ridge": str(run)}, "dataset": "/data/d", "drive_dir": None}


def test_resolve_models_of_an_unfinished_run_dir(tmp_path, fitted):
    run = feature_run(tmp_path / "train", fitted, name="knn")
    assert resolve_models(run) == {"models": {"knn": str(run / "model" / "knn.skops")},
                                   "train_dirs": {"knn": str(run)}, "dataset": None, "drive_dir": None}


def test_job_dir_write_runs_round_trip(tmp_path, fitted):
    a = feature_run(tmp_path / "train_ridge", fitted, metrics={"name": "ridge"})
    b = feature_run(tmp_path / "train_other", fitted, name="other")
    job = JobDir(tmp_path / "runs" / "latest")
    assert job.runs == tmp_path / "runs" / "latest" / "runs.json"
    written = job.write_runs(tmp_path / "evaluate", {"ridge": a, "other": b}, "/data/d")
    assert written == job.runs and job.runs.is_file()
    assert json.loads(job.runs.read_text())["evaluate_dir"] == str((tmp_path / "evaluate").resolve())
    assert resolve_models(job.path) == {
        "models": {"ridge": str((a / "model" / "ridge.skops").resolve()),
                   "other": str((b / "model" / "other.skops").resolve())},
        "train_dirs": {"ridge": str(a.resolve()), "other": str(b.resolve())},
        "dataset": "/data/d", "drive_dir": None}


def test_job_dir_write_runs_refuses_run_without_model(tmp_path):
    (tmp_path / "empty").mkdir()
    with pytest.raises(FileNotFoundError, match="empty"):
        JobDir(tmp_path / "latest").write_runs(tmp_path, {"x": tmp_path / "empty"}, "/d")
    assert not (tmp_path / "latest" / "runs.json").exists()


def test_resolve_models_prefers_runs_json(tmp_path, fitted):
    # a directory that is both a job dir and a run dir resolves as the job (runs.json)
    run = feature_run(tmp_path, fitted)
    touch(tmp_path / "runs.json", json.dumps({"models": {"m": "/x.skops"}, "train_dirs": {"m": "/x"}}))
    assert resolve_models(run) == {"models": {"m": "/x.skops"}, "train_dirs": {"m": "/x"}, "dataset": None,
                                   "drive_dir": None}


def test_resolve_models_error_when_neither(tmp_path):
    d = tmp_path / "nothing_here"
    d.mkdir()
    touch(d / "metrics.json", "{}")  # finished but no model
    with pytest.raises(FileNotFoundError, match="nothing_here.*runs.json"):
        resolve_models(d)


# -------------------------------------------------------------------------- feature models

def test_save_feature_model_writes_model_and_meta(tmp_path, fitted):
    path = save_feature_model(fitted, "ridge", 7, tmp_path)
    assert path == tmp_path / "model" / "ridge.skops" and path.is_file()
    meta = json.loads((tmp_path / "model" / "features.json").read_text())
    assert meta == {"name": "ridge", "smooth_samples": 7, "columns": list(FEATURE_COLUMNS)}
    assert sorted(p.name for p in (tmp_path / "model").iterdir()) == ["features.json", "ridge.skops"]


def test_load_feature_model_round_trip(tmp_path, fitted):
    path = save_feature_model(fitted, "ridge", 5, tmp_path)
    loaded = load_feature_model(path)
    X, _ = random_features(n=10, seed=1)
    np.testing.assert_array_equal(loaded.predict(X), fitted.predict(X))


def test_load_predictor_round_trip_on_dataset(tmp_path, fitted, tiny_dataset):
    save_feature_model(fitted, "ridge", 3, tmp_path)
    name, family, predict = load_predictor(tmp_path)
    assert (name, family) == ("ridge", "features")
    idx = np.array([0, 5, 17, 40, 95])
    mean, std = predict(tiny_dataset, idx)
    assert std is None
    expected = fitted.predict(feature_frame(tiny_dataset, idx, smooth_samples=3)[list(FEATURE_COLUMNS)])
    assert mean.shape == (len(idx), 2)
    np.testing.assert_allclose(mean, expected, rtol=1e-12)
    # the smoothing of features.json is used: another smoothing gives other features
    other = fitted.predict(feature_frame(tiny_dataset, idx, smooth_samples=15)[list(FEATURE_COLUMNS)])
    assert not np.allclose(mean, other)


def test_load_predictor_without_model(tmp_path):
    with pytest.raises(ValueError, match="no model"):
        load_predictor(tmp_path)


class NotSklearn:
    """A stand-in for a type that no skops file of this project should contain."""

    def __init__(self):
        self.coef = np.zeros(3)


def test_load_feature_model_refuses_non_sklearn_types(tmp_path):
    import skops.io as sio

    path = tmp_path / "evil.skops"
    sio.dump({"model": NotSklearn()}, path)
    with pytest.raises(ValueError, match=r"NotSklearn.*refusing to load"):
        load_feature_model(path)


def test_load_feature_model_refuses_builtin_functions(tmp_path):
    import builtins

    import skops.io as sio
    from sklearn.preprocessing import FunctionTransformer

    path = tmp_path / "eval.skops"
    sio.dump(FunctionTransformer(func=builtins.eval), path)
    assert sio.get_untrusted_types(file=path) == ["builtins.eval"]
    with pytest.raises(ValueError, match="refusing to load"):
        load_feature_model(path)
