"""``sensor.trigger`` in the datasets: the passage trigger stores every revolution (both layouts) around its
detected passage, with the applied shift as a label; contact keeps the recorded revolution; a stream's
``reference_time_s`` is where its dataset's traces have phi = 0, and the front end finds it there."""

import numpy as np
import pytest

from learn.data import make_tiny_dataset, make_tiny_drive_dataset
from learn.dataset.passage import passage_angle, shift
from learn.dataset.reader import open_streams
from learn.io import read_json
from learn.signal import match_passages, open_recordings, segment


def _pair(tmp_path, make, **kw):
    return {t: make(tmp_path / t, overrides=(*kw.pop("overrides", ()), f"sensor.trigger={t}"), **kw)
            for t in ("passage", "contact")}


@pytest.mark.parametrize("layout", ["traces", "drives"])
def test_the_passage_trigger_is_the_contact_recording_advanced_to_its_passage(tmp_path, layout):
    make = make_tiny_dataset if layout == "traces" else make_tiny_drive_dataset
    ds = _pair(tmp_path, make, **({"n_traces": 64} if layout == "traces" else {"n_drives": 2, "duration_s": 20.0}))
    p, c = ds["passage"], ds["contact"]
    lp, lc = p.labels, c.labels
    assert list(lp.columns) == list(lc.columns) and "trigger_shift_deg" in lp
    same = [k for k in lp.columns if k != "trigger_shift_deg"]
    assert lp[same].equals(lc[same])  # the same draws: only the reference differs
    np.testing.assert_array_equal(lc["trigger_shift_deg"], lc["trigger_jitter_deg"])
    recorded = np.asarray(c.strain[:], np.float64)
    a, found = passage_angle(recorded)
    assert found.all()
    n, K = recorded.shape
    ramp = np.outer(lp["sensor_drift_ue"].to_numpy() * 1e-6, np.arange(K) / K - 0.5)
    np.testing.assert_allclose(p.strain[:], shift(recorded - ramp, a) + ramp, rtol=0, atol=1e-9)
    np.testing.assert_allclose(lp["trigger_shift_deg"], lp["trigger_jitter_deg"] + np.degrees(a), atol=1e-6)
    stored = np.degrees(passage_angle(np.asarray(p.strain[:], np.float64))[0])
    assert np.sqrt(np.mean(stored**2)) < 0.01 < 0.1 < np.std(np.degrees(a))  # on phi = 0 / off it
    for t, d in ds.items():
        m = read_json(d.path / "manifest.json")
        assert m["phi"]["trigger"] == t == m["config"]["sensor"]["trigger"]
        assert "trigger_shift_deg" in m["label_units"]
        assert f"- trigger: {t}" in (d.path / "datacard.md").read_text()
    assert read_json(p.path / "manifest.json")["plan_hash"] != read_json(c.path / "manifest.json")["plan_hash"]


