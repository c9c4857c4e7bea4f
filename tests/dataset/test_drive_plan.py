"""Driving cycles, the stochastic driver, tyre and drive draws, and the drive config's checks."""

from importlib import resources

import numpy as np
import pytest

from learn.config import ConfigError
from learn.dataset.cycles import CHECKSUMS_KMH, CYCLES, cycle_speed_kmh
from learn.dataset.drive_job import build_drive_job
from learn.dataset.drives import DrivePlan
from learn.dataset.generate import compose_drives_config, run
from learn.dataset.sensor import SensorModel
from physics import PAPER_205_55R16


def _plan(overrides=()):
    job, _ = build_drive_job(compose_drives_config(["out_dir=unused", *overrides]))
    return job


def test_wltc_class3b_table_matches_the_published_checksum_and_names_its_source():
    v = cycle_speed_kmh("wltc_class3b")
    assert v.shape == (1801,) and round(float(v.sum()), 1) == CHECKSUMS_KMH["wltc_class3b.csv"] == 83758.6
    assert v.max() == 131.3 and v[0] == v[-1] == 0.0 and not v.flags.writeable
    header = resources.files("learn.dataset.cycles").joinpath("wltc_class3b.csv").read_text()[:400]
    assert "UN GTR No. 15" in header and "Annex 1" in header
    nedc = cycle_speed_kmh("nedc")
    assert nedc.shape == (1180,) and round(float(nedc.sum()), 4) == CHECKSUMS_KMH["nedc.csv"]
    assert nedc.max() == 120.0


def test_wltc_phases_partition_the_cycle_and_start_and_end_at_standstill():
    phases = ["wltc_class3b_low", "wltc_class3b_medium", "wltc_class3b_high", "wltc_class3b_extra_high"]
    parts = [cycle_speed_kmh(p) for p in phases]
    assert [len(p) for p in parts] == [590, 433, 455, 323]
    np.testing.assert_array_equal(np.concatenate(parts), cycle_speed_kmh("wltc_class3b"))
    assert all(p[0] == 0 and p[-1] == 0 for p in parts)  # a repeated cycle is continuous
    assert [round(float(p.max()), 1) for p in parts] == [56.5, 76.6, 97.4, 131.3]
    assert set(CYCLES) >= {"wltc_class3b", "nedc", "constant", *phases}


def test_without_driver_variation_the_speed_is_the_cycle():
    job = _plan(["drive.speed_scale.min=1", "drive.speed_scale.max=1", "drive.perturbation_pct_rms=0",
                 "drive.min_speed_kmh=0.001", "cycle=mixed"])
    drives, revs = job.drive_plan.draw(11, range(8))
    names = [n for n, _ in job.drive_plan.cycles]
    for i in range(8):
        m = revs["drive"] == i
        cycle = cycle_speed_kmh(names[drives["cycle"][i]], job.drive_plan.constant_speed_kmh)
        k = ((drives["cycle_offset_s"][i] + revs["time_s"][m]).astype(int)) % len(cycle)
        np.testing.assert_allclose(revs["speed_mps"][m] * 3.6, cycle[k], atol=1e-9)
        assert np.all(cycle[k] >= 0.001)  # only standstill is left out


def test_acceleration_and_distance_are_the_derivative_and_integral_of_speed():
    job = _plan(["drive.revolution_rate_Hz=100", "drive.duration_s=300", "drive.min_speed_kmh=0.001"])
    _, revs = job.drive_plan.draw(3, [0])
    t, v, a, s = revs["time_s"], revs["speed_mps"], revs["accel_mps2"], revs["distance_m"]
    gap = np.diff(t) < 0.0101  # neighbours (no standstill between)
    mid = np.flatnonzero(gap[:-1] & gap[1:]) + 1
    np.testing.assert_allclose((v[mid + 1] - v[mid - 1]) / (t[mid + 1] - t[mid - 1]), a[mid], atol=0.02)
    run_end = np.flatnonzero(~gap)[0] + 1 if (~gap).any() else len(t)  # first run without standstill
    trapezoid = np.cumsum(np.r_[0, 0.5 * (v[1:run_end] + v[:run_end - 1]) * np.diff(t[:run_end])])
    np.testing.assert_allclose(s[:run_end] - s[0], trapezoid, rtol=1e-3, atol=0.05)
    assert np.all(np.diff(s) >= -1e-9) and np.all(v >= 0)
    assert np.abs(a).max() < 3.0  # WLTC peaks at ~1.6 m/s^2, scaled by at most 1.1 plus the perturbation


