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

The same steps make the drive layout (``conf/generate_drives.yaml``, ``layout: drives``):
:func:`learn.dataset.drive_job.build_drive_job` checks it, and a shard of whole drives is made by
:func:`learn.dataset.drive_shard.generate_drive_shard`.
"""

from __future__ import annotations

import multiprocessing
import time
from concurrent.futures import FIRST_EXCEPTION, ProcessPoolExecutor, wait
from pathlib import Path

import numpy as np
import pandas as pd

from physics import simulate_batch

from ..config import ConfigError, compose, to_container
from ..io import flatten, read_json, write_json
from .drive_job import DriveJob, build_drive_job
from .drive_shard import generate_drive_shard
from .job import BLOCK, PHYSICS_LABELS, Job, build_job
from .manifest import finalize
from .reader import StrainDataset, open_dataset
from .sampling import REGIMES, physics_inputs
from .storage import FORMAT_VERSION, MANIFEST, PLAN, ShardWriter, shard_record, verify_dataset

__all__ = ["compose_config", "compose_drives_config", "generate_shard", "run", "make_tiny_dataset",
           "make_tiny_drive_dataset"]


def compose_config(overrides=()):
    """The composed ``conf/generate.yaml`` with Hydra overrides (see :func:`learn.config.compose`)."""
    return compose("generate", overrides)


def compose_drives_config(overrides=()):
    """The composed ``conf/generate_drives.yaml`` with Hydra overrides."""
    return compose("generate_drives", overrides)


def generate_shard(job: Job | DriveJob, index: int) -> dict:
    """Compute and write shard ``index``; return its record (single-threaded, deterministic).

    Traces are computed in fixed blocks of :data:`BLOCK` and written straight into the shard's
    memory-mapped temporary file; sensor draws come from ``SeedSequence(seed, (1, index))``.
    A :class:`DriveJob`'s shard (whole drives) is made by :func:`generate_drive_shard`.
    """
    from threadpoolctl import threadpool_limits

    if isinstance(job, DriveJob):
        return generate_drive_shard(job, index)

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


def _make_shards(job: Job | DriveJob, pending: list[int], workers: int, progress: bool) -> int:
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
        ctx = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(min(workers, len(pending)), mp_context=ctx) as pool:
            futures = {pool.submit(generate_shard, job, i): i for i in pending}
            remaining = set(futures)
            while remaining:
                done, remaining = wait(remaining, return_when=FIRST_EXCEPTION)
                for f in done:
                    if f.exception() is not None:
                        pool.shutdown(cancel_futures=True)
                        raise f.exception()
                    made += f.result()["n_traces"]
                    bar.update(job.shard_rows(futures[f])[1])
    return made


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
        problems = verify_dataset(Path(plain["verify"]), progress=bool(plain.get("progress", True)))
        for p in problems:
            print(f"verify: {p}")
        if problems:
            print(f"verify: {plain['verify']} is CORRUPTED ({len(problems)} problem(s)); delete the "
                  "named shard's .json record and re-run the same generate command to remake it")
            raise SystemExit(1)
        print(f"verify: {plain['verify']} OK")
        return {"status": "verified", "out_dir": plain["verify"]}
    drives = isinstance(plain, dict) and plain.get("layout") == "drives"
    job, options = build_drive_job(plain) if drives else build_job(plain)
    job.out_dir.mkdir(parents=True, exist_ok=True)
    _check_plan(job)
    summary = {"out_dir": str(job.out_dir), "n_traces": getattr(job, "n_traces", None), "generated": 0,
               "seconds": 0.0, "traces_per_s": None}
    if drives:
        summary.update(n_drives=job.n_drives, drives_generated=0, drives_per_s=None)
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
        n = read_json(manifest_path).get("n_traces")
        print(f"{job.out_dir} is already complete ({n} traces); nothing to do")
        return {**summary, "n_traces": n, "status": "complete"}
    manifest_path.unlink(missing_ok=True)
    t0 = time.perf_counter()
    generated = _make_shards(job, pending, options["workers"], options["progress"]) if pending else 0
    seconds = time.perf_counter() - t0
    summary.update(generated=generated, seconds=seconds,
                   traces_per_s=generated / seconds if generated else None)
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
