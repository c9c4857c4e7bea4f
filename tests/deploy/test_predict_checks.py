"""predict's checks of what the model has not seen (issue 15): drives outside the training ranges,
depths outside the physical range, inverted traces, a partial phi_rad, table ids read as written,
empty ids, resumed tyres and drives, installed depths, feature names, resampling."""

from __future__ import annotations

import json
import shutil
import warnings

import numpy as np
import pandas as pd
import pytest

from learn.deploy.runtime import LoadedModel, load_model, predict_frame
from tests.helpers.drives import assert_one_error, drive_model_dir, drives_file
from tests.helpers.runs import predict_app, predict_in_process

pytestmark = pytest.mark.xdist_group("export")


@pytest.fixture(scope="module")
def sample(exp):
    with np.load(exp["out"] / "heldout_sample.npz") as z:
        return {k: z[k].astype(np.float64) for k in ("strain", "pressure_kPa", "speed_kmh")}


@pytest.fixture(scope="module")
def app():
    return predict_app()


@pytest.fixture(scope="module")
def drive(exp, tmp_path_factory):
    """drive.onnx with a card that holds the CNN's training ranges, and a tracker (new depth 8 mm)."""
    ranges = json.loads((exp["out"] / "cnn.card.json").read_text())["training_ranges"]
    return drive_model_dir(exp, tmp_path_factory.mktemp("drive"), training_ranges=ranges)


@pytest.mark.parametrize("where", ["drive card", "cnn card next to it"])
def test_drive_model_flags_drives_outside_the_training_ranges(exp, drive, sample, app, capsys, tmp_path, where):
    """All-zero strain, 900 kPa and 350 km/h gave an estimate with no flag and no warning."""
    model = drive / "drive.onnx"
    if where != "drive card":  # an export whose drive card predates its ranges: the CNN card of its graph
        model = tmp_path / "drive.onnx"
        shutil.copy(drive / "drive.onnx", model)
        cnn = json.loads((exp["out"] / "cnn.card.json").read_text())
        (tmp_path / "cnn.card.json").write_text(json.dumps({**cnn, "source": {"checkpoint": "/x/cnn.pt"}}))
        (tmp_path / "drive.card.json").write_text(json.dumps({"new_depth_mm": 8.0, "source": {"cnn": "/x/cnn.pt"}}))
    strain = sample["strain"].copy()
    strain[:2] = 0.0
    p = sample["pressure_kPa"].copy()
    p[2:4] = 900.0
    inp = drives_file(sample, tmp_path / "in.npz", strain=strain, pressure_kPa=p)
    code, _, err = predict_in_process(app, capsys, model=model, input=inp, output=tmp_path / "p.csv")
    assert code == 0, err
    flags = pd.read_csv(tmp_path / "p.csv", keep_default_na=False)["out_of_training_range"].tolist()
    assert "strain_peak_abs" in flags[0] and "pressure_kPa" in flags[1] and "pressure_kPa" not in flags[2:], flags
    lines = [ln for ln in err.splitlines() if ln.startswith("warning:")]
    assert len(lines) == 1 and "of 4 drive(s) (0, 1" in lines[0] and "pressure_kPa: 2 of 8 trace(s)" in lines[0], err
    code, _, err = predict_in_process(app, capsys, model=model, tracker=drive / "tracker.json", input=inp,
                                      output=tmp_path / "t.csv")
    tracked = pd.read_csv(tmp_path / "t.csv", keep_default_na=False)
    assert code == 0 and "strain_peak_abs" in tracked["out_of_training_range"].tolist(), err


def test_depths_outside_the_physical_range_are_flagged():
    """A CNN's -18.9 mm (a trace unlike any training one) was written unflagged; within 1 mm (or 3 of its
    own standard deviations) of the range a depth is the estimator's ordinary error, not a flag."""
    ranges = {"tread_depth_mm": [5.0, 10.0], "wear_mm": [0.0, 5.0]}
    depth, std = np.array([-18.9, 7.0, 10.5, 11.5, 11.5, -0.9]), np.array([0.01, 0.3, 0.3, 0.3, 0.6, 0.1])
    for outputs, flagged in (({"tread_depth_mm": depth}, [1, 0, 0, 1, 1, 0]),
                             ({"tread_depth_mm": depth, "tread_depth_std_mm": std}, [1, 0, 0, 1, 0, 0])):
        model = LoadedModel(None, "onnx", 256, {"training_ranges": ranges}, tuple(outputs),
                            lambda s, p, v, o=outputs: o)
        inputs = {"strain": np.zeros((6, 256)), "pressure_kPa": np.full(6, 230.0), "speed_kmh": np.full(6, 60.0)}
        with pytest.warns(UserWarning, match=rf"tread_depth_mm: {sum(flagged)} of 6 prediction\(s\) outside the "
                                             r"physical range \[0, 10\] mm by more than max\(1 mm, 3 std\)"):
            frame = predict_frame(model, inputs)
        assert frame["out_of_training_range"].tolist() == ["tread_depth_mm" if f else "" for f in flagged]