def test_a_streams_reference_is_where_the_front_end_finds_the_passage(tmp_path):
    ds = make_tiny_drive_dataset(tmp_path / "s", n_drives=1, duration_s=60.0, overrides=("stream=true",))
    streams = open_streams(ds.path)
    (rec,) = open_recordings(ds.path)
    truth = rec.truth
    offset = np.degrees((truth["reference_time_s"] - truth["passage_time_s"])
                        / (truth["end_time_s"] - truth["start_time_s"]) * 2 * np.pi).dropna()
    assert offset.abs().max() > 0.02  # the passage is off the contact centre, by operating point and tyre
    r = segment(rec, 256).revolutions
    ev = streams.events[streams.events["drive_id"] == rec.drive_id]
    vs_ref = match_passages(r["passage_time_s"], truth, ev, rec.sample_rate_Hz, r["timed"])
    vs_centre = match_passages(r["passage_time_s"], truth, ev, rec.sample_rate_Hz, r["timed"],
                               reference="passage_time_s")
    assert vs_ref["recall"] > 0.99 and vs_ref["timing_error_deg_rms"] < 0.05
    # above 10 km/h the noise error alone (below, a time midpoint is not the angle midpoint while the wheel
    # speeds up or slows down: ~0.4 deg at 5 km/h and 10 rad/s^2)
    err = vs_ref["detection_error_deg"][(r["speed_kmh"] > 10).to_numpy()]
    err = err[np.isfinite(err)]
    assert err.size > 50 and np.sqrt(np.mean(err**2)) < 0.01 and abs(err.mean()) < 0.003
    assert vs_centre["timing_bias_deg"] == pytest.approx(offset.mean(), abs=0.01) and offset.mean() < 0  # before it
    # the recorded revolutions of the same dataset: their passage at phi = 0
    stored = np.degrees(passage_angle(np.asarray(ds.strain[:], np.float64))[0])
    assert np.sqrt(np.mean(stored**2)) < 0.01
    contact = make_tiny_drive_dataset(tmp_path / "c", n_drives=1, duration_s=60.0,
                                      overrides=("stream=true", "sensor.trigger=contact"))
    t = open_recordings(contact.path)[0].truth
    np.testing.assert_array_equal(t["reference_time_s"], t["passage_time_s"])
    assert np.array_equal(np.asarray(open_streams(contact.path).drive(0).signal),
                          np.asarray(streams.drive(0).signal), equal_nan=True)  # the signal knows no trigger


def test_timing_noise_is_the_detectors_error_from_white_noise():
    """The first-order formula against the sensor model's passage trigger on many noisy copies."""
    from learn.dataset.passage import timing_noise
    from learn.dataset.sensor import SensorModel

    K = 1024
    f = -np.pi + 2 * np.pi * np.arange(8192) / 8192
    skews = np.linspace(-0.4, 0.4, 8)
    clean = np.stack([np.fft.irfft(np.fft.rfft(6e-3 * np.exp(-0.5 * (f / w) ** 2) * (1 + s * np.tanh(f / w))
                                                - 2e-3 * np.exp(-0.5 * ((np.abs(f) - 0.3) / 0.08) ** 2))[:61]
                                   * K / 8192, n=K) for s, w in zip(skews, np.linspace(0.06, 0.12, 8), strict=True)])
    reps = 200
    many = np.repeat(clean, reps, axis=0)
    _, lab = SensorModel(noise_ue_rms=20.0, trigger_jitter_deg_rms=0.3).apply(many, np.ones(len(many)),
                                                                             np.random.default_rng(0))
    truth = np.degrees(passage_angle(clean)[0])
    err = lab["trigger_shift_deg"].reshape(8, reps) - truth[:, None]
    predicted = np.degrees(timing_noise(clean, 20e-6))
    assert np.all(np.abs(err.mean(1)) < 4 * predicted / np.sqrt(reps))  # unbiased
    np.testing.assert_allclose(err.std(1), predicted, rtol=0.2)


def test_the_drive_bound_follows_the_trigger(tiny_drive_dataset):
    """Passage: the jitter is taken out by the trigger (the bound does not depend on it); contact: it is a
    nuisance of every revolution (more jitter, a wider bound)."""
    from learn.dataset.information import dataset_priors, drive_bound
    from physics import TireParameters

    ds = tiny_drive_dataset
    rows = np.flatnonzero(ds.labels["drive_id"].to_numpy() == 0)[:4]
    labels = {c: ds.labels[c].to_numpy()[rows] for c in ds.labels.columns}
    priors = dataset_priors(ds.manifest)
    assert priors.pop("trigger") == "passage"
    tire = TireParameters(**ds.manifest["tire_parameters"])
    kw = {**priors, "n_angles": 256, "load_grid": 2048, "weight": 100.0}
    bound = {(t, j): drive_bound(tire, labels, **{**kw, "jitter_deg": j}, trigger=t)
             for t in ("passage", "contact") for j in (0.05, 2.0)}
    assert bound["passage", 0.05] == bound["passage", 2.0]
    assert bound["contact", 2.0] > bound["contact", 0.05]
    assert 0 < bound["passage", 0.05] < 10
