"""A drive-dataset run's validated settings (``conf/generate_drives.yaml``) as one picklable job.

The counterpart of :mod:`learn.dataset.job` for the ``drives`` layout: :func:`build_drive_job`
checks the whole config, naming the first bad key, before any work, and hashes the
data-defining part (with :data:`DRIVES_ALGORITHM_VERSION`) into ``plan_hash``. A shard holds
``storage.drives_per_shard`` whole drives.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from physics import TireParameters, simulate_batch

from ..config import ConfigError
from .drives import DrivePlan, TyrePlan
from .fleet import Fleet
from .job import PHYSICS_LABEL_UNITS, _cpu_count
from .sampling import LABEL_UNITS, STIFFNESS, corner_failure
from .schema import load_drives
from .sensor import SENSOR_LABEL_UNITS, SensorModel
from .vehicle import GRAVITY_M_S2, WHEELS, Vehicle

__all__ = ["DRIVES_ALGORITHM_VERSION", "DRIVE_LABEL_UNITS", "DriveJob", "build_drive_job", "check_revolutions"]

#: Bumped whenever the same drive config would give other bytes (part of the plan hash).
DRIVES_ALGORITHM_VERSION = 3  # 3: sensor.trigger (passage), stream label reference_time_s

#: Every label column of a drive dataset with its unit (``labels.parquet`` adds shard, row).
DRIVE_LABEL_UNITS = {
    "trace_id": "index of the trace in the dataset (drive by drive, in time order) [-]",
    "tyre_id": "tyre, unique per tyre; a tyre has one wear level and gauge [-]",
    "drive_id": "drive, unique per drive [-]",
    "revolution": "sampling instant k of the drive, time_s = k / revolution_rate_Hz [-]",
    "time_s": "time since the start of the drive [s]",
    "cycle": "driving cycle of the drive (learn/dataset/cycles)",
    "driving_style": "the driver's style of the drive (fleet styles; 'default' without)",
    "vehicle_class": "class of the tyre's car (fleet classes; the vehicle's name for a fleet of one)",
    "wheel_position": "the tyre's wheel on its car (front_left, front_right, rear_left, rear_right)",
    "driven_axle": "driven axle of the tyre's car (front, rear, all)",
    "vehicle_mass_kg": "mass of the car on the drive, driver and payload included [kg]",
    "payload_kg": "payload of the drive beyond the driver (passengers, luggage) [kg]",
    "payload_fraction": "payload_kg / the car's full payload (0: driver only) [-]",
    "cycle_time_s": "time within the cycle (window offset + time_s, modulo its length) [s]",
    "distance_m": "distance driven since the start of the drive [m]",
    **{k: LABEL_UNITS[k] for k in ("wear_level", "wear_mm", "tread_depth_mm")},
    "load_N": "vertical load of the instrumented wheel, static + load transfer [N]",
    "pressure_kPa": "inflation pressure of the drive [kPa]",
    "pressure_state": "cold or warm tyre for the drive",
    "speed_kmh": "vehicle speed [km/h]",
    "accel_mps2": "vehicle longitudinal acceleration [m/s^2]",
    "Fx_demand_N": "longitudinal road force the wheel must transmit (vehicle dynamics), + forward [N]",
    "slip_ratio": "slip ratio whose simulated F_x meets Fx_demand_N, > 0 driving, < 0 braking [-]",
    "slip_saturated": "demand beyond the tyre's F_x on that road: slip at the curve's extreme, Fx_N short",
    "regime": "from Fx_demand_N / load_N: cruising within +-0.05, accelerating above, braking below",
    "road_section": "index of the drive's road section (piecewise-constant friction) [-]",
    "mu_s": "static friction of the road section [-]",
    "mu_d": "sliding friction, mu_s x the tyre's mu_d / mu_s [-]",
    **{k: LABEL_UNITS[k] for k in ("unitire_n", "unitire_lambda", "unitire_skew", "zeta", *STIFFNESS.values())},
    **PHYSICS_LABEL_UNITS,
    **SENSOR_LABEL_UNITS,
    "sensor_gain": "gain factor 1 + g of the tyre's gauge [-] (per tyre)",
    "sensor_offset_ue": "additive offset of the tyre's gauge [microstrain] (per tyre)",
    "shard": "shard index [-]",
    "row": "row within the shard [-]",
}


@dataclass(frozen=True)
class DriveJob:
    """Everything a drive-shard worker needs (picklable, validated)."""

    out_dir: Path
    tire: TireParameters
    tyre_plan: TyrePlan
    drive_plan: DrivePlan
    vehicle: Vehicle | None   # the fleet of one's car (None for a fleet of classes)
    fleet: Fleet
    sensor: SensorModel
    n_drives: int
    seed: int
    drives_per_shard: int
    n_angles: int
    load_grid: int
    store_clean: bool
    slip_tolerance_N: float
    slip_max_iterations: int
    plan_hash: str
    data_config: dict

    layout = "drives"
    unit = "drive"

    @property
    def n_shards(self) -> int:
        """Number of shards [-]."""
        return -(-self.n_drives // self.drives_per_shard)

    @property
    def n_tyres(self) -> int:
        """Number of tyres [-]."""
        return self.tyre_plan.n_tyres(self.n_drives)

    @property
    def wear_levels_mm(self) -> tuple:
        """The wear levels [mm]."""
        return self.tyre_plan.wear_levels_mm

    def shard_rows(self, index: int) -> tuple[int, int]:
        """(first drive, number of drives) of shard ``index``."""
        start = index * self.drives_per_shard
        return start, min(self.drives_per_shard, self.n_drives - start)

    def tyre_table(self, n_tyres: int | None = None) -> dict:
        """Per-tyre columns of the first ``n_tyres`` tyres (default all; a prefix is the same):
        the tyre (:meth:`TyrePlan.table`) and its car and wheel (:meth:`Fleet.tyre_table`)."""
        n = n_tyres or self.n_tyres
        return {**self.tyre_plan.table(self.tire, self.sensor, self.seed, n), **self.fleet.tyre_table(self.seed, n)}

    def drive_table(self, drive_ids) -> dict:
        """Per drive of ``drive_ids``: its ``tyre`` (row of ``tyres``), the tyre table ``tyres``, its
        ``wear_mm`` [mm] and gauge ``sensor_gain`` [-], and its wear ``labels`` (columns).

        The one hook of the life layout (:class:`learn.dataset.life_job.LifeJob`: a continuous
        wear per drive instead of the tyre's discrete level)."""
        tyre = np.asarray(drive_ids) // self.tyre_plan.drives_per_tyre
        tyres = self.tyre_table(int(tyre.max()) + 1)
        return {"tyre": tyre, "tyres": tyres, "wear_mm": tyres["wear_mm"][tyre],
                "sensor_gain": tyres["sensor_gain"][tyre],
                "labels": {k: tyres[k][tyre] for k in ("wear_level", "wear_mm", "tread_depth_mm")}}

    def manifest_fields(self, labels) -> dict:
        """Layout-specific manifest entries: counts of tyres, drives and traces."""
        wear = self.tyre_table()["wear_mm"]
        per_tyre = pd.Series(wear).value_counts().sort_index()
        per_drive = pd.Series(wear[np.arange(self.n_drives) // self.tyre_plan.drives_per_tyre]).value_counts()
        return {
            "layout": "drives", "n_traces": int(len(labels)), "n_drives": self.n_drives,
            "n_tyres": self.n_tyres, "drives_per_shard": self.drives_per_shard,
            "drives_per_tyre": self.tyre_plan.drives_per_tyre,
            "wear_levels_mm": list(self.wear_levels_mm),
            "counts_per_wear_level": {f"{w:g}": int(c) for w, c in labels.groupby("wear_mm").size().items()},
            "drives_per_wear_level": {f"{w:g}": int(c) for w, c in per_drive.sort_index().items()},
            "tyres_per_wear_level": {f"{w:g}": int(c) for w, c in per_tyre.items()},
            **self._vehicle_fields(labels),
            "cycles": {n: w for n, w in self.drive_plan.cycles},
            "styles": {s.name: s.weight for s in self.drive_plan.styles},
            "slip": {"tolerance_N": self.slip_tolerance_N,
                     "saturated_traces": int(labels["slip_saturated"].sum())},
            "label_units": dict(DRIVE_LABEL_UNITS),
        }

    def _vehicle_fields(self, labels) -> dict:
        if self.vehicle is not None:
            v = self.vehicle
            return {"vehicle": dataclasses.asdict(v),
                    "static_wheel_loads_N": dict(zip(WHEELS, v.wheel_loads_N(0.0)[:, 0].round(3).tolist(),
                                                     strict=True))}
        per_drive = labels.groupby("drive_id")
        count = lambda c: {str(k): int(n) for k, n in per_drive[c].first().value_counts().sort_index().items()}
        return {"fleet": {"classes": {c.name: c.weight for c in self.fleet.classes},
                          "drives_per_class": count("vehicle_class"), "drives_per_wheel": count("wheel_position"),
                          "load_index_kg": self.fleet.load_index_kg},
                "wheel_load_range_N": [float(labels["load_N"].min()), float(labels["load_N"].max())]
                if len(labels) else None}

    def _cars_line(self) -> str:
        """The data card's words for the cars of the drives."""
        if self.vehicle is not None:
            return (f"instrumented wheel {self.vehicle.instrumented_wheel} of a {self.vehicle.mass_kg:g} kg "
                    f"{self.vehicle.driven_axle}-driven car")
        return (f"a fleet of {len(self.fleet.classes)} vehicle classes "
                f"({', '.join(c.name for c in self.fleet.classes)}), every wheel position, payload per drive")

    def describe(self, labels) -> list[str]:
        """Data-card bullet lines for this layout."""
        p = self.drive_plan
        cars = self._cars_line()
        return [
            f"- layout: drives; {self.n_drives} drives of {p.duration_s:g} s on {self.n_tyres} "
            f"tyres ({self.tyre_plan.drives_per_tyre} drives per tyre, one wear level each), "
            f"{len(labels)} revolutions at {p.revolution_rate_Hz:g} Hz, {self.n_shards} shard(s)",
            f"- cycles: {', '.join(f'{n} ({w:.0%})' for n, w in p.cycles)}; styles: "
            f"{', '.join(f'{s.name} ({s.weight:.0%})' for s in p.styles)}; {cars}",
            f"- slip inverted to {self.slip_tolerance_N:g} N; saturated traces: {int(labels['slip_saturated'].sum())}",
            f"- angles per trace: {self.n_angles} (phi from -pi; phi = 0: {self.sensor.reference}), float32 strain [-]",
            f"- seed: {self.seed}; plan hash: `{self.plan_hash[:16]}`; clean traces stored: {self.store_clean}",
        ]


def build_drive_job(cfg) -> tuple[DriveJob, dict]:
    """Validate a drive-generation config; return the :class:`DriveJob` and the run options.

    Raises
    ------
    ConfigError
        Naming the first bad key, before any work (including a wheel load the contact model
        cannot carry at the lowest pressure, and a sensor rate below Nyquist at the top speed).
    """
    gc = load_drives(cfg)
    data_config = {"algorithm_version": DRIVES_ALGORITHM_VERSION, **gc.data_config()}
    plan_hash = hashlib.sha256(json.dumps(data_config, sort_keys=True).encode()).hexdigest()
    st = gc.storage
    job = DriveJob(Path(gc.out_dir), gc.tire_parameters, gc.tyre_plan, gc.drive_plan, gc.vehicle_model,
                   gc.fleet_model, gc.sensor_model, gc.n_drives, gc.seed, st.drives_per_shard, st.n_angles,
                   st.load_grid,
                   st.store_clean, gc.slip.tolerance_N, gc.slip.max_iterations, plan_hash, data_config)
    _check_contact(job)
    tire, plan = job.tire, job.drive_plan
    r0 = tire.R + 0.5 * tire.h + tire.l
    job.sensor.check_rate(plan.max_speed_kmh / 3.6 / (2 * math.pi * (r0 - job.wear_levels_mm[-1] * 1e-3)),
                          plan.min_speed_kmh / 3.6 / (2 * math.pi * r0), tire.n_modes, speed_key="drive.min_speed_kmh")
    check_revolutions(job, "n_drives")
    options = {"workers": gc.workers or _cpu_count(), "shard": gc.shard, "progress": gc.progress,
               "mlflow": dataclasses.asdict(gc.mlflow)}
    return job, options


def _check_contact(job: DriveJob) -> None:
    """The heaviest wheel load (braking or accelerating at 1 g, full payload) at the lowest cold pressure."""
    load = job.fleet.heaviest_wheel_load_N(GRAVITY_M_S2)
    p = job.drive_plan.cold_kPa[0]
    var = job.tyre_plan.stiffness_variation_pct
    soft = {f: getattr(job.tire, f) * (1 - var[f] / 100) for f in ("k_w", "E")}

    def solve(wear_m):
        simulate_batch(job.tire, load, p * 1e3, job.drive_plan.max_speed_kmh / 3.6, 0.0, wear_m,
                       n_angles=2 * job.tire.n_modes + 2, **soft)

    failure = corner_failure(solve, job.wear_levels_mm, "sampling.wear_levels_mm", job.tire)
    if failure:
        key = "vehicle.mass_kg" if job.vehicle is not None else "fleet.classes"
        raise ConfigError(f"{key}: wheel loads up to {load:.0f} N are too high for pressure.cold_kPa.min = "
                          f"{p:g} kPa: {failure}")


def check_revolutions(job: DriveJob, count_key: str) -> None:
    """Refuse a plan in which no drive records a revolution (its dataset would be empty).

    Only the speed profiles are drawn (no physics), in growing chunks of drives: a plan whose first
    drive records one costs one drive; an empty plan costs its whole profile, less than its shards."""
    start, size = 0, 1
    while start < job.n_drives:
        ids = np.arange(start, min(start + size, job.n_drives))
        if len(job.drive_plan.draw(job.seed, ids)[1]["drive"]):
            return
        start, size = start + len(ids), min(4 * size, 256)
    p = job.drive_plan
    raise ConfigError(f"drive.min_speed_kmh = {p.min_speed_kmh:g} km/h is never reached by any of the {job.n_drives} "
                      f"drive(s) of drive.duration_s = {p.duration_s:g} s (seed {job.seed}): no revolution to record; "
                      f"lower drive.min_speed_kmh, or raise drive.duration_s or {count_key}")
