"""Dataset generation: validate the config, make the shards (in parallel), finalise the dataset.

``scripts/generate.py`` is a thin Hydra front end to :func:`run`. A run:

1. checks the whole config (:func:`build_job`) and fails, naming the key, before any work;
2. writes ``plan.json`` (or checks that an existing one has the same data-defining config);
3. makes every shard that is not complete, each with its own seeds derived from
   ``(seed, shard index)``, on a local process pool (``workers``) or, with ``shard=i``, only
   shard ``i`` (one job of a Hydra multirun on a cluster launcher);
4. writes ``labels.parquet``, the figure, ``datacard.md`` and last ``manifest.json``, and logs
   one MLflow run with the dataset as an input.

Data depend only on the data-defining config (tyre, sampling, sensor, storage, n_traces,
seed): each shard is computed by one single-threaded process from its own seeds, so the bytes
are the same for any ``workers`` and any interruption pattern on the same machine and software.
"""

from __future__ import annotations

import dataclasses
import glob
import hashlib
import json
import math
import multiprocessing
import os
import time
from concurrent.futures import FIRST_EXCEPTION, ProcessPoolExecutor, wait
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from physics import TireParameters, simulate_batch

from .confcheck import ConfigError, check_keys, flatten, integer
from .sampling import REGIMES, SamplingPlan, physics_inputs
from .sensor import SensorModel
from .storage import (
    FORMAT_VERSION,
    LABELS,
    MANIFEST,
    PLAN,
    ShardWriter,
    read_json,
    sha256_file,
    shard_paths,
    shard_record,
    verify_dataset,
    write_json,
)

