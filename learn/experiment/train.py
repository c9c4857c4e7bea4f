"""Train one model (CNN or feature model) from a composed ``conf/train.yaml`` config.

:func:`train` is what ``scripts/train.py`` runs: split by wear level, fit on the training
traces (early stopping / model selection on the validation traces of the training levels
only), predict the validation and every held-out set, write ``metrics.json``,
``predictions.parquet``, ``report.json`` / ``report.md``, figures and the model into the run
directory, and log all of it to MLflow. It returns the metric a sweeper minimises
(``optimized_metric``, a *validation* metric: held-out levels never steer a sweep).
"""

from __future__ import annotations

import contextlib
import logging
import random
import resource
import time
from pathlib import Path

import numpy as np
import pandas as pd
from hydra.utils import instantiate
from omegaconf import DictConfig

from .. import tracking
from ..config import ConfigError
from ..io import atomic_write, write_json
from ..models.artifacts import RunDir
from .figures import training_figures
from .fit import FAMILIES
from .inputs import run_dir_of
from .metrics import prediction_frame, summarise
from .plots import error_by_wear_plot, learning_curve_plot, parity_plot
from .report import write_report
from .schema import TrainConfig, check
from .splits import wear_levels_mm

__all__ = ["train", "run_dir_of", "check_no_leak", "RunOpener"]

log = logging.getLogger(__name__)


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


class RunOpener:
    """The job's MLflow run, entered on the first :meth:`open` (``None`` with ``logger=none``).

    ``ctx`` is the not yet entered :func:`learn.tracking.mlflow_run` (or a ``nullcontext``).
    The fitting function opens it once it knows its process rank: under DDP every process runs
    :func:`train`, and only the global-zero one may open a run, so that exactly one comes out.
    Opening logs the params, the config and the dataset input; the run ends with ``stack``.
    """

    def __init__(self, ctx, dataset, stack: contextlib.ExitStack):
        self._ctx, self.dataset, self._stack = ctx, dataset, stack
        self._opened = False
        self.run = None

    def open(self):
        if not self._opened:
            self._opened = True
            self.run = self._stack.enter_context(self._ctx)
            if self.run is not None:
                tracking.log_dataset_input(self.dataset)
        return self.run


