"""Evaluation of saved models (``scripts/evaluate.py``) and the main job (``scripts/run_all.py``).

:func:`evaluate` takes every model's predictions of the validation and held-out traces of the
dataset from its training run directory where the run made them on the same traces
(:func:`run_predictions`; each run's validation traces are its own, drawn with the split seed and
share in its ``metrics.json``), and otherwise reloads the model (``model/cnn.pt`` or
``model/<name>.skops``) and predicts them; it writes
one combined ``report.json`` / ``report.md`` (schema: :mod:`learn.experiment.report`; report.md
embeds the figures, copied into ``figures/`` next to it by :mod:`learn.experiment.figures`) into
its own run directory and, optionally, ``latest_dir`` (``runs/latest``) together with the
figures and ``runs.json``, the paths of every run directory of the job.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
from hydra.utils import instantiate
from omegaconf import DictConfig, ListConfig

from .. import tracking
from ..config import ConfigError
from ..io import atomic_write
from ..models.artifacts import JobDir, RunDir, load_predictor
from .figures import copy_figures, gather_figures
from .inputs import open_checked, run_dir_of
from .metrics import CONTEXT_COLUMNS, prediction_frame, summarise
from .report import summary_table, write_report
from .schema import EvaluateConfig, check
from .splits import WearLevelSplit

__all__ = ["evaluate", "run_predictions", "SHORTFALL_NOTES"]

#: Where the models fall short and why (goes into report.md).
SHORTFALL_NOTES = """\
- One trace is a weak reading of wear: `scripts/wear_information.py` bounds what any estimator
  can do with one trace of the default data (Cramér-Rao, linearised physics at 4.5 kN, 240 kPa,
  70 km/h, 3 mm wear, the dataset's nuisance spreads as priors): 0.06-0.11 mm under braking
  (kappa <= -0.01), 0.12-0.28 mm under traction, about 0.2 mm near free rolling. Compare the
  breakdowns by slip ratio below with it: an estimator far above the bound is limited by its
  data or capacity, not by the information in the traces (docs/learning.md).
- The 1 % RMS gain error of the gauge scales the whole trace like a load change, and the
  tyre-to-tyre stiffness spread (5-10 %) and footprint shape change the trace like wear does;
  one trace cannot separate them, the many revolutions of a drive can (see "Drives").
- `extrapolation` (6.0 mm, beyond every training level) is systematically biased towards the
  training range for the tree model (trees cannot extrapolate) and less so for the others.
"""


def _as_list(x):
    if isinstance(x, (list, tuple, ListConfig)):
        return [str(v) for v in x]
    return [s for s in str(x).split(",") if s]


def evaluate(cfg: DictConfig) -> dict:
    """Combined held-out report of the runs in ``cfg.run_dirs``; returns the report dict."""
    check(cfg, EvaluateConfig)
    if cfg.logger.get("mlflow") is not None:  # before any work
        tracking.check_store(cfg.logger.mlflow.get("tracking_uri"), "logger.mlflow.tracking_uri", off="logger=none")
    run_dirs = [Path(p) for p in _as_list(cfg.run_dirs)]
    if not run_dirs:
        raise ConfigError("run_dirs must list at least one training run directory")
    metas = {}
    for d in run_dirs:
        if not RunDir(d).is_finished:
            raise ConfigError(f"run_dirs entry {str(d)!r} is not a finished training run "
                             "(no metrics.json)")
        metas[d] = RunDir(d).read_metrics()
    out_dir = run_dir_of(cfg)
    out_dir.mkdir(parents=True, exist_ok=True)
    ds = open_checked(cfg.data.path, verify=bool(cfg.data.get("verify_checksums", True)))
    split = instantiate(cfg.split, _convert_="all")
    wear = ds.labels["wear_mm"].to_numpy()
    idx = split.split(wear)
    report = {"heldout": {k: list(v) for k, v in idx.heldout_levels_mm.items()},
              "train_levels_mm": list(idx.train_levels_mm),
              "dataset": str(Path(cfg.data.path).resolve()), "models": {}, "runs": {}}
    frames = []
    for d in run_dirs:
        meta = metas[d]
        if meta["heldout"] != report["heldout"]:
            raise ConfigError(f"{d} was trained with held-out levels {meta['heldout']}, but this "
                             f"evaluation holds out {report['heldout']}: its training saw levels "
                             "this report would call held out")
        sets = {"val": _own_validation(d, meta, split, wear, idx.val), **idx.heldout}
        # The run's own predictions, when they are of these traces; else the saved model predicts.
        saved = run_predictions(d, ds.labels, sets) if meta.get("name") else None
        if saved is None:
            name, _, predict = load_predictor(d)
            name = meta.get("name", name)
        else:
            name = meta["name"]
        per_set = {}
        for set_name, ix in sets.items():
            if saved is None:
                frame = prediction_frame(ds.labels, ix, *predict(ds, ix), set_name)
            else:
                frame = saved[saved["set"] == set_name].reset_index(drop=True)
            frame.insert(0, "model", name)
            frames.append(frame)
            per_set[set_name] = summarise(frame, cfg.evaluate.slip_bins, cfg.evaluate.load_bins_N)
        report["models"][name] = per_set
        report["runs"][name] = {k: meta.get(k) for k in
                                ("run_dir", "mlflow_run_id", "train_time_s", "peak_memory_MB",
                                 "n_train", "leave_one_level_out")}
    if cfg.drives.get("path"):
        from .drive_report import run_drive_evaluation

        files = {n: str(RunDir(r["run_dir"]).model_file()) for n, r in report["runs"].items()}
        report["drives"] = run_drive_evaluation(cfg.drives, files, report, out_dir, seed=int(cfg.seed))
    if cfg.life.get("path"):  # the tracker on tyre lives, with the drive estimator just saved
        from .life import run_life_evaluation

        if "drives" not in report:
            raise ConfigError("life.path needs the drive evaluation (drives.path): the tracker runs on its estimator")
        report["life"] = run_life_evaluation(cfg.life, out_dir / "drive", out_dir,
                                             cfg.drives.train_path or cfg.drives.path, seed=int(cfg.seed))
    pred = pd.concat(frames, ignore_index=True)
    with atomic_write(RunDir(out_dir).predictions) as tmp:
        pred.to_parquet(tmp, index=False)
    figures = gather_figures(out_dir, {n: r["run_dir"] for n, r in report["runs"].items()})
    jpath, mpath = write_report(report, out_dir, notes=SHORTFALL_NOTES, figures=figures)
    if cfg.logger.get("mlflow") is not None:
        _log_evaluation(cfg, report, out_dir, ds, figures)
    if cfg.get("latest_dir"):
        latest = JobDir(cfg.latest_dir)
        copy_figures(figures, out_dir, latest.path)  # report.md's links are relative
        for p in (jpath, mpath):
            with atomic_write(latest.path / p.name) as tmp:
                tmp.write_bytes(p.read_bytes())
        latest.write_runs(out_dir, {n: r["run_dir"] for n, r in report["runs"].items()},
                          report["dataset"], drive_dir=out_dir / "drive" if "drives" in report else None)
    print(summary_table(report))
    print(f"\nreport: {mpath.resolve()} and {jpath.resolve()}")
    return report


def _own_validation(run_dir, meta: dict, split, wear, val) -> np.ndarray:
    """The run's own validation traces: drawn with its split's seed and share (``metrics.json``),
    not this evaluation's, which would score the model on traces it was trained on."""
    own = meta.get("split")
    if own is None:  # a run from before they were saved: only its own predictions tell its val set
        path = RunDir(run_dir).predictions
        saved = pd.read_parquet(path, columns=["set", "trace_index"]) if path.exists() else None
        if saved is not None and np.array_equal(saved.loc[saved["set"] == "val", "trace_index"].to_numpy(), val):
            return val
        raise ConfigError(f"{run_dir}: metrics.json does not record the run's split (seed, val_fraction), so "
                          "its validation traces are unknown; retrain it")
    if (int(own["seed"]), float(own["val_fraction"])) == (int(split.seed), float(split.val_fraction)):
        return val
    return WearLevelSplit(heldout=split.heldout, val_fraction=float(own["val_fraction"]), seed=int(own["seed"]),
                          name=split.name).split(wear).val


#: The columns of :func:`learn.experiment.metrics.prediction_frame`.
_PREDICTION_COLUMNS = ("set", "trace_index", *CONTEXT_COLUMNS, "tread_depth_pred_mm", "load_pred_N",
                       "tread_depth_std_mm", "load_std_N")


def run_predictions(run_dir, labels: pd.DataFrame, sets: dict) -> pd.DataFrame | None:
    """The predictions a training run wrote for exactly these traces of this dataset, or None.

    A training run predicts its validation and held-out traces once it is trained
    (``predictions.parquet``, by the model it saved); they are reused when the run's sets hold the
    same traces in the same order and every label column there equals ``labels`` (the dataset
    now at ``data.path``), so each model predicts each trace once per job. Anything else
    (another split, a regenerated dataset, a file from an older layout) is predicted again.
    """
    path = RunDir(run_dir).predictions
    if not path.exists():
        return None
    frame = pd.read_parquet(path)
    if not set(_PREDICTION_COLUMNS) <= set(frame.columns):
        return None
    expected = np.concatenate([np.asarray(ix, dtype=np.int64) for ix in sets.values()])
    names = np.repeat(list(sets), [len(ix) for ix in sets.values()])
    if (len(frame) != len(expected) or not np.array_equal(frame["trace_index"].to_numpy(), expected)
            or not np.array_equal(frame["set"].to_numpy(dtype=str), names)):
        return None
    truth = labels.iloc[expected][list(CONTEXT_COLUMNS)].reset_index(drop=True)
    if not all(np.array_equal(frame[c].to_numpy(), truth[c].to_numpy(), equal_nan=True) for c in CONTEXT_COLUMNS):
        return None
    return frame


def _log_evaluation(cfg, report, out_dir, ds, figures):
    import mlflow

    with tracking.mlflow_run(cfg, out_dir, run_name="evaluate", tags={"task": "evaluate"}):
        tracking.log_dataset_input(ds, context="evaluation")
        metrics = {}
        for model, sets in report["models"].items():
            for set_name, m in sets.items():
                for k in ("tread_depth_rmse_mm", "tread_depth_mae_mm", "load_rmse_pct", "load_rmse_N"):
                    metrics[f"{model}/{set_name}/{k}"] = m[k]
        if "life" in report:
            from .life_report import life_metrics

            metrics.update(life_metrics(report["life"]))
            for name in report["life"]["figures"]:
                mlflow.log_artifact(str(out_dir / name), artifact_path="figures")
        mlflow.log_metrics(metrics)
        mlflow.log_artifact(str(out_dir / "report.json"))
        mlflow.log_artifact(str(out_dir / "report.md"))
        for fig in figures:  # where report.md's relative links expect them
            mlflow.log_artifact(str(out_dir / fig.path), artifact_path=str(Path(fig.path).parent))