def test_a_full_1800_s_drive_and_per_drive_draws():
    job = _plan(["drive.duration_s=1800"])
    drives, revs = job.drive_plan.draw(5, [0, 1])
    for i in range(2):
        t = revs["time_s"][revs["drive"] == i]
        assert t.max() <= 1799 and 1400 < t.size < 1800 and np.all(np.diff(t) > 0)  # standstill left out
    assert np.all(revs["speed_mps"] * 3.6 >= job.drive_plan.min_speed_kmh)
    one, r1 = job.drive_plan.draw(5, [1])  # drive 1 alone: the same draws as among others
    np.testing.assert_array_equal(r1["speed_mps"], revs["speed_mps"][revs["drive"] == 1])
    assert one["pressure_kPa"][0] == drives["pressure_kPa"][1]
    other, _ = job.drive_plan.draw(6, [1])
    assert other["pressure_kPa"][0] != drives["pressure_kPa"][1]


def test_pressure_states_and_friction_sections():
    job = _plan(["road.section_length_m.min=100", "road.section_length_m.max=200"])
    drives, revs = job.drive_plan.draw(2, range(40))
    p, warm = drives["pressure_kPa"], drives["pressure_state"] == 1
    assert 5 < warm.sum() < 35
    lo, hi = job.drive_plan.cold_kPa
    assert (lo, hi) == (190.0, 270.0)  # the default: under- to over-inflated around the 230 kPa placard
    assert np.all((p[~warm] >= lo) & (p[~warm] <= hi))
    assert np.all((p[warm] >= lo * 1.10) & (p[warm] <= hi * 1.15))
    for i in range(40):
        m = revs["drive"] == i
        sec, mu = revs["road_section"][m], revs["mu_s"][m]
        assert np.all(np.diff(sec) >= 0) and sec.max() >= 3  # sections follow the road
        for s in np.unique(sec):
            assert np.ptp(mu[sec == s]) == 0  # friction is constant over a section
    assert 0.5 <= revs["mu_s"].min() and revs["mu_s"].max() <= 1.1


def test_tyre_table_is_stable_balanced_and_seeded():
    job = _plan()
    sensor = SensorModel.from_config({"noise_ue_rms": 0, "gain_error_pct_rms": 1, "offset_ue_rms": 20,
                                      "drift_ue_rms": 0, "trigger_jitter_deg_rms": 0, "sample_rate_Hz": None})
    big = job.tyre_plan.table(PAPER_205_55R16, sensor, 9, 30)
    small = job.tyre_plan.table(PAPER_205_55R16, sensor, 9, 7)
    for k, v in small.items():
        np.testing.assert_array_equal(v, big[k][:7], err_msg=k)  # tyre j does not depend on the count
    counts = np.bincount(big["wear_level"], minlength=13)
    assert counts.max() - counts.min() <= 1
    assert np.std(big["sensor_gain"] - 1) == pytest.approx(0.01, rel=0.5)
    assert np.std(big["sensor_offset_ue"]) == pytest.approx(20, rel=0.5)
    other = job.tyre_plan.table(PAPER_205_55R16, sensor, 10, 7)
    assert not np.array_equal(other["k_x_N_m2"], small["k_x_N_m2"])


