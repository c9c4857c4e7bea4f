"""Dataset generation: validate the config, make the shards (in parallel), finalise the dataset.

``scripts/generate.py`` is a thin Hydra front end to :func:`run`. A run:

1. checks the whole config (:func:`build_job`) and the MLflow store, and fails, naming the
   key, before any work;
2. takes the dataset's lock (``.generate.lock``: exclusive for a whole run, shared plus the
   shard's own lock for ``shard=i``); a second writer is refused and changes nothing;
3. creates ``plan.json`` exclusively (or checks that the existing one has the same
   data-defining config; another one is refused);
4. makes every shard that is not complete, each with its own seeds derived from
   ``(seed, shard index)``, on a local process pool (``workers``) or, with ``shard=i``, only
   shard ``i`` (one job of a Hydra multirun on a cluster launcher), checking the free space
   before each shard;
5. writes ``labels.parquet``, the figure, ``datacard.md`` and last ``manifest.json``, and logs
   one MLflow run with the dataset as an input.

Whatever happens, the run's own temporary files (its process's and its workers') are removed,
and nobody else's; a whole run also removes those of dead writers of this dataset, which it can
tell apart because every live writer holds the lock.

Data depend only on the data-defining config (tyre, sampling, sensor, storage, n_traces,
seed): each shard is computed by one single-threaded process from its own seeds, so the bytes
are the same for any ``workers`` and any interruption pattern on the same machine and software.

The same steps make the drive layout (``conf/generate_drives.yaml``, ``layout: drives``):
:func:`learn.dataset.drive_job.build_drive_job` checks it, and a shard of whole drives is made by
:func:`learn.dataset.drive_shard.generate_drive_shard`.
"""

from __future__ import annotations

import json
import os
import threading
import time
from pathlib import Path

import numpy as np
import pandas as pd

from physics import simulate_batch

from ..config import ConfigError, compose, to_container
from ..io import FileLock, flatten, read_json, remove_temp_files, temp_target, write_json
from . import datacard
from .drive_job import DriveJob, build_drive_job
from .drive_shard import generate_drive_shard
from .integrity import IncompleteDatasetError, check_files, read_manifest
from .job import BLOCK, PHYSICS_LABELS, Job, build_job
from .life_job import build_life_job
from .manifest import finalize
from .reader import StrainDataset, open_dataset
from .sampling import REGIMES, physics_inputs
from .storage import (
    FORMAT_VERSION,
    LOCK,
    MANIFEST,
    PLAN,
    DatasetError,
    ShardWriter,
    check_free_space,
    is_dataset_file,
    shard_bytes,
    shard_lock_path,
    shard_record,
    verify_dataset,
)
from .workers import check_parent, run_pool

__all__ = ["compose_config", "compose_drives_config", "compose_life_config", "generate_shard", "run",
           "make_tiny_dataset", "make_tiny_drive_dataset", "make_tiny_life_dataset"]


def compose_config(overrides=()):
    """The composed ``conf/generate.yaml`` with Hydra overrides (see :func:`learn.config.compose`)."""
    return compose("generate", overrides)


def compose_drives_config(overrides=()):
    """The composed ``conf/generate_drives.yaml`` with Hydra overrides."""
    return compose("generate_drives", overrides)


def compose_life_config(overrides=()):
    """The composed ``conf/generate_life.yaml`` with Hydra overrides."""
    return compose("generate_life", overrides)


