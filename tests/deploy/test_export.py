"""scripts/export.py end to end: files, card, ONNX / .pt2 parity, dynamic batch, MLflow registry."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import onnxruntime as ort
import pytest
import torch

from learn.io import package_version
from tests.helpers.runs import FAKE_METRICS, HELDOUT, N_ANGLES, run_script

#: The tests of the export (deploy/conftest.py ``exp``) share one xdist worker, which builds it while the
#: other worker runs other tests instead of waiting for it (pyproject: --dist loadgroup).
pytestmark = pytest.mark.xdist_group("export")

#: Parity tolerances of the exported CNN against eager PyTorch (float32 on the same CPU).
TOL_MM, TOL_N = 1e-3, 0.5


def _heldout(exp, n=None):
    ds, rows = exp["dataset"], np.sort(exp["heldout_rows"])[:n]
    lab = ds.labels.iloc[rows]
    return (np.asarray(ds.strain[rows], np.float32), lab["pressure_kPa"].to_numpy(np.float32),
            lab["speed_kmh"].to_numpy(np.float32))


def _ort(path, strain, p, v):
    sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    names = [o.name for o in sess.get_outputs()]
    return dict(zip(names, sess.run(None, {"strain": strain, "pressure_kPa": p, "speed_kmh": v})))


def _eager(net, strain, p, v):
    with torch.no_grad():
        mean, std = net.predict_physical(torch.from_numpy(strain), torch.from_numpy(p),
                                         torch.from_numpy(v))
    return mean.numpy(), std.numpy()


def test_export_writes_every_file(exp):
    out = exp["out"]
    for name in ("cnn.onnx", "cnn.pt2", "cnn.int8.onnx", "cnn.card.json", "heldout_sample.npz",
                 "ridge.skops", "ridge.card.json"):
        assert (out / name).is_file(), name
    assert not list(out.glob(".*.tmp*")), "temporary files left behind"


def test_card_states_inputs_units_grid_ranges_metrics(exp):
    card = json.loads((exp["out"] / "cnn.card.json").read_text())
    assert [i["name"] for i in card["inputs"]] == ["strain", "pressure_kPa", "speed_kmh"]
    assert [i["unit"] for i in card["inputs"]] == ["-", "kPa", "km/h"]
    assert card["inputs"][0]["shape"] == ["batch", N_ANGLES]
    grid = card["inputs"][0]["angle_grid"]
    assert grid["start_rad"] == pytest.approx(-np.pi) and grid["step_rad"] == pytest.approx(2 * np.pi / N_ANGLES)
    assert [o["name"] for o in card["outputs"]] == ["tread_depth_mm", "load_N",
                                                    "tread_depth_std_mm", "load_std_N"]
    assert [o["unit"] for o in card["outputs"]] == ["mm", "N", "mm", "N"]
    # Ranges and wear levels are those of the training levels only.
    lab = exp["dataset"].labels
    held = [x for v in HELDOUT.values() for x in v]
    train = lab[~np.isin(lab["wear_mm"].round(3), held)]
    # The ranges are the configured sampling ranges (180..300 kPa, not the 182.3.. the draws of
    # the training levels reached); the observed extremes are kept alongside.
    sampling = exp["dataset"].manifest["config"]["sampling"]
    for key in ("pressure_kPa", "speed_kmh", "load_N"):
        assert card["training_ranges"][key] == [sampling[key]["min"], sampling[key]["max"]]
        assert card["training_ranges_observed"][key] == pytest.approx([train[key].min(), train[key].max()])
        assert card["training_ranges"][key][0] < card["training_ranges_observed"][key][0]
    assert not set(card["wear_levels_mm_train"]) & set(held)
    assert sorted(card["wear_levels_mm_train"]) == sorted(train["wear_mm"].round(3).unique())
    assert card["heldout_metrics"] == FAKE_METRICS
    assert card["package_version"] == package_version() and "mlflow_run_id" in card
    assert card["registry"]["model_uri"] == "models:/treadwear-cnn/1"
    size = (exp["out"] / "cnn.onnx").stat().st_size
    assert card["files"]["onnx"]["size_bytes"] == size


def test_onnx_matches_eager_pytorch_on_heldout_traces(exp):
    x = _heldout(exp)
    got = _ort(exp["out"] / "cnn.onnx", *x)
    mean, std = _eager(exp["net"], *x)
    assert np.max(np.abs(got["tread_depth_mm"] - mean[:, 0])) <= TOL_MM
    assert np.max(np.abs(got["load_N"] - mean[:, 1])) <= TOL_N
    assert np.max(np.abs(got["tread_depth_std_mm"] - std[:, 0])) <= TOL_MM
    assert np.max(np.abs(got["load_std_N"] - std[:, 1])) <= TOL_N
    # Not a constant graph: the traces move the outputs by far more than the tolerance.
    assert np.ptp(got["load_N"]) > 100 * TOL_N
    # The card reports the same parity.
    par = json.loads((exp["out"] / "cnn.card.json").read_text())["files"]["onnx"]["parity_vs_eager"]
    assert par["max_abs_diff_tread_depth_mm"] <= TOL_MM and par["max_abs_diff_load_N"] <= TOL_N


def test_scaling_lives_in_the_graph(exp):
    """Raw physical inputs in, physical units out: microstrain input gives other results."""
    strain, p, v = _heldout(exp, 4)
    phys = _ort(exp["out"] / "cnn.onnx", strain, p, v)
    mean, _ = _eager(exp["net"], strain, p, v)
    assert np.allclose(phys["load_N"], mean[:, 1], atol=TOL_N)
    assert 1000 < np.median(phys["load_N"]) < 10000  # newtons, not a standardised value
    wrong = _ort(exp["out"] / "cnn.onnx", strain * 1e6, p, v)
    assert not np.allclose(wrong["load_N"], phys["load_N"], atol=1.0)


@pytest.mark.parametrize("batch", [1, 3, 300])
def test_dynamic_batch_onnx_and_pt2(exp, batch):
    strain, p, v = _heldout(exp)
    idx = np.arange(batch) % len(strain)
    x = (strain[idx], p[idx], v[idx])
    got = _ort(exp["out"] / "cnn.onnx", *x)
    assert got["tread_depth_mm"].shape == (batch,)
    module = torch.export.load(str(exp["out"] / "cnn.pt2")).module()
    with torch.no_grad():
        pt = module(*(torch.from_numpy(a) for a in x))
    mean, _ = _eager(exp["net"], *x)
    assert np.max(np.abs(pt[0].numpy() - mean[:, 0])) <= TOL_MM
    assert np.max(np.abs(pt[1].numpy() - mean[:, 1])) <= TOL_N
    assert np.max(np.abs(got["load_N"] - mean[:, 1])) <= TOL_N


def test_int8_model_is_smaller_and_close(exp):
    x = _heldout(exp)
    full, q = exp["out"] / "cnn.onnx", exp["out"] / "cnn.int8.onnx"
    assert q.stat().st_size < full.stat().st_size
    got = _ort(q, *x)
    mean, _ = _eager(exp["net"], *x)
    assert np.max(np.abs(got["tread_depth_mm"] - mean[:, 0])) < 0.05
    assert np.max(np.abs(got["load_N"] - mean[:, 1])) < 25.0


@pytest.fixture
def registry(exp):
    import mlflow

    old = mlflow.get_tracking_uri(), mlflow.get_registry_uri()
    mlflow.set_tracking_uri(exp["tracking_uri"])
    mlflow.set_registry_uri(exp["tracking_uri"])
    yield mlflow
    mlflow.set_tracking_uri(old[0])
    mlflow.set_registry_uri(old[1])


def test_registry_round_trip(exp, registry):
    """The registered version is a pyfunc around cnn.onnx behind the alias champion: it answers like
    the graph, resamples another grid, flags the training range and refuses what predict refuses."""
    from mlflow.exceptions import MlflowException

    mlflow = registry
    model = mlflow.pyfunc.load_model("models:/treadwear-cnn@champion")
    sig = model.metadata.get_input_schema()
    assert sig.input_names() == ["strain", "pressure_kPa", "speed_kmh"]
    assert tuple(sig.inputs[0].shape) == (-1, -1)  # any angle count: resampled to the model's grid
    assert model.metadata.saved_input_example_info is not None
    strain, p, v = _heldout(exp, 5)
    out = model.predict({"strain": strain, "pressure_kPa": p, "speed_kmh": v})
    assert set(out) == {"tread_depth_mm", "load_N", "tread_depth_std_mm", "load_std_N", "out_of_training_range"}
    mean, _ = _eager(exp["net"], strain, p, v)
    assert np.max(np.abs(np.asarray(out["tread_depth_mm"]) - mean[:, 0])) <= TOL_MM
    assert np.max(np.abs(np.asarray(out["load_N"]) - mean[:, 1])) <= TOL_N
    # The same revolutions on a grid twice as fine (exact band-limited interpolation): same answer.
    fine = (np.fft.irfft(np.fft.rfft(strain, axis=1), 2 * N_ANGLES, axis=1) * 2).astype(np.float32)
    again = model.predict({"strain": fine, "pressure_kPa": p, "speed_kmh": v})
    assert np.max(np.abs(np.asarray(again["tread_depth_mm"]) - np.asarray(out["tread_depth_mm"]))) <= TOL_MM
    # Outside the training speeds (the card's range) but possible (< 400 km/h): predicted and flagged.
    top = json.loads((exp["out"] / "cnn.card.json").read_text())["training_ranges"]["speed_kmh"][1]
    fast = model.predict({"strain": strain, "pressure_kPa": p, "speed_kmh": np.full_like(v, top + 50.0)})
    assert all("speed_kmh" in flag for flag in fast["out_of_training_range"])
    with pytest.raises(MlflowException, match="microstrain"):
        model.predict({"strain": strain * 1e6, "pressure_kPa": p, "speed_kmh": v})
    client = mlflow.MlflowClient(exp["tracking_uri"], exp["tracking_uri"])
    version = client.get_model_version_by_alias("treadwear-cnn", "champion")
    assert str(version.version) == "1" and version.aliases == ["champion"]
    assert version.tags["interpolation.tread_depth_rmse_mm"] == "1.25"
    assert version.tags["extrapolation.tread_depth_rmse_mm"] == "2.5"
    assert version.tags["dataset.sha256"] == exp["dataset"].manifest["dataset_sha256"]
    assert version.tags["job_id"] == exp["job_id"]
    card = client.download_artifacts(version.run_id, "onnx_model_card/card.json")
    assert json.loads(open(card).read())["model"] == "cnn"
    exported_card = json.loads((exp["out"] / "cnn.card.json").read_text())
    assert exported_card["registry"]["alias_uri"] == "models:/treadwear-cnn@champion"


def test_feature_model_card_and_skops(exp):
    card = json.loads((exp["out"] / "ridge.card.json").read_text())
    assert card["n_angles"] == N_ANGLES and card["smooth_samples"] == 5
    assert card["columns"][-2:] == ["pressure_kPa", "speed_kmh"]
    assert card["files"]["skops"]["file"] == "ridge.skops"
    # skops, not pickle: the file is a zip archive with a schema.
    assert (exp["out"] / "ridge.skops").read_bytes()[:2] == b"PK"


@pytest.mark.parametrize("overrides, needle", [
    (["run_dir=/nonexistent/run"], "run_dir="),
    (["n_parity=0"], "n_parity"),
    (["tolerance.load_N=-1"], "tolerance.load_N"),
])
def test_export_refuses_bad_settings(tmp_path, overrides, needle):
    if overrides[0].startswith("n_parity") or overrides[0].startswith("tolerance"):
        overrides = [f"run_dir={tmp_path}", *overrides]
    res = run_script("export.py", *overrides, f"out_dir={tmp_path}/out", "registry.enabled=false")
    assert res.returncode != 0
    assert needle in res.stderr
    assert not (tmp_path / "out" / "cnn.onnx").exists()


def test_export_refuses_a_dir_without_models(tmp_path):
    res = run_script("export.py", f"run_dir={tmp_path}", f"out_dir={tmp_path}/out",
                     "registry.enabled=false")
    assert res.returncode == 2
    assert "runs.json" in res.stderr and "model/cnn.pt" in res.stderr


def test_card_path_names_the_model_not_the_format():
    from learn.deploy.card import card_path

    assert card_path("a/cnn.onnx") == Path("a/cnn.card.json")
    assert card_path("a/cnn.pt2") == Path("a/cnn.card.json")
    assert card_path("a/cnn.int8.onnx") == Path("a/cnn.card.json")


def test_unreachable_registry_fails_before_any_export(exp, tmp_path):
    """Issue 11 case 9: the registry's store is checked first, not after the export."""
    import socket

    from learn.config import ConfigError
    from learn.deploy.export_run import export_run

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        uri = f"http://127.0.0.1:{s.getsockname()[1]}"
    with pytest.raises(ConfigError, match=rf"^registry.tracking_uri='{uri}': the tracking server is not reachable"):
        export_run(exp["latest"], tmp_path / "out", registry={"name": "m", "tracking_uri": uri})
    assert not (tmp_path / "out").exists()
