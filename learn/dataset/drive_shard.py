"""One shard of a drive dataset: tyres, drives, vehicle forces, slip inversion, physics, sensor.

For the shard's drives (:meth:`DriveJob.shard_rows`), vectorised over all their revolutions:

1. the tyre table (:meth:`DriveJob.tyre_table`: the tyre, its car and wheel) and the drives
   (:meth:`DrivePlan.draw`, :meth:`Fleet.drive_table`: cycle, style, pressure, payload);
2. per revolution, the instrumented wheel's F_z and demanded F_x (the laden car, :class:`Vehicle`);
3. the slip ratio for that F_x (:mod:`learn.dataset.slip`: the physics' force solve for
   demands well inside the friction limit; for the others one F_x(kappa) table per drive, then
   Newton / bisection steps that simulate only the traces not yet within the tolerance; each
   trace keeps the strain of its final slip ratio);
4. the sensor (:class:`SensorModel`) per drive, from ``SeedSequence(seed, (4, drive_id))``,
   with the tyre's gauge gain and offset; drift, jitter and noise per revolution.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np
import pandas as pd

from physics import simulate_batch, simulate_batch_at_force

from .drive_job import DriveJob
from .drives import PRESSURE_STATES
from .fleet import CLASS_RANGES
from .job import PHYSICS_LABELS
from .sampling import REGIMES, STIFFNESS
from .sensor import SENSOR_LABEL_UNITS
from .slip import solve_demands, tabulate
from .storage import ShardWriter
from .stream import write_streams
from .vehicle import DRIVEN_AXLES, WHEELS

__all__ = ["generate_drive_shard", "REGIME_FX_OVER_FZ"]

#: |F_x demand / F_z| up to which a revolution counts as cruising [-] (about |kappa| = 0.003).
REGIME_FX_OVER_FZ = 0.05
_TYRE_FIELDS = ("unitire_n", "unitire_lambda", "unitire_skew", "zeta")


def _tyre_inputs(tyres, rows) -> dict:
    """Per-trace :func:`physics.simulate_batch` tyre keywords for tyre rows ``rows``."""
    out = {k: tyres[k][rows] for k in _TYRE_FIELDS}
    out.update({field: tyres[column][rows] for field, column in STIFFNESS.items()})
    return out


def generate_drive_shard(job: DriveJob, index: int) -> dict:
    """Compute and write shard ``index`` (whole drives); return its record (deterministic)."""
    from threadpoolctl import threadpool_limits

    t0 = time.perf_counter()
    first, n_drv = job.shard_rows(index)
    drives, revs = job.drive_plan.draw(job.seed, np.arange(first, first + n_drv))
    drv = revs["drive"]                                       # row in `drives` of each trace
    per_drive = job.drive_table(drives["drive_id"])          # tyre, wear and gauge gain of each drive
    tyre_of_drive, tyres, wear_mm = per_drive["tyre"], per_drive["tyres"], per_drive["wear_mm"]
    tyre = tyre_of_drive[drv]
    drives.update(job.fleet.drive_table(job.seed, drives["drive_id"], tyres["max_payload_kg"][tyre_of_drive]))
    cars = _cars(job, tyres, tyre_of_drive, drives)          # the laden car of each drive
    load, demand = _select(cars, drv).instrumented(revs["speed_mps"], revs["accel_mps2"])
    mu_s = revs["mu_s"]
    ratio = tyres["mu_d_over_mu_s"][tyre]
    n = len(drv)
    inputs = {"load_N": load, "pressure_Pa": drives["pressure_kPa"][drv] * 1e3,
              "speed_mps": revs["speed_mps"], "wear_m": wear_mm[drv] * 1e-3,
              "mu_s": mu_s, "mu_d": mu_s * ratio, **_tyre_inputs(tyres, tyre)}
    clean = np.empty((n, job.n_angles))
    extra = {k: np.empty(n) for k in PHYSICS_LABELS}

    def keep(rows, res):
        clean[rows] = res.strain
        for column, (attr, scale) in PHYSICS_LABELS.items():
            extra[column][rows] = getattr(res, attr) * scale

    def evaluate(rows, kappa):
        res = simulate_batch(job.tire, slip_ratio=kappa, n_angles=job.n_angles, load_grid=job.load_grid,
                             **{k: v[rows] for k, v in inputs.items()})
        keep(rows, res)
        return res.Fx_N

    def evaluate_at_force(rows, Fx_N):
        res = simulate_batch_at_force(job.tire, Fx_N=Fx_N, n_angles=job.n_angles, load_grid=job.load_grid,
                                      **{k: v[rows] for k, v in inputs.items()})
        keep(rows, res)
        return res.slip_ratio, res.Fx_N

    with threadpool_limits(1):
        slip = _solve_slip(job, drives, tyres, tyre_of_drive, wear_mm, drv, load, mu_s, demand, evaluate,
                           evaluate_at_force if job.tire.tread_shear == "kinematic" else None, inputs, cars)
    labels = _labels(job, drives, revs, tyres, tyre, per_drive["labels"], load, demand, slip, inputs, extra, cars)
    sensor_cols = []
    with ShardWriter(job.out_dir, index, n, job.n_angles, job.plan_hash, job.store_clean) as w:
        for i, d in enumerate(drives["drive_id"]):  # per drive: its own seed, one gauge per tyre
            rows = np.flatnonzero(drv == i)  # contiguous: revolutions are drive by drive
            if rows.size == 0:
                continue
            rng = np.random.default_rng(np.random.SeedSequence(job.seed, spawn_key=(4, int(d))))
            t = tyre_of_drive[i]
            w.strain[rows], drawn = job.sensor.apply(
                clean[rows], extra["omega_rad_s"][rows], rng, band_limit=job.tire.n_modes,
                gain=np.full(rows.size, per_drive["sensor_gain"][i]),
                offset=np.full(rows.size, tyres["sensor_offset_ue"][t] * 1e-6))
            sensor_cols.append(drawn)
        if job.store_clean:
            w.clean[:] = clean
        for k in SENSOR_LABEL_UNITS:
            labels[k] = np.concatenate([np.empty(0)] + [s[k] for s in sensor_cols])
        w.labels = labels
        if "stream" in job.data_config:  # the continuous gauge signal of every drive (learn/dataset/stream.py)
            write_streams(job, w, drives, revs, tyres, tyre_of_drive, inputs, slip["slip_ratio"], extra["omega_rad_s"])
        w.extra = {"compute_s": round(time.perf_counter() - t0, 4), "n_drives": int(n_drv),
                   "slip_evaluations": int(slip["evaluations"].sum())}
    return w.record


def _cars(job, tyres, tyre_of_drive, drives):
    """The laden car of each drive: a :class:`Vehicle` with one element per drive."""
    if job.vehicle is not None:
        return job.vehicle
    keys = (*CLASS_RANGES, "wheel")
    return job.fleet.vehicles({k: tyres[k][tyre_of_drive] for k in keys}, drives)


def _select(cars, rows):
    """The cars of ``rows`` (a fleet's per-drive arrays indexed; one car stays as it is)."""
    if np.ndim(cars.mass_kg) == 0:
        return cars
    return dataclasses.replace(cars, **{f.name: getattr(cars, f.name)[rows] for f in dataclasses.fields(cars)
                                        if isinstance(getattr(cars, f.name), np.ndarray)})


def _solve_slip(job, drives, tyres, tyre_of_drive, wear_mm, drv, load, mu_s, demand, evaluate, evaluate_at_force,
                inputs, cars):
    """:func:`solve_demands`, with one F_x(kappa) table per drive (its tyre at its pressure) where needed."""
    if len(drv) == 0:
        return {k: np.empty(0) for k in ("slip_ratio", "Fx_N", "saturated", "evaluations")}
    return solve_demands(drv, load, mu_s, inputs["mu_d"], demand, evaluate, evaluate_at_force,
                         lambda need: _tables(job, drives, tyres, tyre_of_drive, wear_mm, drv, load, inputs, cars,
                                              need),
                         job.slip_tolerance_N, job.slip_max_iterations)


def _tables(job, drives, tyres, tyre_of_drive, wear_mm, drv, load, inputs, cars, need):
    """The F_x(kappa) tables of drives ``need`` (sorted rows of ``drives``), in that order."""
    lo, hi, speed = np.empty(len(need)), np.empty(len(need)), np.empty(len(need))
    static = np.broadcast_to(_select(cars, need).instrumented(np.full(len(need), 10.0),
                                                              np.zeros(len(need)))[0], (len(need),))
    for k, i in enumerate(need):  # per drive (not per trace): the load range and a reference speed
        m = drv == i
        lo[k], hi[k] = (load[m].min(), load[m].max()) if m.any() else (static[k], static[k])
        speed[k] = inputs["speed_mps"][m].mean() if m.any() else 10.0
    t = tyre_of_drive[need]
    groups = {"pressure_Pa": drives["pressure_kPa"][need] * 1e3, "speed_mps": speed,
              "wear_m": wear_mm[need] * 1e-3, "mu_d": tyres["mu_d_over_mu_s"][t], **_tyre_inputs(tyres, t)}
    return tabulate(job.tire, groups, lo, hi, load_grid=job.load_grid)


def _labels(job, drives, revs, tyres, tyre, wear_labels, load, demand, slip, inputs, extra, cars) -> pd.DataFrame:
    drv = revs["drive"]
    names = list(job.drive_plan.cycle_names)
    axle = DRIVEN_AXLES.index(job.vehicle.driven_axle) if job.vehicle is not None else \
        np.array([DRIVEN_AXLES.index(c.driven_axle) for c in job.fleet.classes])[tyres["vehicle_class"][tyre]]
    ratio = demand / load
    regime = np.where(ratio > REGIME_FX_OVER_FZ, 1, np.where(ratio < -REGIME_FX_OVER_FZ, 2, 0))
    frame = pd.DataFrame({
        "tyre_id": tyres["tyre_id"][tyre], "drive_id": drives["drive_id"][drv],
        "revolution": revs["revolution"], "time_s": revs["time_s"],
        "cycle": pd.Categorical.from_codes(drives["cycle"][drv], categories=names),
        "driving_style": pd.Categorical.from_codes(drives["style"][drv],
                                                   categories=[s.name for s in job.drive_plan.styles]),
        "vehicle_class": pd.Categorical.from_codes(tyres["vehicle_class"][tyre], categories=list(job.fleet.names)),
        "wheel_position": pd.Categorical.from_codes(tyres["wheel"][tyre], categories=list(WHEELS)),
        "driven_axle": pd.Categorical.from_codes(np.broadcast_to(axle, drv.shape), categories=list(DRIVEN_AXLES)),
        "vehicle_mass_kg": np.broadcast_to(cars.mass_kg, drives["drive_id"].shape)[drv],
        "payload_kg": drives["payload_kg"][drv], "payload_fraction": drives["payload_fraction"][drv],
        "cycle_time_s": revs["cycle_time_s"], "distance_m": revs["distance_m"],
        **{k: v[drv] for k, v in wear_labels.items()}, "load_N": load,
        "pressure_kPa": drives["pressure_kPa"][drv],
        "pressure_state": pd.Categorical.from_codes(drives["pressure_state"][drv], categories=PRESSURE_STATES),
        "speed_kmh": revs["speed_mps"] * 3.6, "accel_mps2": revs["accel_mps2"], "Fx_demand_N": demand,
        "slip_ratio": slip["slip_ratio"], "slip_saturated": slip["saturated"].astype(bool),
        "regime": pd.Categorical.from_codes(regime, categories=REGIMES),
        "road_section": revs["road_section"], "mu_s": inputs["mu_s"], "mu_d": inputs["mu_d"],
        **{k: tyres[k][tyre] for k in ("unitire_n", "unitire_lambda", "unitire_skew", "zeta")},
        **{column: tyres[column][tyre] for column in STIFFNESS.values()},
        **extra,
    })
    return frame
