"""Drive datasets end to end: entry point, labels, tyres, slip, vehicle, time, resume, reader."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from learn.data import drive_index, open_dataset
from learn.dataset.drive_job import DRIVE_LABEL_UNITS, build_drive_job
from learn.dataset.generate import compose_drives_config, run
from learn.dataset.sampling import physics_inputs
from learn.dataset.storage import verify_dataset
from learn.io import sha256_file
from physics import PAPER_205_55R16, simulate_batch
from tests.helpers.mlflow_store import seed_store

ROOT = Path(__file__).resolve().parents[2]
# 6 drives of 30 s on 3 tyres, 2 revolutions per second, 3 shards; short road sections.
TINY = ["n_drives=6", "seed=5", "tyres.drives_per_tyre=2", "drive.duration_s=30", "drive.revolution_rate_Hz=2",
        "storage.n_angles=256", "storage.drives_per_shard=2", "storage.store_clean=true", "cycle=mixed",
        "road.section_length_m.min=40", "road.section_length_m.max=120", "progress=false", "mlflow.enabled=false"]
TYRE_COLUMNS = ["wear_level", "wear_mm", "tread_depth_mm", "unitire_n", "unitire_lambda", "unitire_skew", "zeta",
                "k_w_N_m2", "k_v_N_m2", "E_Pa", "k_x_N_m2", "sensor_gain", "sensor_offset_ue"]


def data_files(path: Path) -> dict:
    names = sorted(p.name for p in path.glob("shard-*") if not p.name.endswith(".json"))
    return {n: sha256_file(path / n) for n in [*names, "labels.parquet"]}


#: One xdist worker for the module's tests, so that its module-scoped fixtures are made once.
pytestmark = pytest.mark.xdist_group("drive-dataset")


@pytest.fixture(scope="module")
def made(tmp_path_factory):
    out = tmp_path_factory.mktemp("drives") / "d"
    summary = run(compose_drives_config([f"out_dir={out}", "workers=1", *TINY]))
    return out, summary


@pytest.fixture(scope="module")
def ds(made):
    return open_dataset(made[0])


@pytest.mark.slow  # the script with two worker processes and MLflow: `make test-slow`
def test_entry_point_same_bytes_for_two_workers_and_mlflow_lineage(made, tmp_path):
    import mlflow

    out, db = tmp_path / "d", tmp_path / "mlflow.db"
    seed_store(db)  # a new store, without the schema migrations (tests/helpers/mlflow_store.py)
    proc = subprocess.run(
        [sys.executable, str(ROOT / "scripts/generate.py"), "--config-name", "generate_drives",
         f"out_dir={out}", "n_drives=6", "seed=5", "workers=2", *TINY[2:-1], "mlflow.enabled=true",
         f"mlflow.tracking_uri=sqlite:///{db}", f"mlflow.artifact_location={tmp_path / 'artifacts'}",
         f"hydra.run.dir={tmp_path / 'h'}"], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "drives/s" in proc.stdout
    assert data_files(out) == data_files(made[0])  # any worker count, either entry point
    assert verify_dataset(out) == []
    manifest = json.loads((out / "manifest.json").read_text())
    r = mlflow.MlflowClient(tracking_uri=f"sqlite:///{db}").get_run(manifest["mlflow"]["run_id"])
    assert r.data.metrics["n_drives"] == 6 and r.data.metrics["n_tyres"] == 3
    assert r.data.metrics["drives_per_s"] > 0 and r.data.params["layout"] == "drives"
    (inp,) = r.inputs.dataset_inputs
    assert inp.dataset.digest == manifest["dataset_sha256"][:32]


def test_layout_labels_and_manifest_counts(ds, made):
    m, labels = ds.manifest, ds.labels
    assert ds.layout == m["layout"] == "drives" and m["n_drives"] == 6 and m["n_tyres"] == 3
    assert m["n_traces"] == len(labels) == len(ds.strain) == made[1]["n_traces"] == made[1]["generated"]
    assert ds.strain.shape[1] == 256 and ds.clean is not None
    assert set(labels.columns) == set(DRIVE_LABEL_UNITS) == set(m["label_units"])
    np.testing.assert_array_equal(labels.trace_id, np.arange(len(labels)))
    assert sum(m["drives_per_wear_level"].values()) == 6 and sum(m["tyres_per_wear_level"].values()) == 3
    assert sum(m["counts_per_wear_level"].values()) == len(labels)
    assert m["shards"][0]["n_traces"] == (labels.shard == 0).sum() and len(m["shards"]) == 3
    assert set(labels.groupby("shard").drive_id.nunique()) == {2}  # a shard holds whole drives
    assert str(labels.cycle.dtype) == "category" and set(labels.cycle.cat.categories) == {
        "wltc_class3b", "nedc", "constant"}
    assert "layout: drives" in (made[0] / "datacard.md").read_text()


def test_tyre_nuisances_constant_within_a_tyre_and_different_between_tyres(ds):
    labels = ds.labels
    per_tyre = labels.groupby("tyre_id")[TYRE_COLUMNS + ["drive_id"]]
    assert (per_tyre.nunique()[TYRE_COLUMNS] == 1).all().all()  # one wear level, gauge, structure
    first = labels.groupby("tyre_id")[TYRE_COLUMNS].first()
    for c in TYRE_COLUMNS[3:]:
        assert first[c].nunique() == 3, c  # each tyre its own draw
    ratio = labels.mu_d / labels.mu_s
    assert (ratio.groupby(labels.tyre_id).agg(np.ptp) < 1e-12).all()  # the compound's mu_d / mu_s
    np.testing.assert_array_equal(labels.tyre_id, labels.drive_id // 2)  # 2 drives per tyre, unique ids
    for c in ("sensor_drift_ue", "trigger_jitter_deg"):  # per revolution
        g = labels.groupby("drive_id")[c]
        assert (g.nunique() == g.size()).all() and (g.size() > 1).all()


def test_the_slip_meets_the_demand_and_the_strain_is_that_of_the_labels(ds):
    labels, tol = ds.labels, ds.manifest["slip"]["tolerance_N"]
    ok = ~labels.slip_saturated
    assert ok.all()  # dry-ish roads, gentle cycles
    assert np.max(np.abs(labels.Fx_N - labels.Fx_demand_N)[ok]) <= tol
    rows = np.linspace(0, len(labels) - 1, 40).astype(int)
    sub = labels.iloc[rows]
    res = simulate_batch(PAPER_205_55R16, n_angles=256, **{k: np.asarray(v) for k, v in physics_inputs(sub).items()})
    assert np.max(np.abs(res.Fx_N - sub.Fx_demand_N.to_numpy())) <= tol  # a direct simulation at the label
    np.testing.assert_allclose(ds.clean[rows], res.strain, rtol=0, atol=1e-6 * np.abs(res.strain).max())
    assert (labels.slip_ratio[labels.Fx_demand_N > 200] > 0).all()
    assert (labels.slip_ratio[labels.Fx_demand_N < -200] < 0).all()
    fz = labels.Fx_demand_N / labels.load_N
    expect = np.where(fz > 0.05, "accelerating", np.where(fz < -0.05, "braking", "cruising"))
    np.testing.assert_array_equal(labels.regime.astype(str), expect)


def test_loads_and_forces_are_those_of_the_vehicle(ds, made):
    job, _ = build_drive_job(compose_drives_config([f"out_dir={made[0]}", *TINY]))
    labels = ds.labels
    fz, fx = job.vehicle.instrumented(labels.speed_kmh / 3.6, labels.accel_mps2)
    np.testing.assert_allclose(labels.load_N, fz, rtol=1e-12)
    np.testing.assert_allclose(labels.Fx_demand_N, fx, rtol=1e-12, atol=1e-9)
    static = job.vehicle.weight_N * (1 - job.vehicle.cg_to_front_axle_m / job.vehicle.wheelbase_m) / 2
    accel = labels.accel_mps2 > 0.3
    assert (labels.load_N[accel] < static).all() and (labels.load_N[labels.accel_mps2 < -0.3] > static).all()


def test_time_axis_and_drive_index(ds):
    labels = ds.labels
    np.testing.assert_allclose(labels.time_s, labels.revolution / 2.0)
    assert labels.time_s.max() < 30 and (labels.speed_kmh >= 5).all()
    index = ds.drives()
    assert sorted(index) == list(range(6)) and sum(len(r) for r in index.values()) == len(labels)
    shuffled = labels.sample(frac=1.0, random_state=0)
    for d, rows in drive_index(shuffled).items():
        part = shuffled.iloc[rows]
        assert (part.drive_id == d).all() and part.time_s.is_monotonic_increasing
    for rows in index.values():
        part = labels.iloc[rows]
        assert part.pressure_kPa.nunique() == 1 and part.pressure_state.nunique() == 1  # one per drive
        assert part.road_section.is_monotonic_increasing and part.distance_m.is_monotonic_increasing
        assert (part.groupby("road_section").mu_s.nunique() == 1).all()
    assert labels.groupby("drive_id").road_section.max().max() >= 2  # friction changes within a drive


def test_resume_after_interruption_gives_the_same_bytes(made, tmp_path):
    out = tmp_path / "d"
    base = [f"out_dir={out}", "workers=1", *TINY]
    first = run(compose_drives_config([*base, "shard=1"]))  # one shard made, then "interrupted"
    assert first["status"] == "shard" and not (out / "manifest.json").exists()
    rest = run(compose_drives_config(base))
    assert rest["drives_generated"] == 4 and rest["generated"] == ds_len(made) - first["generated"]
    assert data_files(out) == data_files(made[0])
    (out / "shard-00002.json").unlink()  # a crash before the record: that shard is made again
    (out / "manifest.json").unlink()
    assert run(compose_drives_config(base))["drives_generated"] == 2
    assert data_files(out) == data_files(made[0])
    assert run(compose_drives_config(base))["generated"] == 0  # complete: nothing to do


def ds_len(made):
    return json.loads((made[0] / "manifest.json").read_text())["n_traces"]


def test_other_seed_other_data_and_another_plan_is_refused(made, tmp_path):
    from learn.config import ConfigError

    with pytest.raises(ConfigError, match=r"road\.mu_s\.max"):
        run(compose_drives_config([f"out_dir={made[0]}", *TINY, "road.mu_s.max=1.0"]))
    out = tmp_path / "d"
    run(compose_drives_config([f"out_dir={out}", *TINY, "seed=6", "n_drives=2"]))
    a = pd.read_parquet(out / "labels.parquet")
    b = pd.read_parquet(made[0] / "labels.parquet")
    assert not np.array_equal(a.pressure_kPa.unique(), b.pressure_kPa[b.drive_id < 2].unique())


def test_low_friction_saturates_and_says_so(tmp_path):
    out = tmp_path / "ice"
    run(compose_drives_config([f"out_dir={out}", *TINY, "n_drives=2", "road.mu_s.min=0.05",
                               "road.mu_s.max=0.06", "cycle=wltc_class3b", "drive.speed_scale.min=1.1",
                               "drive.speed_scale.max=1.1", "seed=1"]))
    labels = open_dataset(out).labels
    sat = labels.slip_saturated.to_numpy()
    assert sat.any() and not sat.all()
    assert (np.abs(labels.Fx_N[sat]) < np.abs(labels.Fx_demand_N[sat])).all()
    assert (np.abs(labels.Fx_demand_N[sat]) > 0.5 * labels.mu_d[sat] * labels.load_N[sat]).all()
    assert np.max(np.abs(labels.Fx_N - labels.Fx_demand_N)[~sat]) <= 1.0
    assert json.loads((out / "manifest.json").read_text())["slip"]["saturated_traces"] == int(sat.sum())


def test_the_reader_reads_both_layouts(tiny_dataset, tiny_drive_dataset):
    assert tiny_dataset.layout == "traces"
    with pytest.raises(ValueError, match="drive dataset"):
        tiny_dataset.drives()
    with pytest.raises(ValueError, match="drive_id"):
        drive_index(tiny_dataset.labels)
    ds = tiny_drive_dataset
    assert ds.layout == "drives" and ds.manifest["n_tyres"] == 2 and len(ds.drives()) == 4
    rows = ds.drives()[3]
    np.testing.assert_array_equal(ds.strain[rows], np.asarray(ds.strain)[rows])  # fancy index = full read
    assert ds.strain[rows].shape == (len(rows), 256) and ds.labels.tyre_id.iloc[rows].eq(1).all()


def test_a_shard_without_revolutions_keeps_the_categories_and_completes(tmp_path):
    """Seed 0's drive 1 stands still for its 1 s: its shard has no rows, and parquet gives back its
    categorical columns without categories; the dataset must still finish (data card, manifest)."""
    out = tmp_path / "d"
    run(compose_drives_config([f"out_dir={out}", "n_drives=2", "seed=0", "drive.duration_s=1",
                               "storage.drives_per_shard=1", "storage.n_angles=128", "workers=1", "progress=false",
                               "mlflow.enabled=false"]))
    ds = open_dataset(out, verify=True)
    assert [s["n_traces"] for s in ds.manifest["shards"]] == [1, 0] and (out / "datacard.md").is_file()
    assert str(ds.labels.regime.dtype) == "category" and list(ds.labels.regime.cat.categories) == [
        "cruising", "accelerating", "braking"]
    for col in ("cycle", "driving_style", "vehicle_class", "wheel_position", "driven_axle", "pressure_state"):
        assert str(ds.labels[col].dtype) == "category", col
    assert verify_dataset(out) == []