@pytest.mark.parametrize("kind", ["trace", "drive"])
def test_inverted_traces_are_refused_like_a_recording(exp, drive, sample, app, capsys, tmp_path, kind):
    """strain = -strain gave depths of -18.9 mm, unflagged; a recording's inverted pulses are refused."""
    inp = drives_file(sample, tmp_path / "in.npz", strain=-sample["strain"])
    model = exp["out"] / "cnn.onnx" if kind == "trace" else drive / "drive.onnx"
    code, _, err = predict_in_process(app, capsys, model=model, input=inp, output=tmp_path / "p.csv")
    assert_one_error(code, err, "strain: the contact pulses of 8 trace(s) [0, 1, 2, 3, 4, 5, 6, 7] point down")
    assert "multiply strain by -1" in err and not (tmp_path / "p.csv").exists()


def test_phi_rad_must_cover_one_revolution(exp, sample, app, capsys, tmp_path):
    """phi_rad over 1/18 of a turn was stretched to a whole revolution without a word."""
    k = sample["strain"].shape[1]
    np.savez(tmp_path / "in.npz", **sample, phi_rad=np.linspace(-np.pi / 18, np.pi / 18, k))
    code, _, err = predict_in_process(app, capsys, model=exp["out"] / "cnn.onnx", input=tmp_path / "in.npz",
                                      output=tmp_path / "p.csv")
    assert_one_error(code, err, "phi_rad must cover one revolution")
    np.savez(tmp_path / "ok.npz", **sample, phi_rad=-np.pi + 2 * np.pi * np.arange(k) / k + 0.01)
    code, _, err = predict_in_process(app, capsys, model=exp["out"] / "cnn.onnx", input=tmp_path / "ok.npz",
                                      output=tmp_path / "p.csv")
    assert code == 0, err


def test_table_ids_are_read_as_the_text_written(drive, sample, app, capsys, tmp_path):
    """'7' and '007' (and '1e3' and '1000') were merged into one drive by pandas' type guessing; 'NA' refused."""
    ids = np.array(["7", "7", "007", "007", "1e3", "1e3", "1000", "NA"], object)
    inp = drives_file(sample, tmp_path / "in.csv", drive_id=ids)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no pandas DtypeWarning
        code, _, err = predict_in_process(app, capsys, model=drive / "drive.onnx", input=inp,
                                          output=tmp_path / "p.csv")
    assert code == 0, err
    out = pd.read_csv(tmp_path / "p.csv", dtype={"drive_id": str}, keep_default_na=False)
    assert out["drive_id"].tolist() == ["7", "007", "1e3", "1000", "NA"] and out["n_traces"].tolist() == [2, 2, 2, 1, 1]


@pytest.mark.parametrize("key, suffix", [("tyre_id", ".csv"), ("drive_id", ".csv"), ("tyre_id", ".npz"),
                                         ("drive_id", ".npz")])
def test_empty_ids_are_refused_by_name(drive, sample, app, capsys, tmp_path, key, suffix):
    """An empty tyre_id ('') was a tyre of its own, though the docs say a missing id is refused."""
    values = np.array(["a", "a", "b", "b", "c", "", "d", "d"] if key == "drive_id" else ["x"] * 4 + [""] * 4)
    inp = drives_file(sample, tmp_path / f"in{suffix}", **{key: values})
    code, _, err = predict_in_process(app, capsys, model=drive / "drive.onnx", tracker=drive / "tracker.json",
                                      input=inp, output=tmp_path / "p.csv")
    assert_one_error(code, err, f"{key} has ")
    assert "(NaN, inf, empty) in trace(s) [" in err and not (tmp_path / "p.csv").exists()


def _resume(app, capsys, drive, tmp_path, first: dict, later: dict, name="b"):
    """Track the arrays ``first``, then resume with ``later`` (both complete inputs): (code, stderr, rows)."""
    np.savez(tmp_path / "a.npz", **first)
    code, _, err = predict_in_process(app, capsys, model=drive / "drive.onnx", tracker=drive / "tracker.json",
                                      input=tmp_path / "a.npz", output=tmp_path / "a.csv",
                                      state_out=tmp_path / "s.json")
    assert code == 0, err
    np.savez(tmp_path / f"{name}.npz", **later)
    code, _, err = predict_in_process(app, capsys, model=drive / "drive.onnx", tracker=drive / "tracker.json",
                                      input=tmp_path / f"{name}.npz", output=tmp_path / f"{name}.csv",
                                      state_in=tmp_path / "s.json")
    return code, err, (pd.read_csv(tmp_path / f"{name}.csv") if code == 0 else None)


