"""End-to-end throughput of dataset generation (physics, sensor noise, writing, finalising).

    python scripts/bench_generate.py                      # 100,000 traces, all cores
    python scripts/bench_generate.py --n-traces 20000 --workers 1 sensor=sampled_10kHz
    python scripts/bench_generate.py --n-drives 100       # drive layout: 100 drives of 10 min

Runs the real pipeline (``learn.dataset.generate.run`` on ``conf/generate.yaml``, or with
``--n-drives`` on ``conf/generate_drives.yaml``; MLflow off) into a temporary directory and prints
traces/s (and drives/s) for the shard phase and end to end (with the combined labels, data card,
figure and manifest). Extra arguments are Hydra overrides.
"""

from __future__ import annotations

import argparse
import os
import shutil
import tempfile
import time
from pathlib import Path

from learn.dataset.generate import compose_config, compose_drives_config, run


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n-traces", type=int, default=100_000)
    parser.add_argument("--n-drives", type=int, default=None, help="drive layout with this many drives")
    parser.add_argument("--workers", type=int, default=0, help="0 = all cores")
    parser.add_argument("--n-angles", type=int, default=1024)
    parser.add_argument("--out", type=Path, default=None, help="keep the dataset here")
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
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    print(f"machine: {cores} core(s) available; load average {os.getloadavg()[0]:.2f}")
    print(f"traces: {summary['generated']} x {args.n_angles} angles, {size / 1e6:.0f} MB on disk")
    if args.n_drives is not None:
        print(f"drives: {summary['drives_generated']}, {summary['drives_per_s']:.2f} drives/s in the shard phase, "
              f"{summary['drives_generated'] / total:.2f} drives/s end to end")
    print(f"shards:     {summary['seconds']:.2f} s  {summary['traces_per_s']:,.0f} traces/s")
    print(f"end to end: {total:.2f} s  {summary['generated'] / total:,.0f} traces/s "
          "(validation, shards, labels, data card, manifest)")


if __name__ == "__main__":
    main()
