"""Train one model (CNN or feature model) from a composed ``conf/train.yaml`` config.

:func:`train` is what ``scripts/train.py`` runs: split by wear level, fit on the training
traces (early stopping / model selection on the validation traces of the training levels
only), predict the validation and every held-out set, write ``metrics.json``,
``predictions.parquet``, ``report.json`` / ``report.md``, figures and the model into the run
directory, and log all of it to MLflow. It returns the metric a sweeper minimises
(``optimized_metric``, a *validation* metric: held-out levels never steer a sweep).
"""

from __future__ import annotations

import json
import logging
import os
import resource
import time
from pathlib import Path

import lightning as L
import mlflow
import numpy as np
import pandas as pd
import torch
from hydra.core.hydra_config import HydraConfig
from hydra.utils import instantiate
from omegaconf import DictConfig, OmegaConf

from . import tracking
from .cnn import TARGETS
from .evaluation import predict_cnn, predict_features, prediction_frame, save_cnn, save_feature_model
from .features import FEATURE_NAMES, KNOWN_INPUTS, feature_frame
from .metrics import summarise
from .report import error_by_wear_plot, learning_curve_plot, parity_plot, write_report
from .splits import wear_levels_mm

__all__ = ["train", "run_dir_of", "check_no_leak"]

log = logging.getLogger(__name__)


def run_dir_of(cfg: DictConfig) -> Path:
    """Hydra's output dir (Hydra 1.3 does not chdir); ``paths.output_dir`` outside Hydra."""
    if HydraConfig.initialized():
        return Path(HydraConfig.get().runtime.output_dir)
    return Path(cfg.paths.output_dir)


def _peak_memory_MB() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # Linux: kB


def check_no_leak(wear_mm, indices, split) -> None:
    """Raise if a train or validation trace carries a held-out wear level."""
    w = wear_levels_mm(wear_mm)
    held = sorted(split.heldout_levels)
    for part in ("train", "val"):
        bad = np.isin(w[getattr(indices, part)], held)
        if bad.any():
            raise RuntimeError(f"{int(bad.sum())} {part} traces carry held-out wear levels {held}")


class _History(L.Callback):
    """Per-epoch train / val metrics for the learning-curve figure."""

    def __init__(self):
        self.rows = []

    def on_validation_epoch_end(self, trainer, pl_module):
        if trainer.sanity_checking:
            return
        m = {k: float(v) for k, v in trainer.callback_metrics.items() if "/" in k}
        self.rows.append({"epoch": trainer.current_epoch + 1, **m})


def _fit_cnn(cfg, dm, run, run_dir):
    net = instantiate(cfg.model.net, n_angles=dm.n_angles)
    net.fit_normalisation(**dm.normalisation_sample())
    module = instantiate(cfg.model.module, net=net)
    callbacks = [instantiate(c) for c in (cfg.get("callbacks") or {}).values()]
    history = _History()
    logger = tracking.lightning_logger(cfg, run) if run is not None else False
    trainer = instantiate(cfg.trainer, callbacks=callbacks + [history], logger=logger,
                          default_root_dir=str(run_dir))
    trainer.fit(module, datamodule=dm)
    ckpt = getattr(trainer.checkpoint_callback, "best_model_path", "") if trainer.checkpoint_callback else ""
    if ckpt:
        best = torch.load(ckpt, map_location="cpu", weights_only=False)["state_dict"]
        module.load_state_dict(best)
    net = module.net.cpu().eval()
    if not trainer.is_global_zero:
        return None, None, history.rows, trainer
    net_config = OmegaConf.to_container(cfg.model.net, resolve=True)
    net_config.pop("_target_", None)
    net_config["n_angles"] = dm.n_angles
    save_cnn(net, net_config, run_dir)
    return net, ckpt, history.rows, trainer


