"""learn.tracking: URI precedence and normalisation, experiments, params, metric logging (tmp sqlite store)."""

import math

import numpy as np
import pytest

from learn.tracking import DEFAULT_TRACKING_URI, experiment_id, log_metrics, params, tracking_uri

# ------------------------------------------------------------------------------ tracking_uri


def test_explicit_uri_beats_environment(monkeypatch, tmp_path):
    monkeypatch.setenv("MLFLOW_TRACKING_URI", "http://127.0.0.1:5001")
    assert tracking_uri(f"sqlite:///{tmp_path}/a.db") == f"sqlite:///{tmp_path.resolve()}/a.db"


def test_environment_beats_default(monkeypatch):
    monkeypatch.setenv("MLFLOW_TRACKING_URI", "http://127.0.0.1:5001")
    assert tracking_uri() == "http://127.0.0.1:5001"
    assert tracking_uri(None) == "http://127.0.0.1:5001"
    assert tracking_uri("") == "http://127.0.0.1:5001"  # an empty config value means "not set"


def test_default_is_sqlite_in_working_directory_made_absolute(monkeypatch, tmp_path):
    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
    monkeypatch.chdir(tmp_path)
    assert DEFAULT_TRACKING_URI == "sqlite:///mlflow.db"
    assert tracking_uri() == f"sqlite:///{tmp_path.resolve()}/mlflow.db"


def test_relative_sqlite_path_becomes_absolute(monkeypatch, tmp_path):
    monkeypatch.chdir(tmp_path)
    uri = tracking_uri("sqlite:///sub/dir/store.db")
    assert uri == f"sqlite:///{tmp_path.resolve()}/sub/dir/store.db"
    assert uri.startswith("sqlite:////")  # four slashes: an absolute path
    monkeypatch.setenv("MLFLOW_TRACKING_URI", "sqlite:///env.db")
    assert tracking_uri() == f"sqlite:///{tmp_path.resolve()}/env.db"  # the env value too


def test_absolute_sqlite_http_and_file_uris_pass_unchanged(monkeypatch, tmp_path):
    monkeypatch.chdir(tmp_path)
    for uri in ("sqlite:////data/mlflow.db", "http://127.0.0.1:5000", "https://mlflow.example.org/x",
                "file:///data/mlruns", "databricks://profile"):
        assert tracking_uri(uri) == uri


def test_plain_path_becomes_absolute_file_uri(monkeypatch, tmp_path):
    monkeypatch.chdir(tmp_path)
    assert tracking_uri("mlruns") == (tmp_path / "mlruns").resolve().as_uri()


def test_uri_does_not_depend_on_later_chdir(monkeypatch, tmp_path):
    monkeypatch.chdir(tmp_path)
    uri = tracking_uri("sqlite:///m.db")
    (tmp_path / "elsewhere").mkdir()
    monkeypatch.chdir(tmp_path / "elsewhere")
    assert tracking_uri(uri) == uri


# ------------------------------------------------------------------------------------ params

def test_params_flattens_nested_dict_to_strings():
    p = params({"model": {"name": "ridge", "alpha": 0.5, "degree": 2, "opt": None, "flag": True},
                "heldout": {"extrapolation": [6.0], "pair": (1, 2)}, "seed": 0})
    assert p == {"model.name": "ridge", "model.alpha": "0.5", "model.degree": "2", "model.opt": "None",
                 "model.flag": "True", "heldout.extrapolation": "[6.0]", "heldout.pair": "[1, 2]",
                 "seed": "0"}
    assert all(isinstance(v, str) for v in p.values())


def test_params_resolves_omegaconf_and_truncates_long_values():
    from omegaconf import OmegaConf

    cfg = OmegaConf.create({"a": {"b": 3, "c": "${a.b}", "l": [1, {"x": 2}]}, "long": "x" * 7000,
                            "long_list": list(range(3000))})
    p = params(cfg)
    assert p["a.b"] == "3"
    assert p["a.c"] == "3"  # interpolation resolved, not "${a.b}"
    assert p["a.l"] == '[1, {"x": 2}]'  # a ListConfig becomes JSON
    assert p["long"] == "x" * 6000
    assert len(p["long_list"]) == 6000 and p["long_list"].startswith("[0, 1, 2")
    assert set(p) == {"a.b", "a.c", "a.l", "long", "long_list"}


# ------------------------------------------------------------------ a tmp sqlite store (MLflow)