def generate_shard(job: Job | DriveJob, index: int, points=None) -> dict:
    """Compute and write shard ``index``; return its record (single-threaded, deterministic).

    Traces are computed in fixed blocks of :data:`BLOCK` and written straight into the shard's
    memory-mapped temporary file; sensor draws come from ``SeedSequence(seed, (1, index))``.
    ``points``: the shard's design points (:meth:`SamplingPlan.unit_points`) when the caller drew
    them (the local pool's parent does, so that its workers never import scipy.stats).
    A :class:`DriveJob`'s shard (whole drives) is made by :func:`generate_drive_shard`.
    """
    from threadpoolctl import threadpool_limits

    if isinstance(job, DriveJob):
        return generate_drive_shard(job, index)

    t0 = time.perf_counter()
    start, n = job.shard_rows(index)
    check_free_space(job.out_dir, shard_bytes(n, job.n_angles, job.store_clean), f"shard {index}")
    labels = job.plan.draw(job.tire, job.seed, start, n, index, points)
    inputs = physics_inputs(labels)
    t_draw, physics_s, sensor_s = time.perf_counter() - t0, 0.0, 0.0  # where a shard's time goes
    extra = {k: np.empty(n) for k in PHYSICS_LABELS}
    rng = np.random.default_rng(np.random.SeedSequence(job.seed, spawn_key=(1, index)))
    sensor_labels = []
    with ShardWriter(job.out_dir, index, n, job.n_angles, job.plan_hash, job.store_clean,
                     before_commit=check_parent) as w, \
            threadpool_limits(1):
        for b in range(0, n, BLOCK):
            sl = slice(b, min(b + BLOCK, n))
            t1 = time.perf_counter()
            res = simulate_batch(job.tire, **{k: v[sl] for k, v in inputs.items()},
                                 n_angles=job.n_angles, load_grid=job.load_grid)
            t2 = time.perf_counter()
            for column, (attr, scale) in PHYSICS_LABELS.items():
                extra[column][sl] = getattr(res, attr) * scale
            w.strain[sl], drawn = job.sensor.apply(res.strain, res.omega_rad_s, rng,
                                                   band_limit=job.tire.n_modes)
            physics_s, sensor_s = physics_s + t2 - t1, sensor_s + time.perf_counter() - t2
            sensor_labels.append(drawn)
            if job.store_clean:
                w.clean[sl] = res.strain
        labels.update(extra)
        labels.update({k: np.concatenate([d[k] for d in sensor_labels]) for k in sensor_labels[0]})
        frame = pd.DataFrame(labels)
        frame["regime"] = pd.Categorical(frame["regime"], categories=REGIMES)
        w.labels = frame
        w.extra = {"compute_s": round(time.perf_counter() - t0, 4), "draw_s": round(t_draw, 4),
                   "physics_s": round(physics_s, 4), "sensor_s": round(sensor_s, 4)}
    return w.record


def _check_plan(job: Job) -> None:
    """Create plan.json exclusively, or refuse an out_dir holding another plan's data (without plan.json,
    checked against its manifest first: a refused run writes no plan.json that locks the dataset out)."""
    path = job.out_dir / PLAN
    if not path.exists():
        try:
            manifest = read_manifest(job.out_dir)
        except DatasetError:  # none, or damaged: this run rewrites it
            manifest = {"plan_hash": job.plan_hash}
        _same_plan(job, manifest)
    try:
        write_json(path, {"format_version": FORMAT_VERSION, "plan_hash": job.plan_hash,
                          "config": job.data_config}, exclusive=True)
        return
    except FileExistsError:
        pass
    try:
        old = read_json(path)
    except (json.JSONDecodeError, UnicodeDecodeError):
        raise DatasetError(f"{path} is not valid JSON (corrupted); it defines what {job.out_dir} holds, "
                           "so nothing is touched: choose another out_dir or delete it") from None
    _same_plan(job, old)


def _same_plan(job: Job, old: dict) -> None:
    if old.get("plan_hash") != job.plan_hash:
        diff = _diff(flatten(old.get("config", {})), flatten(job.data_config))
        raise ConfigError(f"out_dir {job.out_dir} holds a dataset made with a different configuration "
                          f"({'; '.join(diff[:5])}); choose another out_dir or delete it")


def _diff(old, new):
    keys = sorted(set(old) | set(new))
    return [f"{k}: {old.get(k)!r} -> {new.get(k)!r}" for k in keys if old.get(k) != new.get(k)]


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # alive, another user's
        return True
    return True


def _remove_dead_writers_temps(out: Path) -> None:
    """Temporary dataset files of writers that died (called only under the exclusive lock)."""
    from .datacard import FIGURE

    for d, names in ((out, is_dataset_file), (out / Path(FIGURE).parent, {Path(FIGURE).name}.__contains__)):
        if not d.is_dir():
            continue
        dead = {t[1] for p in d.iterdir() if (t := temp_target(p)) is not None
                and t[1] != os.getpid() and not _pid_alive(t[1])}
        if dead:
            remove_temp_files(d, dead, names=names)


def _make_shards(job: Job | DriveJob, pending: list[int], workers: int, progress: bool, pids: set[int]) -> int:
    """Make the pending shards; return the number of traces made."""
    from tqdm.auto import tqdm

    unit = getattr(job, "unit", "trace")
    bar = tqdm(total=sum(job.shard_rows(i)[1] for i in pending), unit=unit,
               desc=f"generate {len(pending)} shard(s)", disable=not progress, smoothing=0.1)
    made = 0
    with bar:
        if workers <= 1 or len(pending) == 1:
            for i in pending:
                made += generate_shard(job, i)["n_traces"]
                bar.update(job.shard_rows(i)[1])
            return made

        finished = []

        def done(record):
            nonlocal made
            made += record["n_traces"]
            bar.update(job.shard_rows(record["shard"])[1])
            finished.append(record["shard"])
            if len(finished) == len(pending) - min(workers, len(pending)) + 1:  # a worker idles from now on
                threading.Thread(target=datacard.preload, daemon=True).start()

        def points(i):  # the design points of shard i, drawn here (this process has scipy.stats)
            return () if isinstance(job, DriveJob) else (job.plan.unit_points(job.seed, *job.shard_rows(i), i),)

        run_pool(generate_shard, job, pending, workers, done, pids, points)
    return made


