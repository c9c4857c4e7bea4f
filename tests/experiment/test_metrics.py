"""learn.experiment.metrics against hand-computed values: overall metrics, breakdowns, summary, frames."""

import math

import numpy as np
import pandas as pd
import pytest

from learn.experiment.metrics import (
    CONTEXT_COLUMNS,
    METRIC_KEYS,
    breakdown,
    prediction_frame,
    regression_metrics,
    summarise,
)

# Tread depth: errors (0.5, -0.5, 0, 1); load: errors (200, -400, 0, 500) N = (10, -10, 0, 10) %.
TD, TD_PRED = [5.0, 6.0, 7.0, 8.0], [5.5, 5.5, 7.0, 9.0]
LOAD, LOAD_PRED = [2000.0, 4000.0, 5000.0, 5000.0], [2200.0, 3600.0, 5000.0, 5500.0]
EXPECTED = {
    "n_traces": 4,
    "tread_depth_rmse_mm": math.sqrt((0.25 + 0.25 + 0 + 1) / 4),
    "tread_depth_mae_mm": 0.5,
    "tread_depth_bias_mm": 0.25,
    "tread_depth_p95_abs_error_mm": 0.5 + 0.85 * (1.0 - 0.5),  # sorted |e| = 0, .5, .5, 1; rank 2.85
    "tread_depth_r2": 1 - 1.5 / 5.0,  # SS_res 1.5, SS_tot 5
    "load_rmse_N": math.sqrt((200**2 + 400**2 + 0 + 500**2) / 4),
    "load_rmse_pct": 100 * math.sqrt((0.1**2 + 0.1**2 + 0 + 0.1**2) / 4),
    "load_mae_N": (200 + 400 + 0 + 500) / 4,
    "load_bias_N": (200 - 400 + 0 + 500) / 4,
    "load_r2": 1 - 450_000 / 6_000_000,  # SS_res 4.5e5, SS_tot 6e6
}


def frame(**extra) -> pd.DataFrame:
    return pd.DataFrame({"tread_depth_mm": TD, "tread_depth_pred_mm": TD_PRED, "load_N": LOAD,
                         "load_pred_N": LOAD_PRED, **extra})


# --------------------------------------------------------------------------- regression_metrics

def test_regression_metrics_hand_computed():
    m = regression_metrics(frame())
    assert tuple(m) == METRIC_KEYS
    assert m["n_traces"] == 4 and isinstance(m["n_traces"], int)
    for k, v in EXPECTED.items():
        assert m[k] == pytest.approx(v, rel=1e-12, abs=1e-12), k
    assert all(type(v) in (int, float) for v in m.values())  # plain numbers (JSON-ready)


def test_regression_metrics_bias_sign_is_prediction_minus_truth():
    f = frame()
    f["tread_depth_pred_mm"] = f["tread_depth_mm"] - 0.3
    f["load_pred_N"] = f["load_N"] * 1.05
    m = regression_metrics(f)
    assert m["tread_depth_bias_mm"] == pytest.approx(-0.3)
    assert m["tread_depth_rmse_mm"] == pytest.approx(0.3)
    assert m["load_rmse_pct"] == pytest.approx(5.0)  # relative to each trace's own load
    assert m["load_bias_N"] == pytest.approx(0.05 * np.mean(LOAD))


def test_regression_metrics_perfect_prediction():
    f = frame(tread_depth_pred_mm=TD, load_pred_N=LOAD)
    m = regression_metrics(f)
    for k in ("tread_depth_rmse_mm", "tread_depth_mae_mm", "tread_depth_bias_mm",
              "tread_depth_p95_abs_error_mm", "load_rmse_N", "load_rmse_pct", "load_mae_N", "load_bias_N"):
        assert m[k] == 0.0, k
    assert m["tread_depth_r2"] == 1.0 and m["load_r2"] == 1.0