@pytest.fixture(scope="module")
def store(tmp_path_factory):
    """One sqlite store for this module, set as MLflow's URI and restored afterwards."""
    import mlflow
    from mlflow.tracking._tracking_service import utils

    root = tmp_path_factory.mktemp("mlflow")
    uri = f"sqlite:///{root}/mlflow.db"
    before = utils._tracking_uri
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("MLFLOW_TRACKING_URI", uri)  # restored (or removed) on exit
        mlflow.set_tracking_uri(uri)
        try:
            yield {"uri": uri, "root": root, "client": mlflow.MlflowClient(tracking_uri=uri)}
        finally:
            while mlflow.active_run():
                mlflow.end_run()
            utils._tracking_uri = before


def test_experiment_id_creates_once_and_returns_same_id(store):
    art = store["root"] / "artifacts"
    first = experiment_id("test-tracking-exp", str(art))
    assert experiment_id("test-tracking-exp") == first
    assert experiment_id("test-tracking-exp", str(store["root"] / "other")) == first  # not re-created
    exps = [e for e in store["client"].search_experiments() if e.name == "test-tracking-exp"]
    assert [e.experiment_id for e in exps] == [first]
    assert exps[0].artifact_location == art.resolve().as_uri()
    assert experiment_id("test-tracking-exp-2", str(art / "2")) != first


def test_log_metrics_skips_non_finite_and_logs_wear_rows(store):
    import mlflow

    exp = experiment_id("test-tracking-metrics", str(store["root"] / "artifacts-m"))
    metrics = {
        "interpolation": {"n_traces": 16, "tread_depth_rmse_mm": 1.25, "tread_depth_r2": float("nan"),
                          "load_rmse_pct": math.inf, "load_bias_N": -math.inf, "name": "ridge",
                          "by_slip_ratio": [{"bin": "[0, 1)", "tread_depth_rmse_mm": 9.0}],
                          "by_wear_mm": [{"bin": "1.5", "tread_depth_rmse_mm": 0.5, "load_rmse_pct": 2.0},
                                         {"bin": "3", "tread_depth_rmse_mm": 0.75, "load_rmse_pct": 4.5}]},
        "val": {"tread_depth_rmse_mm": 0.1},
    }
    with mlflow.start_run(experiment_id=exp) as run:
        log_metrics(metrics)
    logged = store["client"].get_run(run.info.run_id).data.metrics
    assert logged == {
        "interpolation/n_traces": 16.0,
        "interpolation/tread_depth_rmse_mm": 1.25,
        "interpolation/wear_1.5mm/tread_depth_rmse_mm": 0.5,
        "interpolation/wear_1.5mm/load_rmse_pct": 2.0,
        "interpolation/wear_3mm/tread_depth_rmse_mm": 0.75,
        "interpolation/wear_3mm/load_rmse_pct": 4.5,
        "val/tread_depth_rmse_mm": 0.1,
    }


def test_log_metrics_skips_non_finite_wear_rows(store):
    import mlflow

    exp = experiment_id("test-tracking-metrics", str(store["root"] / "artifacts-m"))
    with mlflow.start_run(experiment_id=exp) as run:
        log_metrics({"val": {"by_wear_mm": [{"bin": "0", "tread_depth_rmse_mm": float("nan"),
                                             "load_rmse_pct": 2.0}]}})
    logged = store["client"].get_run(run.info.run_id).data.metrics
    assert logged == {"val/wear_0mm/load_rmse_pct": 2.0}


def test_logged_dataset_schema_is_mlflows_own_inference():
    """The fast schema (types from the first rows, required from a vectorised NaN check) equals
    MLflow's inference over every value, for numbers, strings, categories, ints and missing values."""
    import pandas as pd
    from mlflow.types.utils import _infer_schema

    from learn.tracking import mlflow_dataset

    n = 600
    labels = pd.DataFrame({"wear_mm": np.linspace(0, 6, n), "tyre_id": np.arange(n),
                           "regime": pd.Categorical(np.where(np.arange(n) % 3, "cruise", "brake")),
                           "note": ["a"] * n, "flag": np.arange(n) % 2 == 0,
                           "late_gap": np.r_[np.ones(n - 1), np.nan]})  # missing only after the first rows
    ds = mlflow_dataset("/tmp/x", labels, {"name": "d", "dataset_sha256": "0" * 64})
    frame = labels.assign(regime=labels["regime"].astype(str))
    assert ds.schema.to_dict() == _infer_schema(frame).to_dict()
    assert [c["required"] for c in ds.schema.to_dict()] == [True, True, True, True, True, False]