def _verify(target: str, progress: bool) -> dict:
    path = Path(target)
    try:
        read_manifest(path)
    except IncompleteDatasetError:  # not a (complete) dataset: a usage error (exit 2), not corruption
        raise
    except DatasetError as err:  # an unreadable manifest is corruption
        problems = [str(err)]
    else:
        problems = verify_dataset(path, progress=progress)
    for p in problems:
        print(f"verify: {p}")
    if problems:
        print(f"verify: {target} is CORRUPTED ({len(problems)} problem(s)); delete the named shard's "
              "shard-NNNNN.json record (for labels.parquet: manifest.json) and re-run the same "
              "generate command to remake it")
        raise SystemExit(1)
    print(f"verify: {target} OK")
    return {"status": "verified", "out_dir": target}


def _manifest_of(out: Path, plan_hash: str) -> dict | None:
    """The manifest if readable (None: absent or damaged, rewritten by this run); another plan's: refused."""
    try:
        manifest = read_manifest(out)
    except DatasetError:
        return None
    if manifest.get("plan_hash") != plan_hash:
        raise DatasetError(f"{out / MANIFEST} belongs to another configuration than {out / PLAN}; the "
                           "directory is inconsistent and is left as it is: choose another out_dir")
    return manifest


def run(cfg) -> dict:
    """Entry point of ``scripts/generate.py`` (also used by the tests and the benchmark).

    Returns
    -------
    dict
        ``out_dir``, ``n_traces``, ``generated`` (traces made by this call), ``seconds`` and
        ``traces_per_s`` of shard generation, ``status`` (``complete``/``shard``/``verified``).
    """
    plain = to_container(cfg)
    if isinstance(plain, dict) and plain.get("verify"):
        return _verify(str(plain["verify"]), bool(plain.get("progress", True)))
    layout = plain.get("layout") if isinstance(plain, dict) else None
    job, options = {"drives": build_drive_job, "life": build_life_job}.get(layout, build_job)(plain)
    if options["mlflow"].get("enabled"):
        from ..tracking import check_store

        check_store(options["mlflow"].get("tracking_uri"), "mlflow.tracking_uri")
    job.out_dir.mkdir(parents=True, exist_ok=True)
    shard = options["shard"]
    pids = {os.getpid()}
    with FileLock(job.out_dir / LOCK, shared=shard is not None, what=f"out_dir {job.out_dir}"):
        try:
            _check_plan(job)
            if shard is not None:
                with FileLock(shard_lock_path(job.out_dir, shard), blocking=True):
                    return _run_shard(job, shard)
            _remove_dead_writers_temps(job.out_dir)
            return _run_all(job, options, pids)
        finally:  # this run's own temporary files (a killed worker's too), nobody else's
            remove_temp_files(job.out_dir, pids)
            remove_temp_files(job.out_dir / "figures", pids)


def _summary(job: Job | DriveJob) -> dict:
    summary = {"out_dir": str(job.out_dir), "n_traces": getattr(job, "n_traces", None), "generated": 0,
               "seconds": 0.0, "traces_per_s": None}
    if isinstance(job, DriveJob):
        summary.update(n_drives=job.n_drives, drives_generated=0, drives_per_s=None)
    return summary


def _run_shard(job: Job | DriveJob, index: int) -> dict:
    summary = _summary(job)
    t0 = time.perf_counter()
    if shard_record(job.out_dir, index, job.plan_hash) is None:
        summary["generated"] = generate_shard(job, index)["n_traces"]
    summary["seconds"] = time.perf_counter() - t0
    print(f"shard {index} of {job.n_shards} complete in {job.out_dir}")
    return {**summary, "status": "shard", "shard": index}


