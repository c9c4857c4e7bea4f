"""A fleet of cars in the drive layout: classes, payloads, wheel positions (learn/dataset/fleet.py)."""

import numpy as np
import pytest

from learn.config import ConfigError, compose, to_container
from learn.data import open_dataset
from learn.dataset.fleet import Fleet, payload_band
from learn.dataset.generate import compose_drives_config, run
from learn.dataset.vehicle import GRAVITY_M_S2, WHEELS

# 12 drives of 40 s, one per tyre, 1 revolution per second: every class can appear.
TINY = ["fleet=passenger_205_55r16", "n_drives=12", "seed=11", "tyres.drives_per_tyre=1", "drive.duration_s=40",
        "drive.revolution_rate_Hz=1", "storage.n_angles=256", "storage.drives_per_shard=6", "progress=false",
        "mlflow.enabled=false", "workers=1"]


@pytest.fixture(scope="module")
def section():
    cfg = compose("generate_drives", ["out_dir=x", "fleet=passenger_205_55r16"])
    return to_container(cfg.fleet), to_container(cfg.vehicle)


@pytest.fixture(scope="module")
def fleet(section):
    return Fleet.from_config(*section)


@pytest.fixture(scope="module")
def ds(tmp_path_factory):
    out = tmp_path_factory.mktemp("fleet") / "d"
    run(compose_drives_config([f"out_dir={out}", *TINY]))
    return open_dataset(out)


def test_tyre_cars_are_stable_seeded_and_follow_the_class_weights(fleet):
    big, small = fleet.tyre_table(4, 4000), fleet.tyre_table(4, 9)
    for k, v in small.items():
        np.testing.assert_array_equal(v, big[k][:9], err_msg=k)  # tyre j's car does not depend on the count
    share = np.bincount(big["vehicle_class"], minlength=len(fleet.classes)) / 4000
    np.testing.assert_allclose(share, [c.weight for c in fleet.classes], atol=0.03)
    np.testing.assert_allclose(np.bincount(big["wheel"], minlength=4) / 4000, 0.25, atol=0.03)
    for i, c in enumerate(fleet.classes):
        rows = big["vehicle_class"] == i
        for key, (lo, hi) in c.ranges.items():
            assert np.all((big[key][rows] >= lo) & (big[key][rows] <= hi)), (c.name, key)
    assert not np.array_equal(fleet.tyre_table(5, 9)["mass_kg"], small["mass_kg"])


