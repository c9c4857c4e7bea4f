"""``scripts/predict.py`` on gauge recordings: a stream dataset and ``.npz`` recordings, drive and per-trace models,
and the one-line refusals of bad recordings."""

import numpy as np
import pandas as pd
import pytest

from learn.dataset.generate import compose_drives_config, run
from learn.dataset.reader import open_streams
from learn.deploy.drive_runtime import DRIVE_COLUMNS
from tests.helpers.fs import break_deflated
from tests.helpers.runs import N_ANGLES, predict_app, predict_in_process, run_script

#: The tests of the export (deploy/conftest.py ``exp``) share one xdist worker, which builds it while the
#: other worker runs other tests instead of waiting for it (pyproject: --dist loadgroup).
pytestmark = pytest.mark.xdist_group("export")


@pytest.fixture(scope="module")
def streams(tmp_path_factory):
    out = tmp_path_factory.mktemp("rec") / "s"
    run(compose_drives_config([f"out_dir={out}", "n_drives=2", "seed=9", "tyres.drives_per_tyre=1",
                               "drive.duration_s=30", f"storage.n_angles={N_ANGLES}", "stream=true", "workers=1",
                               "progress=false", "mlflow.enabled=false"]))
    return out


@pytest.fixture(scope="module")
def drive_onnx(exp, tmp_path_factory):
    from learn.deploy.export import export_drive_onnx
    from learn.models.drive import DriveFusion
    from learn.models.drive_graph import DriveGraph

    return export_drive_onnx(DriveGraph(exp["net"], DriveFusion()).eval(), tmp_path_factory.mktemp("m") / "drive.onnx")


def _recording(streams, path, drive=1, **change):
    s = open_streams(streams).drive(drive)
    arrays = {"signal": np.asarray(s.signal), "sample_rate_Hz": s.sample_rate_Hz, "pressure_kPa": s.pressure_kPa,
              "drive_id": drive, **change}
    np.savez(path, **arrays)
    return path


def test_a_stream_dataset_gives_one_row_per_drive(streams, drive_onnx, tmp_path):
    out = tmp_path / "p.csv"
    done = run_script("predict.py", f"model={drive_onnx}", f"input={streams}", f"output={out}")
    assert done.returncode == 0, done.stderr
    frame = pd.read_csv(out)
    assert list(frame.columns[:len(DRIVE_COLUMNS)]) == list(DRIVE_COLUMNS)
    assert {"n_revolutions_found", "n_revolutions_used", "true_tread_depth_mm"} <= set(frame.columns)
    assert sorted(frame["drive_id"]) == [0, 1]
    assert (frame["n_revolutions_used"] == frame["n_traces"]).all()
    assert (frame["n_revolutions_used"] <= frame["n_revolutions_found"]).all()
    assert (frame["n_revolutions_used"] > 50).all()
    truth = open_streams(streams).revolutions.groupby("drive_id")["tread_depth_mm"].first()
    assert np.allclose(frame.set_index("drive_id")["true_tread_depth_mm"], truth)


@pytest.fixture(scope="module")
def app():
    return predict_app()  # scripts/predict.py's task, in this process (the stream case above runs the script)


def test_an_npz_recording_gives_one_row_and_the_trace_model_one_per_revolution(streams, drive_onnx, exp, tmp_path,
                                                                              app, capsys):
    rec = _recording(streams, tmp_path / "r.npz", speed_kmh=np.full(len(open_streams(streams).drive(1).signal), 50.0))
    out = tmp_path / "p.csv"
    code, _, err = predict_in_process(app, capsys, model=drive_onnx, input=rec, output=out)
    assert code == 0, err
    frame = pd.read_csv(out)
    assert len(frame) == 1 and frame["drive_id"].iloc[0] == 1 and frame["n_revolutions_used"].iloc[0] > 50
    code, _, err = predict_in_process(app, capsys, model=exp["out"] / "cnn.onnx", input=rec, output=out)
    assert code == 0, err
    per = pd.read_csv(out)
    assert len(per) == frame["n_revolutions_found"].iloc[0]
    used = per[per["used"]]
    assert used["tread_depth_mm"].notna().all() and per.loc[~per["used"], "tread_depth_mm"].isna().all()
    assert (per.loc[~per["used"], "reason"].isin(["edge", "dropout", "saturation", "spike", "period"])).all()
    assert np.allclose(used["speed_kmh"], 50.0)  # the speed channel, not the passages


