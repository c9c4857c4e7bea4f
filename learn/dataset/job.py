"""A generation run's validated settings: the config checked key by key, as one picklable Job.

:func:`build_job` is the only place a generation config is read. It fails with a
:class:`learn.config.ConfigError` naming the first bad key before any work; the
:class:`Job` it returns is everything a shard worker needs. The data-defining part of the
config (tyre, sampling, sensor, storage, n_traces, seed and :data:`ALGORITHM_VERSION`) is
hashed into ``plan_hash``: a dataset is only resumed or reported complete by a run with the
same hash.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from physics import TireParameters

from ..config import check_keys
from .sampling import SamplingPlan
from .schema import TIRE_KEYS, TireConfig, load
from .sensor import SensorModel

__all__ = ["TIRE_KEYS", "ALGORITHM_VERSION", "BLOCK", "PHYSICS_LABELS", "PHYSICS_LABEL_UNITS", "Job",
           "tire_from_config", "build_job"]

#: Bumped whenever the same config would give other bytes; part of the plan hash, so that a
#: dataset is never resumed or reported complete by code that computes it differently.
ALGORITHM_VERSION = 5  # 4: the conforming contact; 5: sensor.trigger (traces referenced at their passage)
BLOCK = 1024  # traces per computation block inside a shard (fixed: part of the data's definition)

#: Physics outputs stored as label columns (name -> (result attribute, scale)).
PHYSICS_LABELS = {
    "contact_half_length_mm": ("contact_half_length_m", 1e3),
    "deflection_mm": ("deflection_m", 1e3),
    "Fx_N": ("Fx_N", 1.0),
    "sliding_fraction": ("sliding_fraction", 1.0),
    "omega_rad_s": ("omega_rad_s", 1.0),
    "rolling_radius_mm": ("rolling_radius_m", 1e3),
    "static_friction_used": ("static_friction_used", 1.0),
}
#: Units of the :data:`PHYSICS_LABELS` columns.
PHYSICS_LABEL_UNITS = {
    "contact_half_length_mm": "contact half-length a (half the distance between the contact edges) [mm]",
    "deflection_mm": "vertical deflection at the contact centre [mm]",
    "Fx_N": "longitudinal road force on the tyre, + forward [N]",
    "sliding_fraction": "share of the contact length that slides [-]",
    "omega_rad_s": "wheel angular speed [rad/s]",
    "rolling_radius_mm": "effective rolling radius R_e of free rolling (zero wheel torque) [mm]",
    "static_friction_used": "static friction of the solve; below mu_s where no steady stick/slip exists [-]",
}


@dataclass(frozen=True)
class Job:
    """Everything a shard worker needs (picklable, validated)."""

    out_dir: Path
    tire: TireParameters
    plan: SamplingPlan
    sensor: SensorModel
    n_traces: int
    seed: int
    shard_size: int
    n_angles: int
    load_grid: int
    store_clean: bool
    plan_hash: str
    data_config: dict

    layout = "traces"
    unit = "trace"

    @property
    def n_shards(self) -> int:
        """Number of shards [-]."""
        return -(-self.n_traces // self.shard_size)

    @property
    def wear_levels_mm(self) -> tuple:
        """The wear levels [mm]."""
        return self.plan.wear_levels_mm

    def manifest_fields(self, labels) -> dict:
        """Layout-specific manifest entries: sizes, wear levels, counts, label units."""
        from .sampling import LABEL_UNITS
        from .sensor import SENSOR_LABEL_UNITS

        return {
            "layout": "traces", "n_traces": self.n_traces, "shard_size": self.shard_size,
            "wear_levels_mm": list(self.wear_levels_mm),
            "counts_per_wear_level": {f"{w:g}": int(c) for w, c in labels.groupby("wear_mm").size().items()},
            "label_units": {**LABEL_UNITS, "shard": "shard index [-]", "row": "row within the shard [-]",
                            **PHYSICS_LABEL_UNITS, **SENSOR_LABEL_UNITS},
        }

    def describe(self, labels) -> list[str]:
        """Data-card bullet lines for this layout."""
        return [
            f"- traces: {self.n_traces} in {self.n_shards} shard(s) of up to {self.shard_size}",
            f"- angles per trace: {self.n_angles} (phi from -pi; phi = 0: {self.sensor.reference}), float32 strain [-]",
            f"- seed: {self.seed}; design: {self.plan.design}; plan hash: `{self.plan_hash[:16]}`",
            f"- clean traces stored: {self.store_clean}",
        ]

    def shard_rows(self, index: int) -> tuple[int, int]:
        """(first trace, number of traces) of shard ``index``."""
        start = index * self.shard_size
        return start, min(self.shard_size, self.n_traces - start)


def tire_from_config(cfg, where: str = "tire") -> TireParameters:
    """:class:`physics.TireParameters` from a ``tire`` section (keys of :data:`TIRE_KEYS`)."""
    check_keys(cfg, where, set(), set(TIRE_KEYS) | {"name"})
    return TireConfig(**cfg).parameters(where)


def build_job(cfg) -> tuple[Job, dict]:
    """Validate a generation config; return the :class:`Job` and the run options.

    Parameters
    ----------
    cfg : DictConfig or dict
        The composed ``conf/generate.yaml`` (schema: :class:`learn.dataset.schema.GenerateConfig`).

    Returns
    -------
    job : Job
    options : dict
        ``workers`` (resolved to a count), ``shard``, ``progress``, ``mlflow``.

    Raises
    ------
    ConfigError
        Naming the first bad key, before any work.
    """
    gc = load(cfg)
    data_config = {"algorithm_version": ALGORITHM_VERSION, **gc.data_config()}
    plan_hash = hashlib.sha256(json.dumps(data_config, sort_keys=True).encode()).hexdigest()
    st = gc.storage
    job = Job(Path(gc.out_dir), gc.tire_parameters, gc.plan, gc.sensor_model, gc.n_traces, gc.seed,
              st.shard_size, st.n_angles, st.load_grid, st.store_clean, plan_hash, data_config)
    tire, plan = gc.tire_parameters, gc.plan
    r0 = tire.R + 0.5 * tire.h + tire.l
    gc.sensor_model.check_rate(
        plan.ranges["speed_kmh"][1] / 3.6 / (2 * np.pi * (r0 - plan.wear_levels_mm[-1] * 1e-3)),
        plan.ranges["speed_kmh"][0] / 3.6 / (2 * np.pi * r0), tire.n_modes)
    options = {"workers": gc.workers or _cpu_count(), "shard": gc.shard, "progress": gc.progress,
               "mlflow": dataclasses.asdict(gc.mlflow)}
    return job, options


def _cpu_count() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1
