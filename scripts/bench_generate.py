"""End-to-end throughput of dataset generation (physics, sensor noise, writing, finalising).

    python scripts/bench_generate.py                      # 100,000 traces, all cores
    python scripts/bench_generate.py --n-traces 20000 --workers 1 sensor=sampled_10kHz
    python scripts/bench_generate.py --n-drives 100       # drive layout: 100 drives of 10 min

Runs the real pipeline (``learn.dataset.generate.run`` on ``conf/generate.yaml``, or with
``--n-drives`` on ``conf/generate_drives.yaml``; MLflow off) into a temporary directory and prints
traces/s (and drives/s) for the shard phase and end to end (with the combined labels, data card,
figure and manifest). Extra arguments are Hydra overrides.

It then times one in-process ``physics.simulate_batch`` call (one thread) on the first
``--reference-traces`` operating points of the dataset just written (the same model and mix),
prints the end-to-end rate over that rate (the generation / physics ratio: 2 workers on 2 cores
can reach about 2) and over the same call on every core (``threads``), and where the workers'
time went: the operating-point draw, the physics, the sensor model, and the rest of the shard
phase (labels, writing, checksums, start-up, idle); and the parent's finalising (combined labels,
data card, figure, manifest).
"""

from __future__ import annotations

import argparse
import os
import shutil
import tempfile
import time
from pathlib import Path

from threadpoolctl import threadpool_limits

from learn.config import to_container
from learn.dataset.drive_job import build_drive_job
from learn.dataset.generate import compose_config, compose_drives_config, run
from learn.dataset.job import build_job
from learn.dataset.reader import open_dataset
from learn.dataset.sampling import physics_inputs
from learn.io import read_json
from physics import simulate_batch


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n-traces", type=int, default=100_000)
    parser.add_argument("--n-drives", type=int, default=None, help="drive layout with this many drives")
    parser.add_argument("--workers", type=int, default=0, help="0 = all cores")
    parser.add_argument("--n-angles", type=int, default=1024)
    parser.add_argument("--out", type=Path, default=None, help="keep the dataset here")
    parser.add_argument("--reference-traces", type=int, default=20_000,
                        help="operating points of the in-process simulate_batch reference")
    parser.add_argument("overrides", nargs="*", help="Hydra overrides of conf/generate.yaml")
    args = parser.parse_args()
    tmp = None
    out = args.out
    if out is None:
        tmp = tempfile.mkdtemp(prefix="bench_generate_")
        out = Path(tmp) / "data"
    common = [f"out_dir={out}", f"workers={args.workers}", f"storage.n_angles={args.n_angles}",
              "mlflow.enabled=false", "progress=false", *args.overrides]
    if args.n_drives is None:
        cfg = compose_config([f"n_traces={args.n_traces}", *common])
    else:
        cfg = compose_drives_config([f"n_drives={args.n_drives}", *common])
    try:
        t0 = time.perf_counter()
        summary = run(cfg)
        total = time.perf_counter() - t0
        size = sum(f.stat().st_size for f in Path(out).iterdir() if f.is_file())
        phases = _worker_phases(Path(out))
        cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
        ref_n, ref_s = _in_process(cfg, Path(out), args.reference_traces, args.n_angles)
        _, all_s = _in_process(cfg, Path(out), args.reference_traces, args.n_angles, threads=cores)
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)
    print(f"machine: {cores} core(s) available; load average {os.getloadavg()[0]:.2f}")
    print(f"traces: {summary['generated']} x {args.n_angles} angles, {size / 1e6:.0f} MB on disk")
    if args.n_drives is not None:
        print(f"drives: {summary['drives_generated']}, {summary['drives_per_s']:.2f} drives/s in the shard phase, "
              f"{summary['drives_generated'] / total:.2f} drives/s end to end")
    print(f"shards:     {summary['seconds']:.2f} s  {summary['traces_per_s']:,.0f} traces/s")
    print(f"end to end: {total:.2f} s  {summary['generated'] / total:,.0f} traces/s "
          "(validation, shards, labels, data card, manifest)")
    ref_rate = ref_n / ref_s
    print(f"in process: {ref_s:.2f} s  {ref_rate:,.0f} traces/s (one simulate_batch call, one thread, "
          f"{ref_n} of these operating points)")
    print(f"generation / physics ratio: {summary['generated'] / total / ref_rate:.2f} (end to end over in process)")
    print(f"in process on {cores} threads: {all_s:.2f} s  {ref_n / all_s:,.0f} traces/s "
          f"(simulate_batch(threads={cores}); end to end over it: {summary['generated'] / total * all_s / ref_n:.2f})")
    workers = cfg.workers or cores
    busy = min(workers, cores) * summary["seconds"]
    rest = busy - sum(phases.values())
    print(f"where the time goes (core-seconds of {min(workers, cores)} worker(s) in the shard phase, "
          f"{busy:.1f} in all):")
    for name, sec in (*phases.items(), ("labels, writing, checksums, start-up, idle", rest)):
        print(f"  {name:<44} {sec:8.1f}  {100 * sec / busy:5.1f} %")
    final = summary.get("total_seconds", summary["seconds"]) - summary["seconds"]
    print(f"  {'finalising in the parent (labels, card, manifest)':<44} {final:8.1f}")
    print(f"  {'before the shards (config, plan, checks)':<44} {total - summary['seconds'] - final:8.1f}")


def _worker_phases(out: Path) -> dict:
    """Seconds summed over the shard records: operating-point draw, physics, sensor model."""
    sums = {"operating-point draw": 0.0, "physics (simulate_batch)": 0.0, "sensor model": 0.0}
    for f in sorted(out.glob("shard-*.json")):
        r = read_json(f)
        for name, key in zip(sums, ("draw_s", "physics_s", "sensor_s")):
            sums[name] += float(r.get(key, 0.0))
    return sums


def _in_process(cfg, out: Path, n: int, n_angles: int, threads: int = 1) -> tuple[int, float]:
    """(traces, seconds) of one simulate_batch call on the dataset's first n points (BLAS on one
    thread; the call's blocks on ``threads``)."""
    labels = open_dataset(out).labels
    n = min(n, len(labels))
    inputs = physics_inputs({c: labels[c].to_numpy()[:n] for c in labels.columns})
    plain = to_container(cfg)
    job, _ = (build_drive_job if plain.get("layout") == "drives" else build_job)(plain)
    with threadpool_limits(1):
        t0 = time.perf_counter()
        simulate_batch(job.tire, **inputs, n_angles=n_angles, load_grid=job.load_grid, threads=threads)
        return n, time.perf_counter() - t0


if __name__ == "__main__":
    main()
