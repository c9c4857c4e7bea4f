"""A life-dataset run's validated settings (``conf/generate_life.yaml``) as one picklable job.

A :class:`LifeJob` is a :class:`learn.dataset.drive_job.DriveJob` whose drives follow the tyres'
lives (:mod:`learn.dataset.life`): the drives of tyre 0 in odometer order, then tyre 1's, and so
on; drive ``d``'s wear is the continuous wear its tyre has reached at its odometer. Shards,
storage, resume, verify and the drive generator itself are the drive layout's; the only hook is
:meth:`LifeJob.drive_table` (a wear per drive instead of one per tyre).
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

from ..config import ConfigError, integer
from .drive_job import DRIVE_LABEL_UNITS, DriveJob, _check_contact, check_revolutions
from .job import _cpu_count
from .life import LIFE_LABEL_UNITS, Life, LifePlan
from .schema import load_life

__all__ = ["LIFE_ALGORITHM_VERSION", "LIFE_LABEL_COLUMNS", "LifeJob", "build_life_job", "CARD_BIN_MM"]

#: Bumped whenever the same life config would give other bytes (part of the plan hash).
LIFE_ALGORITHM_VERSION = 2  # 2: the conforming contact and the passage trigger of the drives it is made of
#: Every label column of a life dataset with its unit.
LIFE_LABEL_COLUMNS = {**{k: v for k, v in DRIVE_LABEL_UNITS.items() if k not in ("wear_level", "wear_mm",
                                                                                 "tread_depth_mm")},
                      **LIFE_LABEL_UNITS}
#: Wear bins of the data card (counts, example traces) [mm].
CARD_BIN_MM = 0.5


@dataclass(frozen=True)
class LifeJob(DriveJob):
    """A :class:`DriveJob` over the drives of whole tyre lives (``life``: :class:`Life`)."""

    life_plan: LifePlan
    life: Life
    n_life_tyres: int

    layout = "life"

    @property
    def n_tyres(self) -> int:
        return self.n_life_tyres

    @property
    def wear_levels_mm(self) -> tuple:
        """The extreme wears of the lives [mm] (0 at installation, ``life.end_wear_mm``)."""
        return 0.0, self.life_plan.end_wear_mm

    def drive_table(self, drive_ids) -> dict:
        ids = np.asarray(drive_ids)
        tyre = self.life.tyre[ids]
        tyres = self.tyre_table(int(tyre.max()) + 1)
        wear = self.life.wear_mm[ids]
        labels = {"wear_mm": wear, "tread_depth_mm": np.round(self.tire.l * 1e3 - wear, 9),
                  "odometer_km": self.life.odometer_km[ids],
                  "wear_rate_mm_per_1000km": self.life.wear_rate_mm_per_1000km[ids],
                  "life_phase": self.life.phase[ids], "drive_index": self.life.drive_index[ids]}
        return {"tyre": tyre, "tyres": tyres, "wear_mm": wear,
                "sensor_gain": tyres["sensor_gain"][tyre] * self.life.gain_factor[ids], "labels": labels}

    def card_view(self, labels) -> tuple:
        """(labels with ``wear_mm`` binned to :data:`CARD_BIN_MM`, the bins [mm]) for the data card."""
        binned = np.floor(labels["wear_mm"].to_numpy() / CARD_BIN_MM + 1e-9) * CARD_BIN_MM
        view = labels.assign(wear_mm=binned, tread_depth_mm=np.round(self.tire.l * 1e3 - binned, 9))
        return view, sorted({float(x) for x in binned})

    def manifest_fields(self, labels) -> dict:
        """Life-specific manifest entries: counts, the lives (phases, rates) and the label units."""
        binned = self.card_view(labels)[0]["wear_mm"]
        counts = pd.Series(binned).value_counts().sort_index()
        per_tyre = np.bincount(self.life.tyre, minlength=self.n_tyres)
        return {
            "layout": "life", "n_traces": int(len(labels)), "n_drives": self.n_drives, "n_tyres": self.n_tyres,
            "drives_per_shard": self.drives_per_shard,
            "drives_per_tyre": {"min": int(per_tyre.min()), "max": int(per_tyre.max()),
                                "mean": float(per_tyre.mean())},
            "wear_levels_mm": list(self.wear_levels_mm),
            "counts_per_wear_level": {f"{w:g}": int(c) for w, c in counts.items()},
            "life": {"end_wear_mm": self.life_plan.end_wear_mm, "new_tread_depth_mm": self.tire.l * 1e3,
                     "card_bin_mm": CARD_BIN_MM, "tyres": self.life.tyres},
            **self._vehicle_fields(labels),
            "cycles": {n: w for n, w in self.drive_plan.cycles},
            "styles": {s.name: s.weight for s in self.drive_plan.styles},
            "slip": {"tolerance_N": self.slip_tolerance_N,
                     "saturated_traces": int(labels["slip_saturated"].sum())},
            "label_units": dict(LIFE_LABEL_COLUMNS),
        }

    def describe(self, labels) -> list[str]:
        p, lp = self.drive_plan, self.life_plan
        per_tyre = np.bincount(self.life.tyre, minlength=self.n_tyres)
        last = np.cumsum(per_tyre)[per_tyre > 0] - 1  # each tyre's last drive
        end_km = self.life.odometer_km[last]
        return [
            f"- layout: life; {self.n_tyres} tyres from installation to {lp.end_wear_mm:g} mm of wear, "
            f"{self.n_drives} drives of {p.duration_s:g} s ({per_tyre.min()}-{per_tyre.max()} per tyre; last "
            f"drive at {end_km.min():.0f}-{end_km.max():.0f} km), {len(labels)} revolutions at "
            f"{p.revolution_rate_Hz:g} Hz, {self.n_shards} shard(s)",
            f"- wear rate {lp.wear_rate_mm_per_1000km[0]:g}-{lp.wear_rate_mm_per_1000km[1]:g} mm per 1000 km per "
            f"phase of {lp.phase_km[0]:g}-{lp.phase_km[1]:g} km; drives every {lp.drive_interval_km[0]:g}-"
            f"{lp.drive_interval_km[1]:g} km after {lp.installation_drives} installation drives every "
            f"{lp.installation_interval_km[0]:g}-{lp.installation_interval_km[1]:g} km; gauge gain drift "
            f"{lp.gain_drift_pct_rms:g} % RMS per 10,000 km",
            f"- cycles: {', '.join(f'{n} ({w:.0%})' for n, w in p.cycles)}; {self._cars_line()}",
            f"- angles per trace: {self.n_angles}, float32 strain [-]; card counts in {CARD_BIN_MM:g} mm wear bins",
            f"- seed: {self.seed}; plan hash: `{self.plan_hash[:16]}`; clean traces stored: {self.store_clean}",
        ]


def build_life_job(cfg) -> tuple[LifeJob, dict]:
    """Validate a life-generation config; return the :class:`LifeJob` and the run options.

    Raises
    ------
    ConfigError
        Naming the first bad key, before any work.
    """
    gc = load_life(cfg)
    data_config = {"algorithm_version": LIFE_ALGORITHM_VERSION, **gc.data_config()}
    plan_hash = hashlib.sha256(json.dumps(data_config, sort_keys=True).encode()).hexdigest()
    life = gc.life_plan.draw(gc.seed, gc.n_tyres)
    if life.n_drives == 0:
        raise ConfigError("life: no tyre has a drive below life.end_wear_mm; lower life.drive_interval_km")
    st = gc.storage
    job = LifeJob(Path(gc.out_dir), gc.tire_parameters, gc.tyre_plan,
                  gc.drive_plan, gc.vehicle_model, gc.fleet_model, gc.sensor_model, life.n_drives, gc.seed,
                  st.drives_per_shard,
                  st.n_angles, st.load_grid, st.store_clean, gc.slip.tolerance_N, gc.slip.max_iterations, plan_hash,
                  data_config, gc.life_plan, life, gc.n_tyres)
    if gc.shard is not None:
        integer(gc.shard, "shard", 0, job.n_shards - 1)
    _check_contact(job)
    tire, plan = job.tire, job.drive_plan
    r0 = tire.R + 0.5 * tire.h + tire.l
    job.sensor.check_rate(plan.max_speed_kmh / 3.6 / (2 * math.pi * (r0 - job.wear_levels_mm[-1] * 1e-3)),
                          plan.min_speed_kmh / 3.6 / (2 * math.pi * r0), tire.n_modes, speed_key="drive.min_speed_kmh")
    check_revolutions(job, "n_tyres")
    options = {"workers": gc.workers or _cpu_count(), "shard": gc.shard, "progress": gc.progress,
               "mlflow": dataclasses.asdict(gc.mlflow)}
    return job, options