def _run_all(job: Job | DriveJob, options: dict, pids: set[int]) -> dict:
    summary = _summary(job)
    pending = [i for i in range(job.n_shards) if shard_record(job.out_dir, i, job.plan_hash) is None]
    manifest = _manifest_of(job.out_dir, job.plan_hash)
    if not pending and manifest is not None:
        try:
            check_files(job.out_dir, manifest)
            print(f"{job.out_dir} is already complete ({manifest['n_traces']} traces); nothing to do")
            return {**summary, "n_traces": manifest["n_traces"], "status": "complete"}
        except DatasetError as err:
            print(f"repairing {job.out_dir}: {err}")
    (job.out_dir / MANIFEST).unlink(missing_ok=True)  # this plan's, incomplete or damaged
    t0 = time.perf_counter()
    generated = _make_shards(job, pending, options["workers"], options["progress"], pids) if pending else 0
    seconds = time.perf_counter() - t0
    summary.update(generated=generated, seconds=seconds,
                   traces_per_s=generated / seconds if generated else None)
    drives = isinstance(job, DriveJob)
    if drives:
        made = sum(job.shard_rows(i)[1] for i in pending)
        summary.update(drives_generated=made, drives_per_s=made / seconds if made else None)
    manifest = finalize(job, options, summary)
    summary["n_traces"] = manifest["n_traces"]
    total = time.perf_counter() - t0
    summary["total_seconds"] = total
    if generated:
        drives_note = f", {summary['drives_per_s']:.2f} drives/s" if drives and summary["drives_per_s"] else ""
        print(f"generated {generated} traces in {seconds:.2f} s ({summary['traces_per_s']:.0f} "
              f"traces/s{drives_note}); {total:.2f} s with labels, data card and manifest")
    print(f"dataset complete: {job.out_dir}")
    return {**summary, "status": "complete"}


def make_tiny_dataset(path, n_traces: int = 96, seed: int = 0, n_angles: int = 256,
                      shard_size: int = 32, overrides: tuple[str, ...] = (),
                      workers: int = 1) -> StrainDataset:
    """Generate a small dataset with the real configs and pipeline (for tests); return it opened.

    Parameters
    ----------
    path : str or Path
        Output directory (created).
    n_traces, seed, n_angles, shard_size : int
        Size, seed, angles per trace and traces per shard.
    overrides : tuple of str
        More Hydra overrides of ``conf/generate.yaml`` (``"sensor=ideal"``, ...).
    workers : int
        Processes; 1 computes in this process.

    MLflow and progress bars are off. Uses Hydra's compose API; call it outside a Hydra app.
    """
    args = [f"out_dir={Path(path)}", f"n_traces={n_traces}", f"seed={seed}",
            f"storage.n_angles={n_angles}", f"storage.shard_size={shard_size}",
            f"workers={workers}", "progress=false", "mlflow.enabled=false", *overrides]
    run(compose_config(args))
    return open_dataset(path)


def make_tiny_drive_dataset(path, n_drives: int = 4, seed: int = 0, duration_s: float = 60.0,
                            n_angles: int = 256, drives_per_shard: int = 2,
                            overrides: tuple[str, ...] = (), workers: int = 1) -> StrainDataset:
    """Generate a small drive dataset with the real configs and pipeline (for tests); return it opened."""
    args = [f"out_dir={Path(path)}", f"n_drives={n_drives}", f"seed={seed}", f"drive.duration_s={duration_s}",
            f"storage.n_angles={n_angles}", f"storage.drives_per_shard={drives_per_shard}",
            f"workers={workers}", "progress=false", "mlflow.enabled=false", *overrides]
    run(compose_drives_config(args))
    return open_dataset(path)


def make_tiny_life_dataset(path, n_tyres: int = 2, seed: int = 0, duration_s: float = 30.0,
                           n_angles: int = 256, drives_per_shard: int = 4,
                           overrides: tuple[str, ...] = (), workers: int = 1) -> StrainDataset:
    """Generate a small life dataset with the real configs and pipeline (for tests); return it opened.

    Short lives by default: 4 mm of wear at 1-2 mm per 1000 km, a drive every 400-800 km."""
    args = [f"out_dir={Path(path)}", f"n_tyres={n_tyres}", f"seed={seed}", f"drive.duration_s={duration_s}",
            f"storage.n_angles={n_angles}", f"storage.drives_per_shard={drives_per_shard}",
            "life.end_wear_mm=4.0", "life.wear_rate_mm_per_1000km.min=1.0", "life.wear_rate_mm_per_1000km.max=2.0",
            "life.drive_interval_km.min=400", "life.drive_interval_km.max=800", "life.installation_drives=2",
            "life.phase_km.min=500", "life.phase_km.max=1500",
            f"workers={workers}", "progress=false", "mlflow.enabled=false", *overrides]
    run(compose_life_config(args))
    return open_dataset(path)