def _fit_features(cfg, dm, run_dir):
    mcfg = cfg.model
    ds, idx = dm.dataset, dm.indices
    smooth = int(mcfg.smooth_samples)
    rng = np.random.default_rng(cfg.seed)
    train = idx.train
    if mcfg.max_train_traces is not None and len(train) > mcfg.max_train_traces:
        train = np.sort(rng.choice(train, int(mcfg.max_train_traces), replace=False))
    cols = list(FEATURE_NAMES) + list(KNOWN_INPUTS)
    f_train = feature_frame(ds, train, smooth_samples=smooth)
    X, y = f_train[cols], ds.labels[list(TARGETS)].to_numpy(float)[train]
    f_val = feature_frame(ds, idx.val, smooth_samples=smooth)
    history = []
    for frac in mcfg.learning_curve_fractions or []:
        n = max(int(frac * len(train)), 20)
        if n >= len(train):
            continue
        sub = np.sort(rng.choice(len(train), n, replace=False))
        est = instantiate(mcfg.estimator).fit(X.iloc[sub], y[sub])
        mean, _ = predict_features(est, f_val)
        err = mean - ds.labels[list(TARGETS)].to_numpy(float)[idx.val]
        history.append({"n_train": n, "val/tread_depth_rmse_mm": float(np.sqrt(np.mean(err[:, 0] ** 2))),
                        "val/load_rmse_N": float(np.sqrt(np.mean(err[:, 1] ** 2)))})
    cv = []
    if mcfg.cross_validate:  # leave-one-level-out over the inner training levels
        wear = ds.labels["wear_mm"].to_numpy()
        pos = {t: i for i, t in enumerate(train)}
        for level, fit_idx, test_idx in dm.split.leave_one_level_out(wear, train):
            fi = np.array([pos[t] for t in fit_idx])
            ti = np.array([pos[t] for t in test_idx])
            est = instantiate(mcfg.estimator).fit(X.iloc[fi], y[fi])
            mean, _ = predict_features(est, f_train.iloc[ti])
            err = mean - y[ti]
            cv.append({"level_mm": level, "tread_depth_rmse_mm": float(np.sqrt(np.mean(err[:, 0] ** 2))),
                       "load_rmse_pct": float(100 * np.sqrt(np.mean((err[:, 1] / y[ti, 1]) ** 2)))})
    est = instantiate(mcfg.estimator).fit(X, y)
    history.append({"n_train": len(train), **_val_rmse(est, f_val, ds, idx.val)})
    save_feature_model(est, mcfg.name, smooth, run_dir)
    return est, history, cv, f_val


def _val_rmse(est, f_val, ds, val):
    mean, _ = predict_features(est, f_val)
    err = mean - ds.labels[list(TARGETS)].to_numpy(float)[val]
    return {"val/tread_depth_rmse_mm": float(np.sqrt(np.mean(err[:, 0] ** 2))),
            "val/load_rmse_N": float(np.sqrt(np.mean(err[:, 1] ** 2)))}


def _log_metrics(metrics: dict):
    flat = {}
    for set_name, m in metrics.items():
        for k, v in m.items():
            if isinstance(v, (int, float)) and np.isfinite(v):
                flat[f"{set_name}/{k}"] = float(v)
        for row in m.get("by_wear_mm", []):
            flat[f"{set_name}/wear_{row['bin']}mm/tread_depth_rmse_mm"] = row["tread_depth_rmse_mm"]
            flat[f"{set_name}/wear_{row['bin']}mm/load_rmse_pct"] = row["load_rmse_pct"]
    mlflow.log_metrics(flat)


# Explicit requirements: MLflow's inference re-loads the model in a subprocess (slow).
_PIP = {"cnn": [f"torch=={torch.__version__.split('+')[0]}", "numpy"],
        "features": ["scikit-learn", "skops", "numpy", "scipy"]}


def _log_model(family, model, frame_example, ds, idx):
    """Log the trained model as an MLflow model with an inferred signature."""
    from mlflow.models import infer_signature

    rows = idx[:8]
    if family == "cnn":
        import mlflow.pytorch

        from .cnn import PackedInputs

        packed = PackedInputs(model).eval()
        x = PackedInputs.pack(np.asarray(ds.strain[rows], np.float32),
                              ds.labels["pressure_kPa"].to_numpy(np.float32)[rows],
                              ds.labels["speed_kmh"].to_numpy(np.float32)[rows])
        with torch.no_grad():
            y = packed(torch.from_numpy(x)).numpy()
        mlflow.pytorch.log_model(packed, name="model", signature=infer_signature(x, y),
                                 input_example=x[:2], pip_requirements=_PIP["cnn"])
    else:
        import mlflow.sklearn
        import skops.io as sio

        trusted = [u for u in sio.get_untrusted_types(data=sio.dumps(model))
                   if u.split(".")[0] in ("sklearn", "numpy", "scipy")]

        X = frame_example[list(FEATURE_NAMES) + list(KNOWN_INPUTS)].iloc[:8]
        y = pd.DataFrame(model.predict(X), columns=list(TARGETS))
        mlflow.sklearn.log_model(model, name="model", signature=infer_signature(X, y),
                                 input_example=X.iloc[:2], serialization_format="skops",
                                 pip_requirements=_PIP["features"], skops_trusted_types=trusted)


