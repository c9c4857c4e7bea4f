"""Tyre lives end to end on tiny settings: fitting drives, a tiny NLL CNN, a life dataset of other
tyres, evaluate with ``drives.path`` + ``life.path`` (report ``life``), export ``tracker.json``, and
``scripts/predict.py ... tracker=`` with a resumed state giving the rows of one pass."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from learn.data import make_tiny_life_dataset, open_dataset
from learn.experiment.life import TYRE_COLUMNS, check_disjoint_tyres, split_tyres
from learn.experiment.report import validate_report
from tests.helpers.runs import predict_app, predict_in_process
from tests.helpers.training import DRIVES_SEED, LIFE

#: One worker runs this module and test_drives.py, so that their fixture (drive data, a trained CNN, an
#: evaluation, an export) is made once (pyproject: --dist loadgroup).
pytestmark = pytest.mark.xdist_group("drive-evaluation")


@pytest.fixture(scope="module")
def data(drive_life):
    """(root, the fitting drives, the life dataset)."""
    return drive_life["tmp"], drive_life["drives"], drive_life["life"]


@pytest.fixture(scope="module")
def evaluated(drive_life):
    return drive_life["report"], drive_life["latest"], drive_life["tmp"]


def test_report_has_the_life_section(evaluated, data):
    report, latest, tmp = evaluated
    on_disk = json.loads((latest / "report.json").read_text())
    validate_report(on_disk)
    life = on_disk["life"]
    for part in ("by_life_fraction", "without_installation"):
        assert set(life[part]) == {"0.25", "0.5", "0.75"}
        for m in life[part].values():
            assert {"tread_depth_rmse_mm", "coverage_90", "forecast_error_pct"} <= set(m)
    calib = set(life["calibration"]["tyres"])
    assert life["n_tyres"] + len(calib) == 6 and life["calibration"]["n_tyres"] == len(calib) >= 3
    per = pd.read_parquet(tmp / "evaluate" / "life" / "per_drive.parquet")
    assert not calib & set(per["estimate_tyre_id"])  # calibration tyres are never scored
    assert "Tyre lives" in (latest / "report.md").read_text()
    for fig in ("life_tracks.png", "life_error_vs_odometer.png"):
        assert (tmp / "evaluate" / fig).stat().st_size > 1000
    tracker = json.loads((tmp / "evaluate" / "drive" / "tracker.json").read_text())
    assert tracker["kind"] == "tyre_tracker" and tracker["new_depth_mm"] == pytest.approx(10.76)


def test_life_tyres_never_reach_fitting(data, tmp_path):
    _, fit, life = data
    life_lab, fit_lab = open_dataset(life).labels, open_dataset(fit).labels
    check_disjoint_tyres(life_lab, fit_lab, life, fit)  # other seed: other tyres
    same = make_tiny_life_dataset(tmp_path / "same", n_tyres=2, seed=DRIVES_SEED, duration_s=30.0, overrides=LIFE)
    with pytest.raises(ValueError, match="shares .* tyre"):  # the fitting dataset's seed: its tyres
        check_disjoint_tyres(same.labels, fit_lab, tmp_path / "same", fit)
    assert set(TYRE_COLUMNS) <= set(life_lab.columns)
    calib, scored = split_tyres(np.arange(10), 0.5, seed=0)
    assert not set(calib) & set(scored) and len(calib) == 5 and len(scored) == 5


@pytest.mark.slow  # the export of the evaluated runs: `make test-slow`
def test_export_and_tracked_predictions_resume_like_one_pass(drive_life_export, tmp_path, capsys):
    out, summary = drive_life_export
    assert (out / "tracker.json").is_file() and summary["tracker"]["sample"].endswith("heldout_life_sample.npz")
    with np.load(out / "heldout_life_sample.npz") as z:
        arrays = {k: z[k] for k in z.files}
    order = np.lexsort((arrays["odometer_km"], arrays["tyre_id"]))
    arrays = {k: v[order] for k, v in arrays.items()}
    first_drives = pd.Series(arrays["drive_id"]).groupby(arrays["tyre_id"]).transform(
        lambda d: d.isin(d.unique()[:3])).to_numpy()
    parts = {"all": np.ones(len(first_drives), bool), "a": first_drives, "b": ~first_drives}
    for name, sel in parts.items():
        np.savez(tmp_path / f"{name}.npz", **{k: v[sel] for k, v in arrays.items()})

    app = predict_app()  # scripts/predict.py's task, in this process

    def predict(name, **state):
        code, _, err = predict_in_process(app, capsys, model=out / "drive.onnx", tracker=out / "tracker.json",
                                          input=tmp_path / f"{name}.npz", output=tmp_path / f"{name}.csv", **state)
        assert code == 0, err
        return pd.read_csv(tmp_path / f"{name}.csv")

    whole = predict("all")
    assert list(whole.columns[:7]) == ["tyre_id", "drive_id", "odometer_km", "tread_depth_mm", "tread_depth_lo_mm",
                                       "tread_depth_hi_mm", "wear_rate_mm_per_1000km"]
    assert {"odometer_at_wear_5mm_km", "odometer_at_wear_5mm_lo_km", "odometer_at_wear_5mm_hi_km"} <= set(whole.columns)
    assert len(whole) == len(np.unique(arrays["drive_id"])) and (whole["wear_rate_mm_per_1000km"] >= 0).all()
    predict("a", state_out=tmp_path / "state.json")
    later = predict("b", state_in=tmp_path / "state.json")
    pd.testing.assert_frame_equal(later, whole[whole["drive_id"].isin(later["drive_id"])].reset_index(drop=True))
    code, _, err = predict_in_process(app, capsys, model=out / "drive.onnx", tracker=out / "tracker.json",
                                      input=tmp_path / "b.npz", output=tmp_path / "c.csv",
                                      state_in=tmp_path / "state.json", state_out=tmp_path / "state.json")
    assert code == 2 and "never overwritten" in err and not (tmp_path / "c.csv").exists()