def train(cfg: DictConfig) -> dict:
    """Train and evaluate the model of ``cfg``; returns the run summary (see module doc)."""
    check(cfg, TrainConfig)
    family = cfg.model.family
    if family not in FAMILIES:
        raise ConfigError(f"model.family must be one of {sorted(FAMILIES)}, got {family!r}")
    use_mlflow = cfg.logger.get("mlflow") is not None
    if use_mlflow:  # before any work: an unusable store fails now, not after training
        tracking.check_store(cfg.logger.mlflow.get("tracking_uri"), "logger.mlflow.tracking_uri", off="logger=none")
    # The global draws of the feature models; the CNN's family seeds torch too (seed_everything).
    random.seed(int(cfg.seed))
    np.random.seed(int(cfg.seed))
    split = instantiate(cfg.split, _convert_="all")
    dm = instantiate(cfg.data, _partial_=True)(split=split)
    dm.setup()  # the split's levels are checked against the dataset's before the run dir is made
    run_dir = run_dir_of(cfg)
    run_dir.mkdir(parents=True, exist_ok=True)
    ds, idx = dm.dataset, dm.indices
    check_no_leak(ds.labels["wear_mm"].to_numpy(), idx, split)
    log.info("split %s: %d train, %d val, %s", split.name, len(idx.train), len(idx.val),
             {k: len(v) for k, v in idx.heldout.items()})

    ctx = (tracking.mlflow_run(cfg, run_dir, run_name=f"{cfg.model.name}-{cfg.split.name}",
                               tags={"model": cfg.model.name, "family": family})
           if use_mlflow else contextlib.nullcontext())
    t0 = time.perf_counter()
    with contextlib.ExitStack() as stack:
        tracker = RunOpener(ctx, ds, stack)  # the run opens when the family calls tracker.open()
        fitted = FAMILIES[family](cfg, dm, tracker, run_dir)
        if not fitted.is_global_zero:  # DDP: only rank 0 evaluates and writes
            return {}
        train_time_s = time.perf_counter() - t0
        run = tracker.open()  # a no-op when the family opened it (or logger=none)

        sets = {"val": idx.val, **idx.heldout}
        pred = pd.concat([prediction_frame(ds.labels, ix, *fitted.predict(ds, ix), set_name)
                          for set_name, ix in sets.items()], ignore_index=True)
        ecfg = cfg.evaluate
        metrics = {s: summarise(pred[pred["set"] == s], ecfg.slip_bins, ecfg.load_bins_N) for s in sets}
        summary = {
            "name": cfg.model.name, "family": family, "run_dir": str(run_dir),
            "mlflow_run_id": run.info.run_id if run is not None else None,
            "train_time_s": train_time_s, "peak_memory_MB": _peak_memory_MB(),
            "n_train": int(len(idx.train)), "n_val": int(len(idx.val)),
            "train_levels_mm": list(idx.train_levels_mm),
            "heldout": {k: list(v) for k, v in idx.heldout_levels_mm.items()},
            # what draws the validation traces: evaluate.py scores the run on its own ones
            "split": {"name": split.name, "seed": int(split.seed), "val_fraction": float(split.val_fraction)},
            "dataset": str(Path(cfg.data.path).resolve()), "metrics": metrics,
            "leave_one_level_out": fitted.cv, "history": fitted.history,
            "throughput": fitted.throughput,
        }
        _write_outputs(run_dir, pred, summary)
        if run is not None:
            _log_run(cfg, run_dir, summary, fitted, ds, idx)
    log.info("run dir %s", run_dir)
    return summary


def _log_run(cfg, run_dir: Path, summary: dict, fitted, ds, idx):
    import mlflow

    tracking.log_metrics(summary["metrics"])
    mlflow.log_metrics({"train_time_s": summary["train_time_s"], "peak_memory_MB": summary["peak_memory_MB"]})
    for row in (summary["throughput"] or {}).get("epochs", []):
        mlflow.log_metric("throughput/train_traces_per_s", row["traces_per_s"], step=row["epoch"])
    for row in summary["leave_one_level_out"]:
        mlflow.log_metric("lolo/tread_depth_rmse_mm", row["tread_depth_rmse_mm"],
                          step=int(round(row["level_mm"] * 1000)))
    for name in ("report.json", "report.md", "metrics.json", "parity.png", "error_by_wear.png",
                 "learning_curve.png"):
        mlflow.log_artifact(str(run_dir / name), artifact_path="report")
    if cfg.logger.mlflow.get("log_model", True) and fitted.log_model is not None:
        fitted.log_model(ds, idx.val[:8])


def _write_outputs(run_dir: Path, pred: pd.DataFrame, summary: dict):
    """Predictions, report, figures, then ``metrics.json`` last (it marks the run finished)."""
    run = RunDir(run_dir)
    with atomic_write(run.predictions) as tmp:
        pred.to_parquet(tmp, index=False)
    report = {"heldout": summary["heldout"], "train_levels_mm": summary["train_levels_mm"],
              "dataset": summary["dataset"], "models": {summary["name"]: summary["metrics"]},
              "runs": {summary["name"]: {k: summary[k] for k in
                                         ("run_dir", "mlflow_run_id", "train_time_s", "peak_memory_MB")}}}
    write_report(report, run_dir, figures=training_figures())  # the figures follow, metrics.json last
    name = summary["name"]
    parity_plot(pred, run_dir / "parity.png", title=name)
    error_by_wear_plot(pred, summary["train_levels_mm"], run_dir / "error_by_wear.png", title=name)
    x_key = "epoch" if summary["family"] == "cnn" else "n_train"
    learning_curve_plot(summary["history"], run_dir / "learning_curve.png", x_key, title=name)
    write_json(run.metrics, summary)
