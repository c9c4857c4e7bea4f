"""learn.experiment.report: schema check, summary table, report.json / report.md written atomically."""

import copy
import json
import math

import pandas as pd
import pytest

from learn.experiment.metrics import summarise
from learn.experiment.report import REQUIRED_SET_KEYS, summary_table, validate_report, write_report
from learn.io import is_temp_file

HELDOUT = {"interpolation": [1.5, 3.0], "extrapolation": [6.0]}


def set_metrics(wear_mm) -> dict:
    """Real metrics of a small prediction frame (one wear level: tread-depth R^2 is NaN)."""
    f = pd.DataFrame({"tread_depth_mm": [7.0, 7.0, 7.0], "tread_depth_pred_mm": [7.5, 6.0, 7.25],
                      "load_N": [3000.0, 4000.0, 5000.0], "load_pred_N": [3300.0, 4000.0, 4500.0],
                      "wear_mm": [wear_mm] * 3, "slip_ratio": [-0.05, 0.0, 0.05]})
    return summarise(f, slip_bins=[-0.1, 0.0, 0.1], load_bins_N=[0, 4500, 9000])


def report() -> dict:
    sets = {"val": set_metrics(0.5), "interpolation": set_metrics(1.5), "extrapolation": set_metrics(6.0)}
    return {"heldout": copy.deepcopy(HELDOUT), "train_levels_mm": [0.0, 0.5, 4.5],
            "models": {"ridge": copy.deepcopy(sets), "cnn": copy.deepcopy(sets)},
            "runs": {"ridge": {"run_dir": "/runs/ridge", "mlflow_run_id": "abc123", "train_time_s": 1.25,
                               "peak_memory_MB": 300.0}},
            "dataset": "/data/tiny"}


# --------------------------------------------------------------------------------- validate

def test_valid_report_passes():
    r = report()
    assert math.isnan(r["models"]["ridge"]["interpolation"]["tread_depth_r2"])  # NaN is allowed
    validate_report(r)


@pytest.mark.parametrize("key", ["heldout", "models"])
def test_rejects_missing_top_level_key(key):
    r = report()
    del r[key]
    with pytest.raises(ValueError, match=f"lacks '{key}'"):
        validate_report(r)


@pytest.mark.parametrize("set_name", ["interpolation", "extrapolation"])
@pytest.mark.parametrize("levels", [None, [], "6.0", [6.0, "x"], {"a": 6.0}])
def test_rejects_missing_or_malformed_heldout_levels(set_name, levels):
    r = report()
    if levels is None:
        del r["heldout"][set_name]
    else:
        r["heldout"][set_name] = levels
    with pytest.raises(ValueError, match=f"report.heldout.{set_name} must be a non-empty list"):
        validate_report(r)


@pytest.mark.parametrize("set_name", ["interpolation", "extrapolation"])
def test_rejects_model_missing_heldout_set(set_name):
    r = report()
    del r["models"]["cnn"][set_name]
    with pytest.raises(ValueError, match=f"report.models.cnn lacks held-out set '{set_name}'"):
        validate_report(r)


def test_rejects_set_missing_keys_and_names_them():
    r = report()
    for k in ("load_r2", "by_wear_mm"):
        del r["models"]["ridge"]["extrapolation"][k]
    with pytest.raises(ValueError, match=r"report.models.ridge.extrapolation lacks \['load_r2', 'by_wear_mm'\]"):
        validate_report(r)


@pytest.mark.parametrize("key", REQUIRED_SET_KEYS)
def test_every_required_key_is_checked(key):
    r = report()
    del r["models"]["ridge"]["interpolation"][key]
    with pytest.raises(ValueError, match=key):
        validate_report(r)


def test_invalid_val_set_rejected_before_anything_is_written(tmp_path):
    r = report()
    del r["models"]["ridge"]["val"]["n_traces"]
    with pytest.raises(ValueError):
        write_report(r, tmp_path / "out")
    assert not (tmp_path / "out" / "report.json").exists()


# ------------------------------------------------------------------------------ summary table

def test_summary_table_one_row_per_model_and_set():
    r = report()
    lines = summary_table(r).splitlines()
    assert lines[0].startswith("| model | set | levels [mm] | n |") and lines[1].startswith("|---|")
    rows = [[c.strip() for c in line.strip("|").split("|")] for line in lines[2:]]
    assert [(row[0], row[1]) for row in rows] == [(m, s) for m in ("ridge", "cnn")
                                                  for s in ("val", "interpolation", "extrapolation")]
    by = {(row[0], row[1]): row for row in rows}
    m = r["models"]["cnn"]["extrapolation"]
    row = by[("cnn", "extrapolation")]
    assert row[2] == "[6.0]" and by[("cnn", "val")][2] == "train levels"
    assert row[3] == str(m["n_traces"]) == "3"
    assert row[4] == f"{m['tread_depth_rmse_mm']:.3f}"
    assert row[8] == "nan"  # tread-depth R^2 of one wear level
    assert row[9] == f"{m['load_rmse_N']:.1f}" and row[10] == f"{m['load_rmse_pct']:.2f}"


# ------------------------------------------------------------------------------------ write

def test_write_report_json_markdown_and_no_temp_files(tmp_path):
    r = report()
    out = tmp_path / "new" / "dir"
    jpath, mpath = write_report(r, out, notes="a note")
    assert (jpath, mpath) == (out / "report.json", out / "report.md")
    assert sorted(p.name for p in out.iterdir()) == ["report.json", "report.md"]
    assert not any(is_temp_file(p) for p in tmp_path.rglob("*"))

    back = json.loads(jpath.read_text())  # NaN is written as NaN and read back
    assert math.isnan(back["models"]["ridge"]["interpolation"]["tread_depth_r2"])
    assert back["heldout"] == HELDOUT
    assert back["models"]["cnn"]["extrapolation"]["tread_depth_rmse_mm"] == \
        r["models"]["cnn"]["extrapolation"]["tread_depth_rmse_mm"]
    assert back["models"]["cnn"]["val"]["by_wear_mm"][0]["bin"] == "0.5"
    validate_report(back)

    md = mpath.read_text()
    assert summary_table(r) in md
    assert "`/data/tiny`" in md and "a note" in md and "abc123" in md
    assert "### ridge / extrapolation" in md and "### ridge / val" not in md


def test_write_report_refuses_invalid_report_and_writes_nothing(tmp_path):
    r = report()
    del r["models"]["ridge"]["extrapolation"]
    with pytest.raises(ValueError, match="extrapolation"):
        write_report(r, tmp_path / "out")
    assert list(tmp_path.rglob("*")) == []


def test_write_report_overwrites_previous_report(tmp_path):
    r = report()
    write_report(r, tmp_path)
    r["dataset"] = "/data/other"
    write_report(r, tmp_path)
    assert json.loads((tmp_path / "report.json").read_text())["dataset"] == "/data/other"
    assert "`/data/other`" in (tmp_path / "report.md").read_text()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["report.json", "report.md"]
