"""A generation run's validated settings: the config checked key by key, as one picklable Job.

:func:`build_job` is the only place a generation config is read. It fails with a
:class:`learn.config.ConfigError` naming the first bad key before any work; the
:class:`Job` it returns is everything a shard worker needs. The data-defining part of the
config (tyre, sampling, sensor, storage, n_traces, seed and :data:`ALGORITHM_VERSION`) is
hashed into ``plan_hash``: a dataset is only resumed or reported complete by a run with the
same hash.
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from physics import TireParameters

from ..config import ConfigError, boolean, check_keys, integer, to_container
from .sampling import SamplingPlan
from .sensor import SensorModel

__all__ = ["TIRE_KEYS", "ALGORITHM_VERSION", "BLOCK", "PHYSICS_LABELS", "PHYSICS_LABEL_UNITS", "Job",
           "tire_from_config", "build_job"]

#: Tyre config keys (units in the name) -> :class:`physics.TireParameters` fields (SI).
TIRE_KEYS = {
    "R_m": "R", "h_m": "h", "b_m": "b", "l_m": "l", "y_m": "y", "E_Pa": "E",
    "rho_kg_m3": "rho", "k_w_N_m2": "k_w", "k_v_N_m2": "k_v", "zeta": "zeta",
    "k_x_N_m2": "k_x", "mu_s": "mu_s", "mu_d": "mu_d", "unitire_n": "unitire_n",
    "unitire_lambda": "unitire_lambda", "unitire_skew": "unitire_skew",
    "E_tread_Pa": "E_tread", "q_ra1": "q_ra1", "q_ra2": "q_ra2", "I_r_kg_m2": "I_r",
    "n_modes": "n_modes",
}
_TOP_KEYS = {"out_dir", "n_traces", "seed", "tire", "sampling", "sensor", "storage"}
_OPTIONAL_TOP = {"workers", "shard", "verify", "progress", "mlflow"}
_DATA_KEYS = ("tire", "sampling", "sensor", "storage", "n_traces", "seed")
#: Bumped whenever the same config would give other bytes; part of the plan hash, so that a
#: dataset is never resumed or reported complete by code that computes it differently.
ALGORITHM_VERSION = 2
BLOCK = 1024  # traces per computation block inside a shard (fixed: part of the data's definition)

#: Physics outputs stored as label columns (name -> (result attribute, scale)).
PHYSICS_LABELS = {
    "contact_half_length_mm": ("contact_half_length_m", 1e3),
    "deflection_mm": ("deflection_m", 1e3),
    "Fx_N": ("Fx_N", 1.0),
    "sliding_fraction": ("sliding_fraction", 1.0),
    "omega_rad_s": ("omega_rad_s", 1.0),
}
#: Units of the :data:`PHYSICS_LABELS` columns.
PHYSICS_LABEL_UNITS = {
    "contact_half_length_mm": "contact half-length a [mm]",
    "deflection_mm": "vertical deflection at the contact centre [mm]",
    "Fx_N": "longitudinal road force on the tyre, + forward [N]",
    "sliding_fraction": "share of the contact length that slides [-]",
    "omega_rad_s": "wheel angular speed [rad/s]",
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

    @property
    def n_shards(self) -> int:
        """Number of shards [-]."""
        return -(-self.n_traces // self.shard_size)

    def shard_rows(self, index: int) -> tuple[int, int]:
        """(first trace, number of traces) of shard ``index``."""
        start = index * self.shard_size
        return start, min(self.shard_size, self.n_traces - start)


def tire_from_config(cfg, where: str = "tire") -> TireParameters:
    """:class:`physics.TireParameters` from a ``tire`` section (keys of :data:`TIRE_KEYS`).

    ``name`` is an optional label; every other key must be one of :data:`TIRE_KEYS`.
    """
    check_keys(cfg, where, set(), set(TIRE_KEYS) | {"name"})
    values = {TIRE_KEYS[k]: v for k, v in cfg.items() if k != "name"}
    try:
        return TireParameters(**values)
    except (ValueError, TypeError) as err:
        msg = str(err)
        for key, field in TIRE_KEYS.items():
            msg = msg.replace(f"TireParameters.{field} ", f"{where}.{key} ")
        raise ConfigError(msg) from None


def build_job(cfg) -> tuple[Job, dict]:
    """Validate a generation config; return the :class:`Job` and the run options.

    Parameters
    ----------
    cfg : DictConfig or dict
        The composed ``conf/generate.yaml``.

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
    cfg = to_container(cfg)
    check_keys(cfg, "config", _TOP_KEYS, _OPTIONAL_TOP)
    tire = tire_from_config(cfg["tire"])
    plan = SamplingPlan.from_config(cfg["sampling"], tire)
    sensor = SensorModel.from_config(cfg["sensor"])
    storage = cfg["storage"]
    check_keys(storage, "storage", {"shard_size", "n_angles", "load_grid", "store_clean"})
    shard_size = integer(storage["shard_size"], "storage.shard_size", 1, 1 << 20)
    n_angles = integer(storage["n_angles"], "storage.n_angles", 2 * tire.n_modes + 2, 1 << 16)
    load_grid = integer(storage["load_grid"], "storage.load_grid", 256, 1 << 16)
    boolean(storage["store_clean"], "storage.store_clean")
    n_traces = integer(cfg["n_traces"], "n_traces", 1, 1 << 30)
    seed = integer(cfg["seed"], "seed", 0, 2**63 - 1)
    if not isinstance(cfg["out_dir"], str) or not cfg["out_dir"]:
        raise ConfigError(f"out_dir must be a non-empty path, got {cfg['out_dir']!r}")
    r0 = tire.R + 0.5 * tire.h + tire.l
    sensor.check_rate(
        plan.ranges["speed_kmh"][1] / 3.6 / (2 * np.pi * (r0 - plan.wear_levels_mm[-1] * 1e-3)),
        plan.ranges["speed_kmh"][0] / 3.6 / (2 * np.pi * r0), tire.n_modes)
    workers = cfg.get("workers")
    workers = 0 if workers is None else integer(workers, "workers", 0, 4096)
    data_config = {"algorithm_version": ALGORITHM_VERSION, **{k: cfg[k] for k in _DATA_KEYS}}
    plan_hash = hashlib.sha256(json.dumps(data_config, sort_keys=True).encode()).hexdigest()
    job = Job(Path(cfg["out_dir"]), tire, plan, sensor, n_traces, seed, shard_size, n_angles,
              load_grid, storage["store_clean"], plan_hash, data_config)
    shard = cfg.get("shard")
    if shard is not None:
        shard = integer(shard, "shard", 0, job.n_shards - 1)
    mlflow_cfg = cfg.get("mlflow") or {"enabled": False}
    check_keys(mlflow_cfg, "mlflow", {"enabled"}, {"tracking_uri", "experiment", "artifact_location"})
    boolean(mlflow_cfg["enabled"], "mlflow.enabled")
    progress = boolean(cfg.get("progress", True), "progress")
    options = {"workers": workers or _cpu_count(), "shard": shard, "progress": progress,
               "mlflow": mlflow_cfg}
    return job, options


def _cpu_count() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1
