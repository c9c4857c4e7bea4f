"""Shared set-up of the export / predict tests: a tiny dataset, run dirs and one export.

Nothing is trained: the CNN has random weights and the normalisation of the training split
(parity and the I/O contract do not need a good model); the ridge feature model is fitted on
64 traces in milliseconds. The export is built once per test run and shared by the xdist workers (``build_export`` into
:func:`tests.helpers.shared.shared_dir`, read back by ``exported``).
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import torch

from tests.helpers import ROOT

N_ANGLES = 256
NET_CONFIG = {"n_angles": N_ANGLES, "channels": [8, 16, 16], "kernel_size": 5, "hidden": 32,
              "dropout": 0.0, "gaussian_nll": True}
HELDOUT = {"interpolation": [1.5, 3.0, 4.5], "extrapolation": [6.0]}
FAKE_METRICS = {"interpolation": {"n_traces": 16, "tread_depth_rmse_mm": 1.25, "load_rmse_N": 310.0},
                "extrapolation": {"n_traces": 5, "tread_depth_rmse_mm": 2.5, "load_rmse_N": 420.0}}


def build_runs(root: Path) -> dict:
    """Tiny dataset + a CNN run dir + a ridge run dir + a runs.json 'latest' dir under root."""
    from learn.data import make_tiny_dataset
    from learn.experiment.splits import WearLevelSplit
    from learn.models.artifacts import save_cnn, save_feature_model
    from learn.models.cnn import StrainCNN
    from learn.models.estimators import ridge
    from learn.models.features import feature_frame

    ds = make_tiny_dataset(root / "data", n_traces=96, n_angles=N_ANGLES, seed=3)
    idx = WearLevelSplit(heldout=HELDOUT).split(ds.labels["wear_mm"].to_numpy())
    train = idx.train
    lab = ds.labels.iloc[train]
    torch.manual_seed(0)
    net = StrainCNN(**NET_CONFIG)
    net.fit_normalisation(np.asarray(ds.strain[train], np.float32), lab["pressure_kPa"].to_numpy(np.float32),
                          lab["speed_kmh"].to_numpy(np.float32),
                          lab[["tread_depth_mm", "load_N"]].to_numpy(np.float32))
    common = {"train_levels_mm": list(idx.train_levels_mm), "heldout": HELDOUT,
              "dataset": str(ds.path), "metrics": FAKE_METRICS}
    cnn_dir = root / "train_cnn"
    save_cnn(net.eval(), NET_CONFIG, cnn_dir)
    (cnn_dir / "metrics.json").write_text(json.dumps(
        {"name": "cnn", "family": "cnn", "run_dir": str(cnn_dir), "mlflow_run_id": None, **common}))
    ridge_dir = root / "train_ridge"
    frame = feature_frame(ds, train, smooth_samples=5)
    est = ridge(alpha=1.0, degree=1).fit(frame.to_numpy(), lab[["tread_depth_mm", "load_N"]].to_numpy())
    save_feature_model(est, "ridge", 5, ridge_dir)
    (ridge_dir / "metrics.json").write_text(json.dumps(
        {"name": "ridge", "family": "features", "run_dir": str(ridge_dir), "mlflow_run_id": None,
         **common}))
    latest = root / "latest"
    latest.mkdir()
    (latest / "runs.json").write_text(json.dumps({
        "train_dirs": {"cnn": str(cnn_dir), "ridge": str(ridge_dir)},
        "models": {"cnn": str(cnn_dir / "model" / "cnn.pt"),
                   "ridge": str(ridge_dir / "model" / "ridge.skops")},
        "dataset": str(ds.path)}))
    return {"dataset": ds, "net": net.eval(), "cnn_dir": cnn_dir, "ridge_dir": ridge_dir,
            "latest": latest, "heldout_rows": np.concatenate(list(idx.heldout.values()))}


def predict_app():
    """scripts/predict.py's task function under the apps' error contract (``learn.cli.one_line_errors``),
    as Hydra calls it: the refusal paths run in the test's process, without an interpreter start each."""
    import importlib.util

    from learn.cli import one_line_errors

    spec = importlib.util.spec_from_file_location("predict_app", ROOT / "scripts" / "predict.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return one_line_errors(module.run)


def predict_in_process(app, capsys, **cfg) -> tuple[int, str, str]:
    """Run :func:`predict_app` on ``cfg`` (paths allowed): (exit status, stdout, stderr)."""
    from omegaconf import OmegaConf

    try:
        code = app(OmegaConf.create({k: str(v) if hasattr(v, "__fspath__") else v for k, v in cfg.items()}))
    except SystemExit as exc:
        code = exc.code
    out = capsys.readouterr()
    return code, out.out, out.err


def run_script(name: str, *overrides: str, cwd=None, env=None) -> subprocess.CompletedProcess:
    """Run scripts/<name> as a subprocess (the real entry point); ``env``: extra variables."""
    return subprocess.run([sys.executable, str(ROOT / "scripts" / name), *overrides],
                          capture_output=True, text=True, cwd=cwd or ROOT, timeout=240,
                          env={**__import__("os").environ, "OMP_NUM_THREADS": "1", **(env or {})})


#: The job id that tags the export's MLflow objects (learn.tracking.JOB_ID_ENV).
JOB_ID = "test-job-1"


def build_export(root: Path) -> None:
    """Build the runs under ``root`` and export them with the real scripts/export.py (a sqlite
    registry in ``root``); the script's exit status and output go to ``root/export_result.json``."""
    from tests.helpers.mlflow_store import seed_store

    runs = build_runs(root)
    seed_store(root / "mlflow.db")
    res = run_script("export.py", f"run_dir={runs['latest']}", f"out_dir={root / 'latest' / 'export'}",
                     f"registry.tracking_uri=sqlite:///{root}/mlflow.db", "n_parity=64", "quantize=true",
                     cwd=root, env={"TREADWEAR_JOB_ID": JOB_ID})  # cwd: MLflow's ./mlruns artifacts land in root
    (root / "export_result.json").write_text(json.dumps(
        {"returncode": res.returncode, "stdout": res.stdout, "stderr": res.stderr}))


def exported(root: Path) -> dict:
    """The runs and the export that :func:`build_export` made under ``root``, as the tests use them."""
    from learn.data import open_dataset
    from learn.experiment.splits import WearLevelSplit
    from learn.models.artifacts import load_cnn

    root = Path(root)
    ds = open_dataset(root / "data")
    idx = WearLevelSplit(heldout=HELDOUT).split(ds.labels["wear_mm"].to_numpy())
    return {"dataset": ds, "net": load_cnn(root / "train_cnn" / "model" / "cnn.pt"),
            "cnn_dir": root / "train_cnn", "ridge_dir": root / "train_ridge", "latest": root / "latest",
            "heldout_rows": np.concatenate(list(idx.heldout.values())), "root": root,
            "out": root / "latest" / "export", "job_id": JOB_ID, "tracking_uri": f"sqlite:///{root}/mlflow.db",
            "result": SimpleNamespace(**json.loads((root / "export_result.json").read_text()))}