def test_a_speed_channel_in_another_unit_than_the_passages_is_warned_about(streams, drive_onnx, tmp_path, app, capsys):
    """A channel in m/s (or stuck at 0) was taken as km/h without a word: it is checked against the speed of
    the contact passages (2 pi rolling_radius_m per period), which a channel in km/h matches."""
    from learn.signal import open_recordings, segment

    plain = segment(open_recordings(_recording(streams, tmp_path / "plain.npz"))[0], N_ANGLES)
    revs = plain.revolutions[np.isfinite(plain.revolutions["period_s"].astype(float))]
    t = np.arange(len(open_streams(streams).drive(1).signal)) / open_streams(streams).drive(1).sample_rate_Hz
    kmh = np.interp(t, revs["passage_time_s"].astype(float), revs["speed_kmh"].astype(float))
    for name, channel, warned in (("kmh", kmh, False), ("mps", kmh / 3.6, True), ("stuck", 0 * kmh, True)):
        rec = _recording(streams, tmp_path / f"{name}.npz", speed_kmh=channel.astype(np.float32))
        code, _, err = predict_in_process(app, capsys, model=drive_onnx, input=rec, output=tmp_path / f"{name}.csv")
        assert code == 0, err
        assert ("its speed_kmh channel reads" in err) == warned, (name, err)
    assert "reads 0.278 x the speed of its contact passages" in predict_in_process(
        app, capsys, model=drive_onnx, input=tmp_path / "mps.npz", output=tmp_path / "again.csv")[2]


@pytest.mark.parametrize("change, message", [
    ({"sample_rate_Hz": 100.0}, "sample_rate_Hz = 100 Hz must lie in"),
    ({"signal_scale": 1e6}, "looks like microstrain"),
    ({"signal_scale": 0.0}, "no contact passage"),
    ({"pressure_kPa": 2.3}, "pressure_kPa = 2.3 must lie in")])
def test_bad_recordings_are_refused_with_one_line_and_exit_2(streams, drive_onnx, tmp_path, change, message, app,
                                                             capsys):
    scale = change.pop("signal_scale", None)
    if scale is not None:
        s = open_streams(streams).drive(1)
        noise = np.random.default_rng(0).standard_normal(len(s.signal)) * 5e-6 if scale == 0 else 0
        change["signal"] = np.asarray(s.signal) * scale + noise
    rec = _recording(streams, tmp_path / "bad.npz", **change)
    out = tmp_path / "p.csv"
    code, _, err = predict_in_process(app, capsys, model=drive_onnx, input=rec, output=out)
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and message in lines[0], err
    assert not out.exists()


def _noise_recording(path, n=20_000, compressed=False, **change):
    """A recording of gauge noise (refused by its scalars before any segmentation needs pulses)."""
    signal = np.random.default_rng(0).standard_normal(n) * 1e-5
    arrays = {"signal": signal, "sample_rate_Hz": 10_000.0, "pressure_kPa": 230.0, "drive_id": 1, **change}
    (np.savez_compressed if compressed else np.savez)(path, **arrays)
    return path


@pytest.mark.parametrize("change, message", [
    ({"drive_id": np.nan}, "drive_id must be a finite whole number (an integer), got nan"),
    ({"drive_id": np.inf}, "drive_id must be a finite whole number (an integer), got inf"),
    ({"drive_id": 3.7}, "drive_id must be a finite whole number (an integer), got 3.7"),  # was drive 3
    ({"sample_rate_Hz": np.array([1e4], object)}, "'sample_rate_Hz' must be one number (numpy dtype int or float), "
                                                  "got dtype object"),
    ({"pressure_kPa": np.array(230.0, object)}, "'pressure_kPa' must be one number (numpy dtype int or float)"),
    ({"adc_full_scale": 0.0}, "adc_full_scale = 0 must lie in (0, 1]"),
    ({"adc_full_scale": -3e-3}, "adc_full_scale = -0.003 must lie in (0, 1]"),
    ({"adc_full_scale": 5000.0}, "adc_full_scale = 5000 must lie in (0, 1]")])
def test_bad_recording_scalars_are_refused_by_name(drive_onnx, tmp_path, change, message, app, capsys):
    """NaN / inf ids and object scalars gave tracebacks; 3.7 became drive 3; a full scale <= 0 marked
    every sample saturated ("no usable revolution" instead of the setting)."""
    rec = _noise_recording(tmp_path / "r.npz", **change)
    code, _, err = predict_in_process(app, capsys, model=drive_onnx, input=rec, output=tmp_path / "p.csv")
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1 and lines[0].startswith("error: ") and message in lines[0], err
    assert not (tmp_path / "p.csv").exists()


def test_a_corrupt_deflated_recording_is_one_line(drive_onnx, tmp_path, app, capsys):
    """Bad deflated data in the signal's second chunk gave a zlib.error traceback."""
    rec = _noise_recording(tmp_path / "r.npz", n=600_000, compressed=True)
    break_deflated(rec, "signal", 0.7)
    code, _, err = predict_in_process(app, capsys, model=drive_onnx, input=rec, output=tmp_path / "p.csv")
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1 and "array 'signal' cannot be read" in lines[0], err
    assert "the archive is corrupted" in lines[0]
    assert not (tmp_path / "p.csv").exists()


def test_a_frontend_that_is_not_a_mapping_is_named(drive_onnx, tmp_path, app, capsys):
    rec = _noise_recording(tmp_path / "r.npz")
    code, _, err = predict_in_process(app, capsys, model=drive_onnx, input=rec, output=tmp_path / "p.csv", frontend=5)
    assert code == 2 and err.strip() == ("error: frontend must be a mapping of front-end settings (e.g. "
                                         "frontend.min_level_ue=200 or frontend={}), got 5"), err
