"""The main job (`make run`): dataset -> every model -> held-out evaluation -> runs/latest.

    python scripts/run_all.py                      # default dataset and models
    python scripts/run_all.py --models cnn ridge   # a subset

1. generates the default dataset with ``scripts/generate.py`` unless it is already complete, and
   the drive dataset (``--config-name generate_drives``, ``data/drives-default``);
2. trains each model with ``scripts/train.py model=<name>`` in its own process (so that the
   peak memory of each model is its own), run directories under ``runs/main/<stamp>/``;
3. re-evaluates the saved models with ``scripts/evaluate.py`` and writes the combined report to
   ``runs/latest/report.{json,md}`` plus ``runs/latest/runs.json`` (every run dir and model file),
   with the drive-level section (tyres at held-out wear levels, one estimate per drive);
4. prints the summary table and where the report and the MLflow runs are.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MODELS = ("cnn", "cnn_nll", "ridge", "gpr", "svr", "gbt")
#: Drives of tyres outside the training spread (model mismatch): tyre-to-tyre stiffness spread,
#: footprint shape ranges, gauge gain error and noise doubled; tyres at the held-out levels only.
MISMATCH = ("n_drives=40", "seed=2492", "sampling.wear_levels_mm.values=[1.5,3.0,4.5,6.0]",
            "sampling.stiffness_variation_pct.k_w_N_m2=10", "sampling.stiffness_variation_pct.k_v_N_m2=10",
            "sampling.stiffness_variation_pct.E_Pa=10", "sampling.stiffness_variation_pct.k_x_N_m2=20",
            "sampling.unitire_n.min=1.125", "sampling.unitire_n.max=3.375", "sampling.unitire_lambda.max=0.45",
            "sensor.gain_error_pct_rms=2.0", "sensor.noise_ue_rms=10.0")


def _run(cmd: list[str]) -> None:
    print("+", " ".join(cmd), flush=True)
    done = subprocess.run(cmd, cwd=ROOT)
    if done.returncode != 0:
        sys.exit(f"step failed ({done.returncode}): {' '.join(cmd)}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data-dir", default="data/strain-default", help="dataset directory")
    ap.add_argument("--models", nargs="+", default=list(MODELS), choices=MODELS)
    ap.add_argument("--drives-dir", default="data/drives-default",
                    help="drive dataset for the drive-level evaluation ('none': skip it)")
    ap.add_argument("--out", default="runs", help="root of runs/main and runs/latest")
    ap.add_argument("--tracking-uri", default=None,
                    help="MLflow tracking URI (default: $MLFLOW_TRACKING_URI, else sqlite:///mlflow.db)")
    ap.add_argument("--generate", nargs="*", default=[], help="extra scripts/generate.py overrides")
    ap.add_argument("--train", nargs="*", default=[], help="extra scripts/train.py overrides")
    args = ap.parse_args(argv)

    from learn.tracking import tracking_uri

    uri = tracking_uri(args.tracking_uri)
    py = sys.executable
    data = Path(args.data_dir)
    t0 = time.perf_counter()
    if not (ROOT / data / "manifest.json").exists() and not (data / "manifest.json").exists():
        _run([py, "scripts/generate.py", f"out_dir={data}", "progress=false",
              f"mlflow.tracking_uri={uri}", *args.generate])
    drives = None if args.drives_dir == "none" or "cnn_nll" not in args.models else Path(args.drives_dir)
    mismatch = None if drives is None else drives.with_name(drives.name + "-mismatch")
    if drives is not None and not (drives / "manifest.json").exists():  # 30-minute drives
        _run([py, "scripts/generate.py", "--config-name", "generate_drives", f"out_dir={drives}",
              "drive.duration_s=1800", "progress=false", f"mlflow.tracking_uri={uri}"])
    if mismatch is not None and not (mismatch / "manifest.json").exists():
        _run([py, "scripts/generate.py", "--config-name", "generate_drives", f"out_dir={mismatch}",
              *MISMATCH, "progress=false", f"mlflow.tracking_uri={uri}"])
    stamp = time.strftime("%Y-%m-%d_%H-%M-%S")
    base = Path(args.out) / "main" / stamp
    common = [f"data.path={data}", f"logger.mlflow.tracking_uri={uri}",
              "experiment=default"]
    run_dirs = []
    for name in args.models:
        run_dir = base / f"train_{name}"
        _run([py, "scripts/train.py", f"model={name}", f"hydra.run.dir={run_dir}", *common,
              *args.train])
        run_dirs.append(str(run_dir))
    _run([py, "scripts/evaluate.py", f"run_dirs=[{','.join(run_dirs)}]",
          f"latest_dir={Path(args.out) / 'latest'}", f"hydra.run.dir={base / 'evaluate'}",
          f"data.path={data}", f"logger.mlflow.tracking_uri={uri}",
          *([f"drives.path={drives}", f"drives.robustness_path={mismatch}"] if drives is not None else [])])
    print(f"\nmain job finished in {time.perf_counter() - t0:.0f} s")
    print(f"summary: {Path(args.out) / 'latest' / 'report.json'} (and report.md, runs.json)")
    print(f"run directories: {base}")
    print(f"MLflow: mlflow ui --backend-store-uri {uri}  (experiment 'treadwear')")
    return 0


if __name__ == "__main__":
    sys.exit(main())
