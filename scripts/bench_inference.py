"""ONNX Runtime latency of an exported CNN on this CPU, at batch 1 and batch 256, and file sizes.

    python scripts/bench_inference.py                                   # runs/latest/export/cnn.onnx
    python scripts/bench_inference.py --model runs/latest/export/cnn.int8.onnx --threads 1
    python scripts/bench_inference.py --build-default                   # untrained default CNN

Prints p50 / p95 latency per call and per trace [ms] and the model file size [kB]; ``--json``
writes the same numbers. ``--build-default`` exports an untrained StrainCNN of conf/model/cnn.yaml
(same graph and size as a trained one) into a temp dir, for use before any training run.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def _build_default(out_dir: Path) -> Path:
    from omegaconf import OmegaConf

    from learn.config import CONF_DIR
    from learn.deploy.export import export_cnn_onnx, quantize_onnx
    from learn.models.cnn import StrainCNN

    cfg = OmegaConf.to_container(OmegaConf.load(CONF_DIR / "model" / "cnn.yaml").net)
    cfg.pop("_target_", None)
    net = StrainCNN(n_angles=1024, **cfg).eval()
    path = export_cnn_onnx(net, out_dir / "cnn.onnx")
    quantize_onnx(path, out_dir / "cnn.int8.onnx")
    return path


def bench(path: Path, batches=(1, 256), threads: int = 1, repeats: int = 200, seed: int = 0) -> dict:
    import onnxruntime as ort

    so = ort.SessionOptions()
    so.intra_op_num_threads = threads
    so.inter_op_num_threads = 1
    sess = ort.InferenceSession(str(path), so, providers=["CPUExecutionProvider"])
    k = next(i.shape[1] for i in sess.get_inputs() if i.name == "strain")
    rng = np.random.default_rng(seed)
    out = {"model": str(path), "size_kB": path.stat().st_size / 1024, "n_angles": int(k),
           "threads": threads, "onnxruntime": ort.__version__, "batches": {}}
    for b in batches:
        feeds = {"strain": (rng.standard_normal((b, k)) * 1e-3).astype(np.float32),
                 "pressure_kPa": np.full(b, 230.0, np.float32),
                 "speed_kmh": np.full(b, 60.0, np.float32)}
        n = max(10, repeats // max(1, b // 16))
        for _ in range(5):
            sess.run(None, feeds)
        t = np.empty(n)
        for i in range(n):
            t0 = time.perf_counter()
            sess.run(None, feeds)
            t[i] = time.perf_counter() - t0
        p50, p95 = np.percentile(t, [50, 95]) * 1e3
        out["batches"][str(b)] = {"calls": n, "p50_ms": p50, "p95_ms": p95,
                                  "p50_ms_per_trace": p50 / b, "traces_per_s": b / (p50 / 1e3)}
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--model", type=Path, default=Path("runs/latest/export/cnn.onnx"))
    ap.add_argument("--build-default", action="store_true")
    ap.add_argument("--threads", type=int, default=1, help="ONNX Runtime intra-op threads (>= 1)")
    ap.add_argument("--repeats", type=int, default=200, help="timed calls at batch 1 (>= 10)")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args(argv)
    if args.threads < 1:
        ap.error(f"--threads must be >= 1, got {args.threads}")
    if args.repeats < 10:
        ap.error(f"--repeats must be >= 10, got {args.repeats}")
    models = []
    if args.build_default:
        tmp = Path(tempfile.mkdtemp(prefix="bench-cnn-"))
        models = [_build_default(tmp), tmp / "cnn.int8.onnx"]
    else:
        if not args.model.is_file() or args.model.suffix != ".onnx":
            ap.error(f"--model {args.model} is not an .onnx file (run scripts/export.py, or "
                     "pass --build-default)")
        models = [args.model]
        q = args.model.with_name(args.model.name.replace(".onnx", ".int8.onnx"))
        if q.is_file() and q != args.model:
            models.append(q)
    results = [bench(m, threads=args.threads, repeats=args.repeats) for m in models]
    print(f"CPU: {os.cpu_count()} cores visible; ONNX Runtime {results[0]['onnxruntime']}, "
          f"{args.threads} intra-op thread(s)")
    print(f"{'model':<18} {'size kB':>8} {'batch':>6} {'p50 ms':>9} {'p95 ms':>9} "
          f"{'ms/trace':>9} {'traces/s':>10}")
    for r in results:
        for b, m in r["batches"].items():
            print(f"{Path(r['model']).name:<18} {r['size_kB']:8.1f} {b:>6} {m['p50_ms']:9.3f} "
                  f"{m['p95_ms']:9.3f} {m['p50_ms_per_trace']:9.4f} {m['traces_per_s']:10.0f}")
    if args.json:
        from learn.io import write_json

        write_json(args.json, results)
    return 0


if __name__ == "__main__":
    sys.exit(main())
