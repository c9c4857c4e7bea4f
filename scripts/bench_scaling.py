"""Scaling on this machine: generation with 1 and 2 workers, CNN training with 1 process and 2 DDP processes.

    python scripts/bench_scaling.py                       # make bench-scaling
    python scripts/bench_scaling.py --n-traces 32768 --epochs 2 --json runs/bench/scaling.json

Generation: the real pipeline (``learn.dataset.generate.run``, MLflow off) makes the same
dataset with ``workers=1`` and ``workers=2``, ``--repeat`` times each (alternating); traces/s of
the shard phase and end to end, best of the repeats (the machine is shared: the best run is the
least disturbed one).

Training: ``scripts/train.py`` (default CNN, ``logger=none``) on that dataset, ``--epochs``
epochs of ``--train-traces`` training traces, as (a) 1 process with 2 torch threads, (b) 1
process with 2 threads that sleep instead of spinning while they wait (``OMP_WAIT_POLICY=PASSIVE``),
(c) 1 process with 1 thread, (d) ``trainer=ddp_cpu``: 2 processes with 1 thread each and half
the per-process batch (the same 128-trace optimiser step as (a) to (c)). Traces/s is the median
over the epochs after the first (warm-up) of the run's ``throughput`` (``metrics.json``:
training batches only, validation excluded); the held-out RMSE is printed to show the runs
train the same model. Prints a table; ``--json`` also writes the figures.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from learn.dataset.generate import compose_config, run

ROOT = Path(__file__).resolve().parents[1]

#: (label, trainer config, torch threads per process, per-process batch size [traces], extra env)
TRAINING = [("1 process x 2 threads", "cpu", 2, 128, {}),
            ("1 process x 2 threads, passive", "cpu", 2, 128, {"OMP_WAIT_POLICY": "PASSIVE"}),
            ("1 process x 1 thread", "cpu", 1, 128, {}),
            ("2 DDP processes x 1 thread", "ddp_cpu", 1, 64, {})]


def _cores() -> int:
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()


def bench_generation(out: Path, n_traces: int, shard_size: int, workers: int) -> dict:
    """Make the dataset at ``out`` with ``workers`` processes; traces/s of shards and end to end."""
    cfg = compose_config([f"out_dir={out}", f"n_traces={n_traces}", f"workers={workers}",
                          f"storage.shard_size={shard_size}", "mlflow.enabled=false", "progress=false"])
    t0 = time.perf_counter()
    summary = run(cfg)
    total = time.perf_counter() - t0
    return {"workers": workers, "n_traces": summary["generated"], "shard_s": summary["seconds"],
            "shard_traces_per_s": summary["traces_per_s"], "total_s": total,
            "total_traces_per_s": summary["generated"] / total, "load_avg_1min": os.getloadavg()[0]}


def bench_training(data: Path, run_dir: Path, trainer: str, threads: int, batch: int, epochs: int,
                   train_traces: int, extra_env: dict) -> dict:
    """One ``scripts/train.py`` run; its per-epoch throughput and held-out RMSE."""
    cmd = [sys.executable, str(ROOT / "scripts" / "train.py"), "model=cnn", f"trainer={trainer}",
           f"trainer.max_epochs={epochs}", "trainer.enable_progress_bar=false", "logger=none",
           f"data.path={data}", f"data.max_train_traces={train_traces}", f"data.batch_size={batch}",
           f"torch_threads={threads}", f"hydra.run.dir={run_dir}"]
    env = {k: v for k, v in os.environ.items() if k != "OMP_WAIT_POLICY"}  # each run sets its own
    env.update({"OMP_NUM_THREADS": str(threads), **extra_env})
    t0 = time.perf_counter()
    done = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if done.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed:\n{done.stderr[-3000:]}")
    summary = json.loads((run_dir / "metrics.json").read_text())
    rows = summary["throughput"]["epochs"]
    steady = [r["traces_per_s"] for r in rows[1:]] or [r["traces_per_s"] for r in rows]
    return {"trainer": trainer, "processes": summary["throughput"]["world_size"], "threads": threads,
            "batch_per_process": batch, "epochs": rows, "traces_per_s": statistics.median(steady),
            "wall_s": wall, "train_time_s": summary["train_time_s"],
            "interpolation_rmse_mm": summary["metrics"]["interpolation"]["tread_depth_rmse_mm"],
            "load_avg_1min": os.getloadavg()[0]}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n-traces", type=int, default=65536, help="generated traces (1024 angles)")
    parser.add_argument("--shard-size", type=int, default=8192)
    parser.add_argument("--train-traces", type=int, default=16384, help="training traces per epoch")
    parser.add_argument("--epochs", type=int, default=3)
    parser.add_argument("--repeat", type=int, default=2, help="generation runs per worker count")
    parser.add_argument("--json", type=Path, default=None, help="also write the figures here")
    args = parser.parse_args()
    for key in ("n_traces", "shard_size", "train_traces", "epochs", "repeat"):
        if getattr(args, key) < 1:
            raise SystemExit(f"error: --{key.replace('_', '-')} must be >= 1, got {getattr(args, key)}")
    tmp = Path(tempfile.mkdtemp(prefix="bench_scaling_"))
    result = {"cores": _cores(), "generation": [], "training": []}
    try:
        runs = {1: [], 2: []}
        for i in range(args.repeat):
            for workers in (1, 2):
                out = tmp / f"gen_{i}_w{workers}"
                runs[workers].append(bench_generation(out, args.n_traces, args.shard_size, workers))
                if not (i == args.repeat - 1 and workers == 2):
                    shutil.rmtree(out)
        for rows in runs.values():
            best = max(rows, key=lambda r: r["shard_traces_per_s"])
            result["generation"].append({**best, "all_shard_traces_per_s": [r["shard_traces_per_s"] for r in rows]})
        data = tmp / f"gen_{args.repeat - 1}_w2"
        for i, (label, trainer, threads, batch, extra_env) in enumerate(TRAINING):
            row = bench_training(data, tmp / f"train_{i}", trainer, threads, batch, args.epochs,
                                 args.train_traces, extra_env)
            result["training"].append({"label": label, **row})
    finally:
        shutil.rmtree(tmp, ignore_errors=True)

    print(f"machine: {result['cores']} core(s); load average now {os.getloadavg()[0]:.2f}")
    g1 = result["generation"][0]["shard_traces_per_s"]
    print(f"generation, {args.n_traces} traces x 1024 angles in shards of {args.shard_size}:")
    for g in result["generation"]:
        print(f"  workers={g['workers']}: shards {g['shard_traces_per_s']:8,.0f} traces/s "
              f"(x{g['shard_traces_per_s'] / g1:.2f}), end to end {g['total_traces_per_s']:8,.0f} traces/s "
              f"[load {g['load_avg_1min']:.1f}]")
    t1 = result["training"][0]["traces_per_s"]
    print(f"CNN training (default net), {args.train_traces} traces/epoch, {args.epochs} epochs, "
          "step of 128 traces:")
    for t in result["training"]:
        print(f"  {t['label']:31s} {t['traces_per_s']:7,.0f} traces/s (x{t['traces_per_s'] / t1:.2f}); "
              f"held-out interpolation RMSE {t['interpolation_rmse_mm']:.3f} mm; run {t['wall_s']:.0f} s "
              f"[load {t['load_avg_1min']:.1f}]")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(result, indent=2))
        print(f"figures -> {args.json}")


if __name__ == "__main__":
    main()
