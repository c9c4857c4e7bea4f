"""Finishing a dataset: combined labels, example figure, data card, and the manifest (last).

The manifest is written only when every shard is complete; it lists every file with its size
and SHA-256, the config, the tyre, versions and units, so a dataset is complete exactly when
``manifest.json`` exists and :func:`learn.dataset.storage.verify_dataset` finds nothing wrong.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
import time

import numpy as np
import pandas as pd

from ..io import atomic_write, provenance, sha256_file, write_json
from .job import Job
from .storage import FORMAT_VERSION, LABELS, MANIFEST, check_free_space, shard_paths, shard_record

__all__ = ["finalize", "concat_labels"]


def concat_labels(frames: list) -> pd.DataFrame:
    """``pd.concat`` that keeps every categorical column categorical.

    A shard without rows (a drive that never reaches ``drive.min_speed_kmh``) comes back from
    parquet with no categories; concat would then turn the column into object dtype. Frames whose
    categories differ get the union (in order of first appearance); equal ones are left as they are,
    so the bytes of datasets without such shards do not change.
    """
    for col in [c for c in frames[0].columns if isinstance(frames[0][c].dtype, pd.CategoricalDtype)]:
        cats = list(dict.fromkeys(x for f in frames for x in f[col].cat.categories))
        for f in frames:
            if list(f[col].cat.categories) != cats:
                f[col] = f[col].cat.set_categories(cats)
    return pd.concat(frames, ignore_index=True)


def finalize(job: Job, options: dict, summary: dict) -> dict:  # or a DriveJob
    """Combined labels, figure, data card and manifest (last); one MLflow run if enabled."""
    from . import datacard

    out = job.out_dir
    records = [shard_record(out, i, job.plan_hash) for i in range(job.n_shards)]
    missing = [i for i, r in enumerate(records) if r is None]
    if missing:
        raise RuntimeError(f"shards {missing} are not complete in {out}")
    label_bytes = sum(r["files"][shard_paths(out, i)["labels"].name]["bytes"] for i, r in enumerate(records))
    check_free_space(out, 2 * label_bytes + (1 << 20), f"{LABELS}, the data card and the manifest")
    frames = []
    for i in range(job.n_shards):
        f = pd.read_parquet(shard_paths(out, i)["labels"])
        f.insert(0, "row", np.arange(len(f), dtype=np.int64))
        f.insert(0, "shard", np.full(len(f), i, dtype=np.int64))
        frames.append(f)
    labels = concat_labels(frames)
    if "trace_id" not in labels:  # drive layout: ids are known once every shard is counted
        labels.insert(0, "trace_id", np.arange(len(labels), dtype=np.int64))
    with atomic_write(out / LABELS) as tmp:
        labels.to_parquet(tmp, index=False, engine="pyarrow", compression="zstd")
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
        "generator": provenance(),
        "plan_hash": job.plan_hash,
        "config": job.data_config,
        "tire_parameters": dataclasses.asdict(job.tire),
        "n_shards": job.n_shards, "n_angles": job.n_angles, "dtype": "float32", "strain_unit": "strain [-]",
        "phi": {"start_rad": -math.pi, "step_rad": 2 * math.pi / job.n_angles,
                "convention": f"fixed-frame angle from {job.sensor.reference}; leading edge at phi < 0",
                "trigger": job.sensor.trigger},
        "store_clean": job.store_clean,
        **job.manifest_fields(labels),
        "shards": shards,
        "files": files,
        "dataset_sha256": digest.hexdigest(),
        "throughput": {k: summary[k] for k in ("generated", "seconds", "traces_per_s", "drives_generated",
                                               "drives_per_s") if k in summary},
    }
    if options["mlflow"].get("enabled"):
        from ..tracking import log_generation

        log_generation(options["mlflow"], job, manifest, labels, figure, card, summary,
                       lambda m: write_json(out / MANIFEST, m))
    else:
        write_json(out / MANIFEST, manifest)
    return manifest