__all__ = ["TIRE_KEYS", "Job", "compose_config", "tire_from_config", "build_job", "generate_shard", "run"]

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
#: Physics outputs stored as label columns (name -> (result attribute, scale)).
#: Bumped whenever the same config would give other bytes; part of the plan hash, so that a
#: dataset is never resumed or reported complete by code that computes it differently.
ALGORITHM_VERSION = 2
BLOCK = 1024  # traces per computation block inside a shard (fixed: part of the data's definition)
PHYSICS_LABELS = {
    "contact_half_length_mm": ("contact_half_length_m", 1e3),
    "deflection_mm": ("deflection_m", 1e3),
    "Fx_N": ("Fx_N", 1.0),
    "sliding_fraction": ("sliding_fraction", 1.0),
    "omega_rad_s": ("omega_rad_s", 1.0),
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


def compose_config(overrides=()):
    """The composed ``conf/generate.yaml`` with Hydra overrides (for tests, benchmarks, tools).

    Uses Hydra's compose API. Inside an already initialised Hydra (a test's ``initialize`` on
    this project's ``conf/``), that search path is used as it is.
    """
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    from .data import CONF_DIR

    if GlobalHydra.instance().is_initialized():
        return compose(config_name="generate", overrides=list(overrides))
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        return compose(config_name="generate", overrides=list(overrides))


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


def _container(cfg):
    try:
        from omegaconf import DictConfig, OmegaConf
    except ImportError:  # pragma: no cover - omegaconf comes with hydra-core
        return cfg
    if isinstance(cfg, DictConfig):
        return OmegaConf.to_container(cfg, resolve=True)
    return cfg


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
    cfg = _container(cfg)
    check_keys(cfg, "config", _TOP_KEYS, _OPTIONAL_TOP)
    tire = tire_from_config(cfg["tire"])
    plan = SamplingPlan.from_config(cfg["sampling"], tire)
    sensor = SensorModel.from_config(cfg["sensor"])
    storage = cfg["storage"]
    check_keys(storage, "storage", {"shard_size", "n_angles", "load_grid", "store_clean"})
    shard_size = integer(storage["shard_size"], "storage.shard_size", 1, 1 << 20)
    n_angles = integer(storage["n_angles"], "storage.n_angles", 2 * tire.n_modes + 2, 1 << 16)
    load_grid = integer(storage["load_grid"], "storage.load_grid", 256, 1 << 16)
    if not isinstance(storage["store_clean"], bool):
        raise ConfigError(f"storage.store_clean must be true or false, got {storage['store_clean']!r}")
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
    if not isinstance(mlflow_cfg["enabled"], bool):
        raise ConfigError(f"mlflow.enabled must be true or false, got {mlflow_cfg['enabled']!r}")
    progress = cfg.get("progress", True)
    if not isinstance(progress, bool):
        raise ConfigError(f"progress must be true or false, got {progress!r}")
    options = {"workers": workers or _cpu_count(), "shard": shard, "progress": progress,
               "mlflow": mlflow_cfg}
    return job, options


def _cpu_count() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def generate_shard(job: Job, index: int) -> dict:
    """Compute and write shard ``index``; return its record (single-threaded, deterministic).

    Traces are computed in fixed blocks of :data:`BLOCK` and written straight into the shard's
    memory-mapped temporary file; sensor draws come from ``SeedSequence(seed, (1, index))``.
    """
    from threadpoolctl import threadpool_limits

    t0 = time.perf_counter()
    start, n = job.shard_rows(index)
    labels = job.plan.draw(job.tire, job.seed, start, n, index)
    inputs = physics_inputs(labels)
    extra = {k: np.empty(n) for k in PHYSICS_LABELS}
    rng = np.random.default_rng(np.random.SeedSequence(job.seed, spawn_key=(1, index)))
    sensor_labels = []
    with ShardWriter(job.out_dir, index, n, job.n_angles, job.plan_hash, job.store_clean) as w, \
            threadpool_limits(1):
        for b in range(0, n, BLOCK):
            sl = slice(b, min(b + BLOCK, n))
            res = simulate_batch(job.tire, **{k: v[sl] for k, v in inputs.items()},
                                 n_angles=job.n_angles, load_grid=job.load_grid)
            for column, (attr, scale) in PHYSICS_LABELS.items():
                extra[column][sl] = getattr(res, attr) * scale
            w.strain[sl], drawn = job.sensor.apply(res.strain, res.omega_rad_s, rng,
                                                   band_limit=job.tire.n_modes)
            sensor_labels.append(drawn)
            if job.store_clean:
                w.clean[sl] = res.strain
        labels.update(extra)
        labels.update({k: np.concatenate([d[k] for d in sensor_labels]) for k in sensor_labels[0]})
        frame = pd.DataFrame(labels)
        frame["regime"] = pd.Categorical(frame["regime"], categories=REGIMES)
        w.labels = frame
        w.extra = {"compute_s": round(time.perf_counter() - t0, 4)}
    return w.record


def _check_plan(job: Job) -> None:
    """Write plan.json, or refuse an out_dir that holds another plan's data."""
    path = job.out_dir / PLAN
    if path.exists():
        old = read_json(path)
        if old.get("plan_hash") != job.plan_hash:
            diff = _diff(flatten(old.get("config", {})), flatten(job.data_config))
            raise ConfigError(
                f"out_dir {job.out_dir} holds a dataset made with a different configuration "
                f"({'; '.join(diff[:5])}); choose another out_dir or delete it"
            )
        return
    write_json(path, {"format_version": FORMAT_VERSION, "plan_hash": job.plan_hash,
                      "config": job.data_config})




def _diff(old, new):
    keys = sorted(set(old) | set(new))
    return [f"{k}: {old.get(k)!r} -> {new.get(k)!r}" for k in keys if old.get(k) != new.get(k)]


def _make_shards(job: Job, pending: list[int], workers: int, progress: bool) -> None:
    from tqdm.auto import tqdm

    bar = tqdm(total=sum(job.shard_rows(i)[1] for i in pending), unit="trace",
               desc=f"generate {len(pending)} shard(s)", disable=not progress, smoothing=0.1)
    with bar:
        if workers <= 1 or len(pending) == 1:
            for i in pending:
                bar.update(generate_shard(job, i)["n_traces"])
            return
        ctx = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(min(workers, len(pending)), mp_context=ctx) as pool:
            futures = [pool.submit(generate_shard, job, i) for i in pending]
            remaining = set(futures)
            while remaining:
                done, remaining = wait(remaining, return_when=FIRST_EXCEPTION)
                for f in done:
                    if f.exception() is not None:
                        pool.shutdown(cancel_futures=True)
                        raise f.exception()
                    bar.update(f.result()["n_traces"])


def run(cfg) -> dict:
    """Entry point of ``scripts/generate.py`` (also used by the tests and the benchmark).

    Returns
    -------
    dict
        ``out_dir``, ``n_traces``, ``generated`` (traces made by this call), ``seconds`` and
        ``traces_per_s`` of shard generation, ``status`` (``complete``/``shard``/``verified``).
    """
    plain = _container(cfg)
    if isinstance(plain, dict) and plain.get("verify"):
        problems = verify_dataset(Path(plain["verify"]), progress=bool(plain.get("progress", True)))
        for p in problems:
            print(f"verify: {p}")
        if problems:
            print(f"verify: {plain['verify']} is CORRUPTED ({len(problems)} problem(s)); delete the "
                  "named shard's .json record and re-run the same generate command to remake it")
            raise SystemExit(1)
        print(f"verify: {plain['verify']} OK")
        return {"status": "verified", "out_dir": plain["verify"]}
    job, options = build_job(plain)
    job.out_dir.mkdir(parents=True, exist_ok=True)
    _check_plan(job)
    summary = {"out_dir": str(job.out_dir), "n_traces": job.n_traces, "generated": 0,
               "seconds": 0.0, "traces_per_s": None}
    if options["shard"] is not None:
        index = options["shard"]
        t0 = time.perf_counter()
        if shard_record(job.out_dir, index, job.plan_hash) is None:
            record = generate_shard(job, index)
            summary["generated"] = record["n_traces"]
        summary["seconds"] = time.perf_counter() - t0
        print(f"shard {index} of {job.n_shards} complete in {job.out_dir}")
        return {**summary, "status": "shard", "shard": index}
    pending = [i for i in range(job.n_shards) if shard_record(job.out_dir, i, job.plan_hash) is None]
    manifest_path = job.out_dir / MANIFEST
    if not pending and manifest_path.exists() and read_json(manifest_path).get("plan_hash") == job.plan_hash:
        print(f"{job.out_dir} is already complete ({job.n_traces} traces); nothing to do")
        return {**summary, "status": "complete"}
    manifest_path.unlink(missing_ok=True)
    t0 = time.perf_counter()
    if pending:
        _make_shards(job, pending, options["workers"], options["progress"])
    seconds = time.perf_counter() - t0
    generated = sum(job.shard_rows(i)[1] for i in pending)
    summary.update(generated=generated, seconds=seconds,
                   traces_per_s=generated / seconds if generated else None)
    finalize(job, options, summary)
    total = time.perf_counter() - t0
    summary["total_seconds"] = total
    if generated:
        print(f"generated {generated} traces in {seconds:.2f} s ({summary['traces_per_s']:.0f} "
              f"traces/s); {total:.2f} s with labels, data card and manifest")
    print(f"dataset complete: {job.out_dir}")
    return {**summary, "status": "complete"}


def _provenance() -> dict:
    """Package version, git commit and library versions for the manifest."""
    import platform
    import subprocess
    from importlib import metadata

    import scipy

    root = Path(__file__).resolve().parents[1]

    def git(*args):
        try:
            out = subprocess.run(["git", "-C", str(root), *args], capture_output=True, text=True,
                                 timeout=10, check=True)
            return out.stdout.strip()
        except (OSError, subprocess.SubprocessError):
            return None

    try:
        version = metadata.version("treadwear")
    except metadata.PackageNotFoundError:
        version = None
    status = git("status", "--porcelain", "--untracked-files=no")
    return {"package": "treadwear", "version": version, "git_commit": git("rev-parse", "HEAD"),
            "git_dirty": None if status is None else bool(status),
            "python": platform.python_version(), "numpy": np.__version__,
            "scipy": scipy.__version__, "pandas": pd.__version__}


def finalize(job: Job, options: dict, summary: dict) -> dict:
    """Combined labels, figure, data card and manifest (last); one MLflow run if enabled."""
    from . import datacard
    from .sampling import LABEL_UNITS
    from .sensor import SENSOR_LABEL_UNITS

    out = job.out_dir
    records = [shard_record(out, i, job.plan_hash) for i in range(job.n_shards)]
    missing = [i for i, r in enumerate(records) if r is None]
    if missing:
        raise RuntimeError(f"shards {missing} are not complete in {out}")
    frames = []
    for i in range(job.n_shards):
        f = pd.read_parquet(shard_paths(out, i)["labels"])
        f.insert(0, "row", np.arange(len(f), dtype=np.int64))
        f.insert(0, "shard", np.full(len(f), i, dtype=np.int64))
        frames.append(f)
    labels = pd.concat(frames, ignore_index=True)
    labels.to_parquet(out / f".{LABELS}.tmp", index=False, engine="pyarrow", compression="zstd")
    os.replace(out / f".{LABELS}.tmp", out / LABELS)
    for stale in glob.glob(str(out / ".*.tmp")):  # left by killed runs
        Path(stale).unlink(missing_ok=True)
    figure = datacard.example_figure(out, labels, job)
    card = datacard.write_datacard(out, labels, job, figure, summary)
    files = {LABELS: {"bytes": (out / LABELS).stat().st_size, "sha256": sha256_file(out / LABELS)}}
    shards = [{"index": i, "n_traces": r["n_traces"], "files": r["files"]} for i, r in enumerate(records)]
    all_files = {**files, **{k: v for s in shards for k, v in s["files"].items()}}
    digest = hashlib.sha256("".join(f"{k}:{all_files[k]['sha256']};" for k in sorted(all_files)).encode())
    manifest = {
        "format_version": FORMAT_VERSION,
        "name": out.resolve().name,
        "created_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "generator": _provenance(),
        "plan_hash": job.plan_hash,
        "config": job.data_config,
        "tire_parameters": dataclasses.asdict(job.tire),
        "n_traces": job.n_traces, "n_shards": job.n_shards, "shard_size": job.shard_size,
        "n_angles": job.n_angles, "dtype": "float32", "strain_unit": "strain [-]",
        "phi": {"start_rad": -math.pi, "step_rad": 2 * math.pi / job.n_angles,
                "convention": "fixed-frame angle from the contact centre; leading edge at phi < 0"},
        "store_clean": job.store_clean,
        "wear_levels_mm": list(job.plan.wear_levels_mm),
        "counts_per_wear_level": {f"{w:g}": int(c) for w, c in
                                  labels.groupby("wear_mm").size().items()},
        "label_units": {**LABEL_UNITS, **{
            "shard": "shard index [-]", "row": "row within the shard [-]",
            "contact_half_length_mm": "contact half-length a [mm]",
            "deflection_mm": "vertical deflection at the contact centre [mm]",
            "Fx_N": "longitudinal road force on the tyre, + forward [N]",
            "sliding_fraction": "share of the contact length that slides [-]",
            "omega_rad_s": "wheel angular speed [rad/s]"}, **SENSOR_LABEL_UNITS},
        "shards": shards,
        "files": files,
        "dataset_sha256": digest.hexdigest(),
        "throughput": {k: summary[k] for k in ("generated", "seconds", "traces_per_s")},
    }
    if options["mlflow"].get("enabled"):
        from .lineage import log_generation
        log_generation(options["mlflow"], job, manifest, labels, figure, card, summary,
                       lambda m: write_json(out / MANIFEST, m))
    else:
        write_json(out / MANIFEST, manifest)
    return manifest
