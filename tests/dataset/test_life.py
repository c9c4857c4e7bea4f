"""Life datasets: the generate_life contract, continuous wear through the drive generator, seeds."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from learn.config import ConfigError, to_container
from learn.data import make_tiny_life_dataset, open_dataset
from learn.dataset.drive_job import build_drive_job
from learn.dataset.generate import compose_drives_config, compose_life_config, run
from learn.dataset.life import odometer_at_wear, wear_at_odometer
from learn.dataset.life_job import build_life_job
from learn.dataset.sampling import physics_inputs
from physics import PAPER_205_55R16, simulate_batch

ROOT = Path(__file__).resolve().parents[2]
# 2 tyres of short lives (4 mm at 1-2 mm per 1000 km), drives of 30 s at 1 Hz on 256 angles.
TINY = ["n_tyres=2", "seed=7", "drive.duration_s=30", "storage.n_angles=256", "storage.drives_per_shard=4",
        "life.end_wear_mm=4.0", "life.wear_rate_mm_per_1000km.min=1.0", "life.wear_rate_mm_per_1000km.max=2.0",
        "life.drive_interval_km.min=400", "life.drive_interval_km.max=800", "life.installation_drives=2",
        "life.phase_km.min=500", "life.phase_km.max=1500", "storage.store_clean=true", "progress=false",
        "mlflow.enabled=false"]


#: One xdist worker for the module's tests, so that its module-scoped fixtures are made once.
pytestmark = pytest.mark.xdist_group("life-dataset")


@pytest.fixture(scope="module")
def made(tmp_path_factory):
    out = tmp_path_factory.mktemp("life") / "d"
    proc = subprocess.run([sys.executable, str(ROOT / "scripts/generate.py"), "--config-name", "generate_life",
                           f"out_dir={out}", "workers=1", *TINY, f"hydra.run.dir={out.parent / 'h'}"],
                          capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return out


def test_contract_labels_readable_with_open_dataset(made):
    ds = open_dataset(made, verify=True)
    assert ds.layout == "life"
    lab = ds.labels
    for col in ("tyre_id", "drive_id", "time_s", "odometer_km", "tread_depth_mm", "wear_rate_mm_per_1000km"):
        assert col in lab and col in ds.manifest["label_units"]
    per = lab.groupby("drive_id")
    assert (per[["tyre_id", "odometer_km", "tread_depth_mm", "wear_rate_mm_per_1000km"]].nunique() == 1).all().all()
    assert sorted(ds.drives()) == sorted(lab["drive_id"].unique())
    assert ds.manifest["n_tyres"] == 2 and lab["tyre_id"].nunique() == 2


def test_wear_is_continuous_monotone_and_that_of_the_life(made):
    ds = open_dataset(made)
    lab, life = ds.labels, ds.manifest["life"]
    first = lab.groupby("drive_id").first()
    np.testing.assert_allclose(first["tread_depth_mm"], PAPER_205_55R16.l * 1e3 - first["wear_mm"], atol=1e-9)
    off_grid = np.abs(first["wear_mm"] / 0.5 - np.round(first["wear_mm"] / 0.5)) > 1e-3
    assert off_grid.mean() > 0.8  # not the drive layout's 0.5 mm grid
    at_fitting = first[first["drive_index"] == 0]  # (a 30 s drive at standstill records nothing)
    assert len(at_fitting) and (at_fitting["odometer_km"] == 0).all() and (at_fitting["wear_mm"] == 0).all()
    for t, drives in first.groupby("tyre_id"):
        assert drives["odometer_km"].is_monotonic_increasing and drives["wear_mm"].is_monotonic_increasing
        assert drives["wear_mm"].max() < life["end_wear_mm"]
        tyre = life["tyres"][t]
        np.testing.assert_allclose(drives["wear_mm"], wear_at_odometer(tyre, drives["odometer_km"]), atol=1e-9)
        ends = odometer_at_wear(tyre, drives["wear_mm"].to_numpy())
        np.testing.assert_allclose(ends, drives["odometer_km"], rtol=1e-9, atol=1e-6)  # the inverse
        assert drives["odometer_km"].iloc[-1] < odometer_at_wear(tyre, life["end_wear_mm"])
        rates = np.asarray(tyre["wear_rate_mm_per_1000km"])
        assert ((rates >= 1.0) & (rates <= 2.0)).all()


def test_the_strain_is_the_physics_at_the_drives_wear(made):
    ds = open_dataset(made)
    lab = ds.labels
    rows = np.linspace(0, len(lab) - 1, 24).astype(int)
    sub = lab.iloc[rows]
    res = simulate_batch(PAPER_205_55R16, n_angles=256, **{k: np.asarray(v) for k, v in physics_inputs(sub).items()})
    np.testing.assert_allclose(ds.clean[rows], res.strain, rtol=0, atol=1e-6 * np.abs(res.strain).max())


def test_tyres_are_the_drive_layouts_and_lives_do_not_depend_on_the_tyre_count(tmp_path):
    job, _ = build_life_job(to_container(compose_life_config([f"out_dir={tmp_path}", *TINY])))
    more, _ = build_life_job(to_container(compose_life_config([f"out_dir={tmp_path}", *TINY, "n_tyres=3"])))
    n = job.n_drives
    np.testing.assert_array_equal(more.life.odometer_km[:n], job.life.odometer_km)
    np.testing.assert_array_equal(more.life.wear_mm[:n], job.life.wear_mm)
    drives, _ = build_drive_job(to_container(compose_drives_config([f"out_dir={tmp_path}", "seed=7",
                                                                    "n_drives=8"])))
    a, b = job.tyre_table(2), drives.tyre_table(2)
    for col in ("k_w_N_m2", "E_Pa", "unitire_n", "sensor_gain", "sensor_offset_ue"):
        np.testing.assert_array_equal(a[col], b[col])  # same seed, same tyres: use another seed for a life


def test_gain_drift_scales_the_gauge_with_the_odometer(tmp_path):
    job, _ = build_life_job(to_container(compose_life_config([f"out_dir={tmp_path}", *TINY,
                                                              "life.gain_drift_pct_rms=5.0"])))
    table = job.drive_table(np.arange(job.n_drives))
    slope = np.array([t["gain_slope_per_10000km"] for t in job.life.tyres])[table["tyre"]]
    expect = table["tyres"]["sensor_gain"][table["tyre"]] * (1 + slope * job.life.odometer_km / 1e4)
    np.testing.assert_allclose(table["sensor_gain"], expect)
    assert np.ptp(table["sensor_gain"]) > 0


@pytest.mark.parametrize("override, key", [("life.rate_shares.road=0.5", "life.rate_shares"),
                                           ("life.end_wear_mm=11.0", "life.end_wear_mm"),
                                           ("life.drive_interval_km.min=900", "life.drive_interval_km"),
                                           ("n_tyres=0", "n_tyres")])
def test_bad_life_config_names_the_key(tmp_path, override, key):
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        build_life_job(to_container(compose_life_config([f"out_dir={tmp_path}", *TINY, override])))


def test_tiny_life_helper_and_data_card(tmp_path):
    ds = make_tiny_life_dataset(tmp_path / "d", n_tyres=1)
    card = (tmp_path / "d" / "datacard.md").read_text()
    assert "layout: life" in card and "0.5 mm wear bins" in card
    manifest = json.loads((tmp_path / "d" / "manifest.json").read_text())
    assert manifest["layout"] == "life" and len(manifest["life"]["tyres"]) == 1
    assert ds.labels["drive_index"].min() == 0


def test_a_life_without_a_revolution_is_refused_before_any_work(tmp_path):
    """A 0.01 mm life is one drive; seed 7's stands still for its 30 s: nothing would be recorded."""
    cfg = compose_life_config([f"out_dir={tmp_path / 'd'}", *TINY, "life.end_wear_mm=0.01", "n_tyres=1"])
    with pytest.raises(ConfigError, match=r"drive\.min_speed_kmh = 5 km/h is never reached .* or n_tyres$"):
        run(cfg)
    assert not (tmp_path / "d").exists()