def train(cfg: DictConfig) -> dict:
    """Train and evaluate the model of ``cfg``; returns the run summary (see module doc)."""
    if cfg.model.family not in ("cnn", "features"):
        raise ValueError(f"model.family must be 'cnn' or 'features', got {cfg.model.family!r}")
    if cfg.get("torch_threads"):
        torch.set_num_threads(int(cfg.torch_threads))
    L.seed_everything(int(cfg.seed), workers=True)
    run_dir = run_dir_of(cfg)
    run_dir.mkdir(parents=True, exist_ok=True)
    split = instantiate(cfg.split, _convert_="all")
    dm = instantiate(cfg.data, _partial_=True)(split=split)
    dm.setup()
    ds, idx = dm.dataset, dm.indices
    wear = ds.labels["wear_mm"].to_numpy()
    check_no_leak(wear, idx, split)
    log.info("split %s: %d train, %d val, %s", split.name, len(idx.train), len(idx.val),
             {k: len(v) for k, v in idx.heldout.items()})

    use_mlflow = cfg.logger.get("mlflow") is not None
    ctx = tracking.mlflow_run(cfg, run_dir) if use_mlflow else _null_run()
    t0 = time.perf_counter()
    with ctx as run:
        if run is not None:
            tracking.log_dataset_input(ds, cfg.data.path)
        example = None
        if cfg.model.family == "cnn":
            model, ckpt, history, trainer = _fit_cnn(cfg, dm, run, run_dir)
            if model is None:  # DDP: only rank 0 evaluates and writes
                return {}
            cv = []
        else:
            model, history, cv, example = _fit_features(cfg, dm, run_dir)
        train_time_s = time.perf_counter() - t0

        frames = []
        sets = {"val": idx.val, **idx.heldout}
        for set_name, ix in sets.items():
            if cfg.model.family == "cnn":
                mean, std = predict_cnn(model, ds, ix)
            else:
                mean, std = predict_features(model, feature_frame(ds, ix, int(cfg.model.smooth_samples)))
            frames.append(prediction_frame(ds.labels, ix, mean, std, set_name))
        pred = pd.concat(frames, ignore_index=True)
        ecfg = cfg.evaluate
        metrics = {s: summarise(pred[pred["set"] == s], ecfg.slip_bins, ecfg.load_bins_N) for s in sets}
        summary = {
            "name": cfg.model.name, "family": cfg.model.family, "run_dir": str(run_dir),
            "mlflow_run_id": run.info.run_id if run is not None else None,
            "train_time_s": train_time_s, "peak_memory_MB": _peak_memory_MB(),
            "n_train": int(len(idx.train)), "n_val": int(len(idx.val)),
            "train_levels_mm": list(idx.train_levels_mm),
            "heldout": {k: list(v) for k, v in idx.heldout_levels_mm.items()},
            "dataset": str(Path(cfg.data.path).resolve()), "metrics": metrics,
            "leave_one_level_out": cv, "history": history,
        }
        _write_outputs(run_dir, pred, summary, idx)
        if run is not None:
            _log_metrics(metrics)
            mlflow.log_metrics({"train_time_s": train_time_s, "peak_memory_MB": summary["peak_memory_MB"]})
            for row in cv:
                mlflow.log_metric("lolo/tread_depth_rmse_mm", row["tread_depth_rmse_mm"],
                                  step=int(round(row["level_mm"] * 1000)))
            for name in ("report.json", "report.md", "metrics.json", "parity.png",
                         "error_by_wear.png", "learning_curve.png"):
                mlflow.log_artifact(str(run_dir / name), artifact_path="report")
            if cfg.logger.mlflow.get("log_model", True):
                _log_model(cfg.model.family, model, example, ds, idx.val)
    log.info("run dir %s", run_dir)
    return summary


def _write_outputs(run_dir: Path, pred: pd.DataFrame, summary: dict, idx):
    tmp = run_dir / ".predictions.parquet.tmp"
    pred.to_parquet(tmp, index=False)
    os.replace(tmp, run_dir / "predictions.parquet")
    tmp = run_dir / ".metrics.json.tmp"
    tmp.write_text(json.dumps(summary, indent=2))
    os.replace(tmp, run_dir / "metrics.json")
    report = {"heldout": summary["heldout"], "train_levels_mm": summary["train_levels_mm"],
              "dataset": summary["dataset"], "models": {summary["name"]: summary["metrics"]},
              "runs": {summary["name"]: {k: summary[k] for k in
                                         ("run_dir", "mlflow_run_id", "train_time_s", "peak_memory_MB")}}}
    write_report(report, run_dir)
    name = summary["name"]
    parity_plot(pred, run_dir / "parity.png", title=name)
    error_by_wear_plot(pred, summary["train_levels_mm"], run_dir / "error_by_wear.png", title=name)
    x_key = "epoch" if summary["family"] == "cnn" else "n_train"
    learning_curve_plot(summary["history"], run_dir / "learning_curve.png", x_key, title=name)


class _null_run:  # noqa: N801
    def __enter__(self):
        return None

    def __exit__(self, *exc):
        return False