def test_r2_is_nan_for_constant_truth_only():
    f = frame(tread_depth_mm=[7.0] * 4)
    m = regression_metrics(f)
    assert math.isnan(m["tread_depth_r2"])
    assert m["load_r2"] == pytest.approx(EXPECTED["load_r2"])  # the other target is unaffected
    assert m["tread_depth_rmse_mm"] > 0
    # constant up to float rounding (one wear level read back from float32) is still constant
    f = frame(tread_depth_mm=np.float32(7.1) + np.array([0, 1e-13, -1e-13, 0]))
    assert math.isnan(regression_metrics(f)["tread_depth_r2"])
    f = frame(load_N=[4000.0] * 4)
    assert math.isnan(regression_metrics(f)["load_r2"])


@pytest.mark.parametrize("col", ["tread_depth_mm", "tread_depth_pred_mm", "load_N", "load_pred_N"])
def test_regression_metrics_missing_column_named(col):
    with pytest.raises(ValueError, match=col):
        regression_metrics(frame().drop(columns=[col]))


def test_regression_metrics_empty_frame():
    with pytest.raises(ValueError, match="empty"):
        regression_metrics(frame().iloc[:0])


# ----------------------------------------------------------------------------------- breakdown

def test_breakdown_by_edges_half_open_and_skips_empty_bins():
    inside, outside = frame(x=[0.0, 0.5, 1.0, 3.5]), frame(x=[4.0, -0.1, 4.0, 9.0])
    f = pd.concat([inside, outside], ignore_index=True)
    rows = breakdown(f, "x", [0, 1, 2, 3, 4])
    assert [r["bin"] for r in rows] == ["[0, 1)", "[1, 2)", "[3, 4)"]  # [2, 3) is empty
    assert [(r["low"], r["high"]) for r in rows] == [(0.0, 1.0), (1.0, 2.0), (3.0, 4.0)]
    assert [r["n_traces"] for r in rows] == [2, 1, 1]  # 4.0 (= last edge), -0.1 and 9 fall in no bin
    for r, part in zip(rows, (f.iloc[[0, 1]], f.iloc[[2]], f.iloc[[3]]), strict=True):
        expected = regression_metrics(part)
        got = {k: r[k] for k in METRIC_KEYS}
        assert got.keys() == expected.keys()
        for k in METRIC_KEYS:
            assert got[k] == pytest.approx(expected[k], nan_ok=True), (r["bin"], k)


def test_breakdown_lower_edge_inclusive_upper_exclusive():
    f = frame(x=[1.0, 2.0, 2.0, 3.0])
    rows = breakdown(f, "x", [1.0, 2.0, 3.0])
    assert [(r["bin"], r["n_traces"]) for r in rows] == [("[1, 2)", 1), ("[2, 3)", 2)]


@pytest.mark.parametrize("edges", [[0, 1, 1, 2], [2, 1], [0], [], [[0, 1], [1, 2]], [0, 2, 1]])
def test_breakdown_rejects_non_increasing_edges(edges):
    with pytest.raises(ValueError, match="increasing"):
        breakdown(frame(x=[0.5] * 4), "x", edges)


def test_breakdown_rejects_nan_edges():
    with pytest.raises(ValueError, match="increasing"):
        breakdown(frame(x=[0.5] * 4), "x", [0.0, float("nan"), 1.0])


def test_breakdown_by_value_groups_rounded_values():
    f = frame(wear_mm=[0.5, 1.0, 0.5, 1.0 + 1e-9])
    rows = breakdown(f, "wear_mm")
    assert [r["bin"] for r in rows] == ["0.5", "1"]
    assert [(r["low"], r["high"]) for r in rows] == [(0.5, 0.5), (1.0, 1.0)]
    assert [r["n_traces"] for r in rows] == [2, 2]
    first = regression_metrics(f.iloc[[0, 2]])
    assert rows[0]["tread_depth_rmse_mm"] == pytest.approx(first["tread_depth_rmse_mm"])
    assert rows[0]["load_rmse_pct"] == pytest.approx(first["load_rmse_pct"])


