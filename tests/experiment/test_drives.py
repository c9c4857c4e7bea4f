"""Drive-level evaluation end to end on tiny settings: drive data, a tiny NLL CNN, evaluate with
``drives.path``, export ``drive.onnx``, and ``scripts/predict.py``'s task writing one row per drive
(the shared ``drive_life`` fixture of conftest.py)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from learn.experiment.report import validate_report
from tests.helpers.runs import predict_app, predict_in_process

#: One worker runs this module and test_life.py, so that their fixture (drive data, a trained CNN, an
#: evaluation, an export) is made once (pyproject: --dist loadgroup).
pytestmark = pytest.mark.xdist_group("drive-evaluation")


@pytest.fixture(scope="module")
def drives(drive_life):
    return drive_life["drives"]


@pytest.fixture(scope="module")
def evaluated(drive_life):
    return drive_life["report"], drive_life["latest"], drive_life["tmp"]


def test_report_has_the_drives_section(evaluated, drives):
    report, latest, _ = evaluated
    on_disk = json.loads((latest / "report.json").read_text())
    validate_report(on_disk)
    d = on_disk["drives"]
    assert d["duration_s"] == 300
    labels = pd.read_parquet(drives / "labels.parquet")
    for set_name, levels in on_disk["heldout"].items():
        sec = d[set_name]
        tyres = labels[labels["wear_mm"].round(3).isin(levels)]["drive_id"].nunique()
        assert sec["n_drives"] == tyres > 0  # every drive of a held-out level, and only those
        assert set(sec["by_duration_s"]) == {"60", "300", "600", "1800"}
        assert set(sec["by_model"]) == {"fusion", "strata", "learned"}
        assert 0.0 <= sec["coverage_90"] <= 1.0 and np.isfinite(sec["tread_depth_rmse_mm"])
    per = pd.read_parquet(latest.parent / "evaluate" / "drive" / "per_drive.parquet")
    # longer drives give the fusion more revolutions, never fewer
    f = per[(per.model == "fusion") & (per.set == "interpolation")]
    n = f.groupby("duration_s")["n_traces"].sum()
    assert n.is_monotonic_increasing
    md = (latest / "report.md").read_text()
    assert "## Drives" in md
    drives_section = md.split("## Drives")[1].split("\n## ")[0]
    for fig in ("drive_rmse_vs_duration.png", "drive_calibration.png", "drive_error_by_group.png"):
        assert (latest.parent / "evaluate" / fig).stat().st_size > 1000
        # embedded in the drive section, and copied next to report.md in runs/latest
        assert f"](figures/{fig})" in drives_section
        assert (latest / "figures" / fig).read_bytes() == (latest.parent / "evaluate" / fig).read_bytes()
    # the fleet breakdown: every group of the held-out-level drives, held-out vehicles counted apart
    first = labels[labels["wear_mm"].round(3).isin([x for v in on_disk["heldout"].values() for x in v])] \
        .groupby("drive_id").first()
    for group in ("vehicle_class", "wheel_position", "payload_band", "cycle"):
        values = d["by_group"][group]
        assert sum(v["n_drives"] for v in values.values()) == len(first)
        if group in first:
            assert set(values) == set(first[group].astype(str))
    held = first["vehicle_class"].isin(d["heldout_vehicle_classes"]) | \
        first["wheel_position"].isin(d["heldout_wheel_positions"])
    assert d["heldout_vehicles"]["n_drives"] == int(held.sum())
    assert d["in_distribution"]["n_drives"] == int((~held).sum())
    # nothing impossible: every estimate and interval end within 0 .. the new depth
    assert ((per["tread_depth_lo_mm"] >= 0) & (per["tread_depth_hi_mm"] <= d["new_depth_mm"])).all()
    assert set(per["estimator"]) <= {"fusion", "strata", "learned"}


def test_no_heldout_drive_reaches_calibration(evaluated, drives):
    _, latest, _ = evaluated
    fusion = json.loads((latest.parent / "evaluate" / "drive" / "fusion.json").read_text())
    assert fusion["variance_scale"] > 0 and fusion["tyre_std_mm"] >= 0 and fusion["slope"] > 0
    report = json.loads((latest / "report.json").read_text())
    d = report["drives"]
    labels = pd.read_parquet(drives / "labels.parquet")
    held = {round(x, 3) for v in report["heldout"].values() for x in v}
    train = labels[~labels["wear_mm"].round(3).isin(held)]
    fitted = train[~train["vehicle_class"].isin(d["heldout_vehicle_classes"])
                   & ~train["wheel_position"].isin(d["heldout_wheel_positions"])]
    assert 0 < len(fitted) < len(train)  # the tiny fleet has held-out cars among its training-level tyres
    assert d["n_fit_tyres"] + d["n_val_tyres"] == fitted["tyre_id"].nunique()  # exactly those, no other
    assert d["estimator"] in ("fusion", "strata")  # chosen among the mix-invariant ones
    assert d["validation_rmse_mm"][d["estimator"]] == min(d["validation_rmse_mm"][k] for k in ("fusion", "strata"))
    runs = json.loads((latest / "runs.json").read_text())
    assert Path(runs["drive_dir"]).name == "drive"


@pytest.mark.slow  # the export of the evaluated runs: `make test-slow`
def test_drive_export_and_per_drive_predictions(drive_life_export, tmp_path, capsys):
    out, summary = drive_life_export
    assert summary["drive"]["parity_mm"] < 1e-3
    card = json.loads((out / "drive.card.json").read_text())
    assert card["kind"] == "drive" and "validity_range" in card
    pred = tmp_path / "drives.csv"
    code, _, err = predict_in_process(predict_app(), capsys, model=out / "drive.onnx",
                                      input=out / "heldout_drives_sample.npz", output=pred)
    assert code == 0, err
    frame = pd.read_csv(pred)
    with np.load(out / "heldout_drives_sample.npz") as z:
        ids, n = np.unique(z["drive_id"], return_counts=True)
    assert list(frame.columns[:5]) == ["drive_id", "tread_depth_mm", "tread_depth_lo_mm", "tread_depth_hi_mm",
                                       "n_traces"]
    assert sorted(frame["drive_id"]) == sorted(ids) and sorted(frame["n_traces"]) == sorted(n)
    assert (frame["tread_depth_lo_mm"] <= frame["tread_depth_mm"]).all()
    assert (frame["tread_depth_mm"] <= frame["tread_depth_hi_mm"]).all()
    assert (frame["tread_depth_lo_mm"] >= 0).all() and (frame["tread_depth_hi_mm"] <= card["new_depth_mm"]).all()
    assert set(frame["estimator"]) <= {card["estimator"], "fusion"} and frame["in_range"].dtype == bool