def test_payload_moves_the_mass_and_the_axle_loads_by_the_lever_rule(fleet):
    cars = {k: v[:200] for k, v in fleet.tyre_table(1, 200).items()}
    pay = fleet.drive_table(1, np.arange(200), cars["max_payload_kg"])
    assert 0.25 < np.mean(pay["payload_fraction"] == 0) < 0.55  # driver only in ~40 % of drives
    assert np.all((pay["payload_fraction"] >= 0) & (pay["payload_fraction"] <= 1))
    laden, empty = fleet.vehicles(cars, pay), fleet.vehicles(cars, {**pay, "payload_kg": 0 * pay["payload_kg"]})
    z = np.zeros(200)
    fz, fz0 = laden.wheel_loads_N(z), empty.wheel_loads_N(z)
    np.testing.assert_allclose(fz.sum(0), (cars["mass_kg"] + pay["payload_kg"]) * GRAVITY_M_S2, rtol=1e-12)
    # the payload's weight goes to the axles in the ratio of its distance from each
    x = pay["payload_x_frac"]
    np.testing.assert_allclose((fz - fz0)[2:].sum(0), pay["payload_kg"] * GRAVITY_M_S2 * x, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(fz0[:2].sum(0) / (cars["mass_kg"] * GRAVITY_M_S2), cars["front_axle_share"], rtol=1e-12)
    assert list(payload_band([0.0, 0.2, 0.5, 0.9, 1.0])) == ["driver only", "light", "medium", "full", "full"]


def test_the_load_index_bounds_every_static_wheel_load(section, fleet):
    assert fleet.heaviest_wheel_load_N(0.0) <= fleet.load_index_kg * GRAVITY_M_S2
    cfg, vehicle = section
    heavy = {**cfg, "classes": {**cfg["classes"], "compact_mpv": {**cfg["classes"]["compact_mpv"],
                                                                  "max_payload_kg": {"min": 700, "max": 800}}}}
    with pytest.raises(ConfigError, match=r"fleet\.classes\.compact_mpv.*load_index_kg"):
        Fleet.from_config(heavy, vehicle)


@pytest.mark.parametrize(("override", "key"), [
    ("fleet.classes.compact_rwd.driven_axle=both", "fleet.classes.compact_rwd.driven_axle"),
    ("+fleet.classes.compact_rwd.front_drive_share={min:0.5,max:0.6}", "fleet.classes.compact_rwd.front_drive_share"),
    ("~fleet.classes.compact_awd.front_drive_share", "fleet.classes.compact_awd.front_drive_share"),
    ("fleet.classes.compact_sedan.mass_kg.min=1500", "fleet.classes.compact_sedan.mass_kg"),
    ("fleet.wheel_positions.rear_left=-1", "fleet.wheel_positions.rear_left"),
    ("fleet.payload.driver_only_fraction=2", "fleet.payload.driver_only_fraction"),
    ("fleet.styles.calm.cycles.names=[nedc,ftp75,wltc_class3b]", "fleet.styles.calm.cycles.names"),
    ("fleet.styles.sporty.speed_scale.max=3", "fleet.styles.sporty.speed_scale"),
    # 0.06 mm of tread left: the heaviest wheel fails because of the wear, and the message names the level
    ("sampling.wear_levels_mm.values=[0,10.7]", "at the deepest wear level 10.7 mm of sampling.wear_levels_mm"),
])
def test_bad_fleet_values_name_the_key_before_any_work(tmp_path, override, key):
    cfg = compose_drives_config([f"out_dir={tmp_path / 'd'}", "fleet=passenger_205_55r16", "progress=false",
                                 "mlflow.enabled=false", override])
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        run(cfg)
    assert not (tmp_path / "d").exists()


def test_fleet_drives_carry_their_car_and_its_forces(ds, fleet):
    lab = ds.labels
    per_tyre = lab.groupby("tyre_id")
    for c in ("vehicle_class", "wheel_position", "driven_axle"):
        assert (per_tyre[c].nunique() == 1).all(), c  # a tyre stays on its car and wheel
    assert (lab.groupby("drive_id")[["payload_kg", "vehicle_mass_kg", "driving_style"]].nunique() == 1).all().all()
    assert lab.vehicle_class.nunique() >= 3 and lab.wheel_position.nunique() >= 3
    front = lab.wheel_position.astype(str).str.startswith("front")
    undriven = ((lab.driven_axle == "front") & ~front) | ((lab.driven_axle == "rear") & front)
    assert undriven.any() and (lab.Fx_demand_N[undriven] <= 1e-9).all()  # an undriven wheel only brakes
    driven = ~undriven & (lab.accel_mps2 > 0.5)
    assert (lab.Fx_demand_N[driven] > 0).all()
    # the recorded load is the laden car's: recompute it from the tyre table and the payload labels
    tyres = fleet.tyre_table(11, 12)
    t = lab.tyre_id.to_numpy()
    cars = {k: v[t] for k, v in tyres.items()}
    pay = {"payload_kg": lab.payload_kg.to_numpy(), "payload_x_frac": None, "payload_height_m": None}
    d = fleet.drive_table(11, lab.drive_id.to_numpy(), cars["max_payload_kg"])
    np.testing.assert_allclose(d["payload_kg"], pay["payload_kg"], rtol=1e-12)
    fz, fx = fleet.vehicles(cars, d).instrumented(lab.speed_kmh.to_numpy() / 3.6, lab.accel_mps2.to_numpy())
    np.testing.assert_allclose(lab.load_N, fz, rtol=1e-12)
    np.testing.assert_allclose(lab.Fx_demand_N, fx, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(lab.vehicle_mass_kg, cars["mass_kg"] + d["payload_kg"], rtol=1e-12)
    assert set(ds.manifest["fleet"]["drives_per_class"]) <= {c.name for c in fleet.classes}


def test_a_fleet_of_one_is_the_vehicle_section(tiny_drive_dataset):
    lab = tiny_drive_dataset.labels
    cfg = compose("generate_drives", ["out_dir=x"])
    assert (lab.vehicle_class == cfg.vehicle.name).all() and (lab.payload_kg == 0).all()
    assert (lab.wheel_position == cfg.vehicle.instrumented_wheel).all() and (lab.driving_style == "default").all()
    assert set(WHEELS) == set(lab.wheel_position.cat.categories)


def test_the_per_trace_ranges_cover_the_fleets_operating_envelope():
    """A per-trace model must have seen every condition a fleet drive can put on it: wheel loads of
    every class, driver only to full, at accelerations up to 4 m/s^2 (US06's 3.8 x the sporty
    driver), pressures cold to warm, speeds up to the top speed of the drivers."""
    from learn.dataset.drive_job import build_drive_job
    from learn.dataset.generate import compose_config

    job, _ = build_drive_job(to_container(compose("generate_drives", ["out_dir=x", "fleet=passenger_205_55r16"])))
    ranges = compose_config(["out_dir=x"]).sampling
    lo, hi = job.fleet.wheel_load_range_N(4.0)
    assert ranges.load_N.min <= lo < hi <= ranges.load_N.max
    p = job.drive_plan
    assert ranges.pressure_kPa.min <= p.cold_kPa[0] and p.cold_kPa[1] * (1 + p.warm_rise_pct[1] / 100) \
        <= ranges.pressure_kPa.max
    assert ranges.speed_kmh.min <= p.min_speed_kmh and p.max_speed_kmh <= ranges.speed_kmh.max
    assert ranges.mu_s.min <= p.mu_s[0] and p.mu_s[1] <= ranges.mu_s.max