def test_breakdown_missing_column():
    with pytest.raises(ValueError, match="'slip_ratio'"):
        breakdown(frame(), "slip_ratio", [0, 1])


# ----------------------------------------------------------------------------------- summarise

def context():
    return {"wear_mm": [0.0, 0.0, 3.0, 3.0], "slip_ratio": [-0.05, -0.01, 0.01, 0.2]}


def test_summarise_without_std_has_no_coverage():
    s = summarise(frame(**context()), slip_bins=[-0.1, 0.0, 0.1], load_bins_N=[0, 4500, 9000])
    for k, v in EXPECTED.items():
        assert s[k] == pytest.approx(v), k
    assert "tread_depth_coverage_95" not in s and "tread_depth_mean_std_mm" not in s
    assert [r["bin"] for r in s["by_wear_mm"]] == ["0", "3"]
    assert [r["n_traces"] for r in s["by_slip_ratio"]] == [2, 1]  # 0.2 lies beyond the last edge
    assert [(r["bin"], r["n_traces"]) for r in s["by_load_N"]] == [("[0, 4500)", 2), ("[4500, 9000)", 2)]


def test_summarise_with_std_adds_coverage():
    # |z| = |error| / std = 1.9, 5, 0, 2.2 -> 2 of 4 within 1.96
    std = [0.5 / 1.9, 0.1, 1.0, 1.0 / 2.2]
    s = summarise(frame(tread_depth_std_mm=std, **context()), [-0.1, 0.0, 0.1], [0, 9000])
    assert s["tread_depth_coverage_95"] == pytest.approx(0.5)
    assert s["tread_depth_mean_std_mm"] == pytest.approx(np.mean(std))


def test_summarise_with_nan_std_has_no_coverage():
    s = summarise(frame(tread_depth_std_mm=[0.5, np.nan, 1.0, 1.0], **context()), [-0.1, 0.1], [0, 9000])
    assert "tread_depth_coverage_95" not in s


# ---------------------------------------------------------------------------- prediction_frame

def labels(n=5) -> pd.DataFrame:
    rng = np.random.default_rng(0)
    lab = pd.DataFrame({c: rng.uniform(1, 2, n) for c in CONTEXT_COLUMNS})
    lab["mu_s"] = 0.9  # not a context column
    return lab


def test_prediction_frame_columns_rows_and_nan_std():
    lab = labels()
    mean = np.array([[7.0, 4000.0], [8.0, 5000.0]])
    f = prediction_frame(lab, [3, 1], mean, None, "interpolation")
    assert list(f.columns) == ["set", "trace_index", *CONTEXT_COLUMNS, "tread_depth_pred_mm", "load_pred_N",
                               "tread_depth_std_mm", "load_std_N"]
    assert f["set"].tolist() == ["interpolation"] * 2
    assert f["trace_index"].tolist() == [3, 1]
    pd.testing.assert_frame_equal(f[list(CONTEXT_COLUMNS)], lab.iloc[[3, 1]][list(CONTEXT_COLUMNS)]
                                  .reset_index(drop=True))
    np.testing.assert_array_equal(f[["tread_depth_pred_mm", "load_pred_N"]].to_numpy(), mean)
    assert f["tread_depth_std_mm"].isna().all() and f["load_std_N"].isna().all()
    assert "tread_depth_coverage_95" not in summarise(f, [0, 3], [0, 3])


def test_prediction_frame_with_std():
    lab = labels()
    mean = np.array([[7.0, 4000.0], [8.0, 5000.0], [9.0, 6000.0]])
    std = np.array([[0.1, 10.0], [0.2, 20.0], [0.3, 30.0]])
    f = prediction_frame(lab, np.array([0, 2, 4]), mean, std, "val")
    np.testing.assert_array_equal(f[["tread_depth_std_mm", "load_std_N"]].to_numpy(), std)
    assert f["tread_depth_mm"].tolist() == lab["tread_depth_mm"].iloc[[0, 2, 4]].tolist()
    assert regression_metrics(f)["n_traces"] == 3