def _split(sample, early):
    """The sample as drives 0, 1 of tyre 2 (0 and 500 km) and 2, 3 of tyre 3 (0 and 800 km), cut by ``early``."""
    full = {**sample, "drive_id": np.repeat(np.arange(4), 2), "tyre_id": np.repeat([2, 3], 4),
            "odometer_km": np.array([0, 0, 500, 500, 0, 0, 800, 800], float)}
    return full, {k: v[early] for k, v in full.items()}, {k: v[~early] for k, v in full.items()}


def test_resumed_tyres_match_integral_ids_of_any_dtype_and_new_ones_warn(drive, sample, app, capsys, tmp_path):
    """Tyre 2 saved as int and resumed as 2.0 silently restarted as a new tyre."""
    full, first, later = _split(sample, np.array([1, 1, 0, 0, 1, 1, 0, 0], bool))
    np.savez(tmp_path / "one.npz", **full)
    code, _, err = predict_in_process(app, capsys, model=drive / "drive.onnx", tracker=drive / "tracker.json",
                                      input=tmp_path / "one.npz", output=tmp_path / "one.csv")
    assert code == 0, err
    ref = pd.read_csv(tmp_path / "one.csv").set_index("drive_id").loc[[1, 3]]
    code, err, rows = _resume(app, capsys, drive, tmp_path, first, {**later, "tyre_id": later["tyre_id"] * 1.0})
    assert code == 0 and "warning:" not in err, err
    assert rows["tyre_id"].tolist() == [2, 3] and np.allclose(rows["tread_depth_mm"], ref["tread_depth_mm"])
    code, err, _ = _resume(app, capsys, drive, tmp_path, first, {**later, "tyre_id": np.array([2, 2, 9, 9])}, "c")
    assert code == 0 and "warning: 1 tyre(s) of the input are not in state_in=" in err and "new: 9" in err, err


def test_a_tracked_drive_fed_again_is_refused(drive, sample, app, capsys, tmp_path):
    """The same drive (id and odometer) resumed from its own state was fused a second time."""
    full, _, _ = _split(sample, np.ones(8, bool))
    code, err, _ = _resume(app, capsys, drive, tmp_path, full, full)
    assert_one_error(code, err, "drive 1 of tyre 2 (at 500 km) is already tracked in state_in=")


def test_an_installed_depth_above_the_new_depth_is_refused(drive, sample, app, capsys, tmp_path):
    """installed_depth_mm = 50 with a new depth of 8 mm was accepted."""
    inp = drives_file(sample, tmp_path / "in.npz", installed_depth_mm=np.full(8, 50.0))
    code, _, err = predict_in_process(app, capsys, model=drive / "drive.onnx", tracker=drive / "tracker.json",
                                      input=inp, output=tmp_path / "p.csv")
    assert_one_error(code, err, "installed_depth_mm must be a depth in (0, 8] mm")


def test_feature_models_predict_without_feature_name_warnings(exp, sample, tmp_path):
    """Every .skops run printed scikit-learn's 'X does not have valid feature names' (a model fitted on a
    named frame, as `make run` fits them; the test export's is fitted on an array: no names, no warning)."""
    from sklearn.linear_model import Ridge

    from learn.models.artifacts import save_feature_model
    from learn.models.features import FEATURE_COLUMNS

    rng = np.random.default_rng(0)
    named = Ridge().fit(pd.DataFrame(rng.normal(size=(40, len(FEATURE_COLUMNS))), columns=list(FEATURE_COLUMNS)),
                        rng.normal(size=(40, 2)))
    skops = save_feature_model(named, "named", 0, tmp_path / "run")
    card = json.loads(next(exp["out"].glob("*.skops")).with_suffix(".card.json").read_text())
    (skops.parent / "named.card.json").write_text(json.dumps(card))
    for path in (skops, next(exp["out"].glob("*.skops"))):
        with warnings.catch_warnings():
            warnings.simplefilter("error", UserWarning)
            predict_frame(load_model(path), sample, warn=False)


def test_resampled_traces_warn_with_both_grids(exp, sample, app, capsys, tmp_path):
    """A table missing its last strain column was resampled from K - 1 samples without a word."""
    k = sample["strain"].shape[1]
    frame = pd.DataFrame(sample["strain"][:, :-1], columns=[f"strain_{i}" for i in range(k - 1)])
    frame.insert(0, "speed_kmh", sample["speed_kmh"])
    frame.insert(0, "pressure_kPa", sample["pressure_kPa"])
    frame.to_csv(tmp_path / "in.csv", index=False)
    code, _, err = predict_in_process(app, capsys, model=exp["out"] / "cnn.onnx", input=tmp_path / "in.csv",
                                      output=tmp_path / "p.csv", min_angles=k // 2)
    assert code == 0 and f"warning: strain: traces resampled from {k - 1} to {k} samples per revolution" in err, err