def test_defaults_are_valid():
    job = _plan()
    assert job.n_drives == 100 and job.n_shards == 10 and job.n_tyres == 25
    assert job.drive_plan.cycles == (("wltc_class3b", 1.0),) and job.drive_plan.duration_s == 600
    assert job.drive_plan.n_revolutions == 600 and job.wear_levels_mm == tuple(0.5 * i for i in range(13))
    assert job.vehicle.driven_axle == "front" and job.vehicle.instrumented_wheel == "front_left"
    assert isinstance(job.drive_plan, DrivePlan) and job.slip_tolerance_N == 1.0


@pytest.mark.parametrize(("override", "key"), [
    ("n_drives=0", "n_drives"),
    ("drive.duration_s=0", "drive.duration_s"),
    ("drive.revolution_rate_Hz=0", "drive.revolution_rate_Hz"),
    ("drive.speed_scale.min=2", "drive.speed_scale"),
    ("cycle.names=[wltc_class3b,ftp75]", "cycle.names"),
    ("cycle.weights=[1,2]", "cycle.names and cycle.weights"),
    ("tyres.drives_per_tyre=0", "tyres.drives_per_tyre"),
    ("vehicle.brake_balance_front=1.5", "vehicle.brake_balance_front"),
    ("vehicle.mass_kg=9000", "vehicle.mass_kg"),
    ("pressure.cold_kPa.min=300", "pressure.cold_kPa.min"),
    ("pressure.warm_fraction=2", "pressure.warm_fraction"),
    ("road.mu_s.min=0", "road.mu_s.min"),
    ("slip.tolerance_N=0", "slip.tolerance_N"),
    ("sampling.wear_levels_mm.max=11", "sampling.wear_levels_mm.max"),
    ("sampling.unitire_skew.max=0.3", "sampling.unitire_skew"),
    ("storage.drives_per_shard=0", "storage.drives_per_shard"),
    ("sensor.sample_rate_Hz=1000", "sensor.sample_rate_Hz"),
    ("+drive.gear=3", "drive.gear"),
    ("layout=traces", "layout"),
])
def test_bad_drive_config_names_the_key_before_any_work(tmp_path, override, key):
    cfg = compose_drives_config([f"out_dir={tmp_path / 'd'}", "progress=false", "mlflow.enabled=false", override])
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")) as err:
        run(cfg)
    assert "\n" not in str(err.value)
    assert not (tmp_path / "d").exists()


@pytest.mark.parametrize(("overrides", "key"), [
    (["n_drives=1", "drive.duration_s=1", "seed=4"], "drive.min_speed_kmh"),  # the one drive stands still
    (["drive.min_speed_kmh=100", "seed=7"], "drive.min_speed_kmh"),  # never that fast in 30 s
    (["drive.max_speed_kmh=10", "drive.min_speed_kmh=20"], "drive.max_speed_kmh = 10 km/h must be above drive.min"),
    (["cycle.names=[constant]", "cycle.weights=[1]", "cycle.constant_speed_kmh=20", "drive.min_speed_kmh=50"],
     "drive.min_speed_kmh = 50 km/h must be below"),
    (["sensor=sampled_10kHz", "drive.min_speed_kmh=0.1"], "raise drive.min_speed_kmh"),
    (["stream.enabled=maybe"], "stream.enabled must be true or false"),  # a truthy string is not true
    (["stream=1"], "stream must be true, false or a mapping"),
    (["stream=yes"], "stream must be true, false or a mapping"),
])
def test_plans_without_a_revolution_and_bad_stream_switches_are_refused_by_name(tmp_path, overrides, key):
    cfg = compose_drives_config([f"out_dir={tmp_path / 'd'}", "n_drives=2", "drive.duration_s=30",
                                 "storage.n_angles=128", "workers=1", "progress=false", "mlflow.enabled=false",
                                 *overrides])
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")) as err:
        run(cfg)
    assert "\n" not in str(err.value)
    assert not (tmp_path / "d").exists()
