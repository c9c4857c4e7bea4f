"""Drive-level evaluation: one tread-depth estimate per drive, on tyres at held-out wear levels.

:func:`evaluate_drives` takes a drive dataset to evaluate on, a second drive dataset to fit the
drive estimators on (``drives.train_path``: many tyres at the *training* wear levels, on a fleet
of cars; ``scripts/run_all.py`` generates one) and a trained per-trace CNN with a Gaussian-NLL
head:

1. keeps the fitting drives at the training levels and *not* of the held-out vehicle classes or
   wheel positions (``drives.heldout_vehicle_classes``, ``drives.heldout_wheel_positions``, held
   out as wear levels are), and splits their tyres into fit and validation tyres;
2. fits the three estimators (:mod:`learn.models.drive`, ``drive_strata``, ``drive_pool``): the
   calibrated fusion, the strata pooling and the mean-embedding pooling (the reference that fails
   on other cars), and picks between the two that do not depend on the operating mix (fusion,
   strata) by the validation RMSE (``estimator``). A pooled estimator answers only inside its
   fitted envelope; outside, the fusion answers (``estimator`` / ``in_range`` per drive);
3. evaluates them on tyres at the held-out levels (interpolation, extrapolation) for the drive
   prefixes of 60, 300, 600 and 1800 s: RMSE per drive [mm], 90 % coverage, and the drive-level
   Cramér-Rao bound (:mod:`learn.dataset.information`), and by fleet group
   (:mod:`learn.experiment.drive_groups`). Every estimate and interval is the physical one
   (:func:`learn.models.drive.physical_interval`: within 0 .. the new depth).

No drive of a held-out wear level, vehicle class or wheel position reaches fitting, calibration or
the choice of estimator.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from ..config import ConfigError
from ..dataset.information import dataset_drive_bound
from ..models.artifacts import predict_cnn
from ..models.drive import DriveFusion, physical_interval
from ..models.drive_pool import fit_mean_pool
from ..models.drive_strata import fit_strata_pool
from .metrics import drive_metrics
from .splits import wear_levels_mm

__all__ = ["DURATIONS_S", "ESTIMATORS", "CANDIDATES", "drive_metrics", "fit_drive_estimators",
           "evaluate_drives", "evaluate_robustness", "DriveOutputs", "fleet_rows", "load_drive_estimators"]

#: Drive prefixes evaluated [s].
DURATIONS_S = (60, 300, 600, 1800)
#: The drive estimators, in the report's ``by_model``.
ESTIMATORS = ("fusion", "strata", "learned")
#: The estimators the headline is chosen from: those that do not depend on the operating mix.
CANDIDATES = ("fusion", "strata")


def _prefix(labels: pd.DataFrame, rows: np.ndarray, duration_s: float) -> np.ndarray:
    """Rows of ``rows`` within the first ``duration_s`` of their drive."""
    t = labels["time_s"].to_numpy()[rows]
    start = pd.Series(t).groupby(labels["drive_id"].to_numpy()[rows]).transform("min").to_numpy()
    return rows[t - start < duration_s]


def _level_rows(labels: pd.DataFrame, levels_mm) -> np.ndarray:
    lv = wear_levels_mm(labels["wear_mm"].to_numpy())
    return np.flatnonzero(np.isin(lv, np.round(np.asarray(levels_mm, float), 3)))


def fleet_rows(labels: pd.DataFrame, rows, heldout_classes=(), heldout_wheels=(), *, keep_heldout=False):
    """Rows of ``rows`` not of a held-out vehicle class or wheel position (``keep_heldout``: only those)."""
    rows = np.asarray(rows)
    held = np.zeros(len(rows), bool)
    for column, values in (("vehicle_class", heldout_classes), ("wheel_position", heldout_wheels)):
        if values and column in labels:
            held |= np.isin(labels[column].astype(str).to_numpy()[rows], list(values))
    return rows[held] if keep_heldout else rows[~held]


def load_drive_estimators(drive_dir) -> dict:
    """The drive estimators a finished drive evaluation saved (``drive/fusion.json``,
    ``drive/strata_pool.pt``, ``drive/mean_pool.pt``): the dict of :func:`fit_drive_estimators`
    (``fusion``, ``strata``, ``learned``, ``estimator``, ``new_depth_mm``) plus ``cnn`` and ``meta``."""
    from pathlib import Path

    from ..io import read_json
    from ..models.artifacts import load_mean_pool, load_strata_pool

    drive_dir = Path(drive_dir)
    meta = read_json(drive_dir / "fusion.json")
    fusion = DriveFusion(meta["variance_scale"], meta["tyre_std_mm"], meta["min_std_mm"], meta.get("offset_mm", 0.0),
                         meta.get("slope", 1.0))
    return {"fusion": fusion, "strata": load_strata_pool(drive_dir / "strata_pool.pt"),
            "learned": load_mean_pool(drive_dir / "mean_pool.pt"), "estimator": meta.get("estimator", "fusion"),
            "new_depth_mm": float(meta["new_depth_mm"]), "cnn": meta["cnn"], "meta": meta}


class DriveOutputs:
    """The CNN's per-trace outputs on some rows of a dataset (one pass), and every estimator on any
    subset of those rows, as physical per-drive estimates."""

    def __init__(self, net, ds, rows, new_depth_mm: float):
        self.labels, self.rows, self.new_depth_mm = ds.labels, np.asarray(rows), float(new_depth_mm)
        mean, std, self.embed = predict_cnn(net, ds, self.rows, batch_size=4096, progress=False,
                                            with_embedding=True)
        self.mean, self.load, self.std = mean[:, 0], mean[:, 1], std[:, 0]
        self.pos = pd.Series(np.arange(len(self.rows)), index=self.rows)

    def estimate(self, name, fitted: dict, rows) -> pd.DataFrame:
        """Per drive of ``rows``: the physical estimate and 90 % interval of estimator ``name``, with
        the fusion where the drive lies outside its envelope (``estimator``, ``in_range``), and the
        Gaussian it came from (``gaussian_mean_mm``, ``tread_depth_std_mm``)."""
        ix = self.pos.loc[rows].to_numpy()
        drive = self.labels["drive_id"].to_numpy()[rows]
        fused = fitted["fusion"].predict(self.mean[ix], self.std[ix], drive)
        if name == "fusion":
            frame, inside = fused, np.ones(len(fused), bool)
        else:
            frame = (fitted["strata"].predict(self.mean[ix], self.load[ix], self.embed[ix], drive) if name == "strata"
                     else fitted["learned"].predict(self.embed[ix], drive))
            inside = frame["range_ratio"].to_numpy() <= 1.0
            for c in ("tread_depth_mm", "tread_depth_std_mm"):
                frame[c] = np.where(inside, frame[c], fused[c])
        est, lo, hi = physical_interval(frame["tread_depth_mm"], frame["tread_depth_std_mm"], self.new_depth_mm)
        frame = frame.assign(gaussian_mean_mm=frame["tread_depth_mm"], tread_depth_mm=est, tread_depth_lo_mm=lo,
                             tread_depth_hi_mm=hi,
                             estimator=np.where(inside, name, "fusion"), in_range=inside)
        truth = pd.Series(self.labels["tread_depth_mm"].to_numpy()[rows]).groupby(drive).first()
        frame["true_tread_depth_mm"] = truth.loc[frame["drive_id"]].to_numpy()
        return frame


def fit_drive_estimators(fit_ds, net, train_levels_mm, *, duration_s: float, seed: int = 0,
                         val_fraction: float = 0.2, heldout_vehicle_classes=(), heldout_wheel_positions=()) -> dict:
    """Fit the estimators on the drives of ``fit_ds`` at the training levels, without the held-out
    vehicle classes and wheel positions (see module doc).

    Returns ``{"fusion", "strata", "learned", "estimator", "validation": {name: rmse}, "n_fit_tyres",
    "n_val_tyres", "new_depth_mm", "fit_rows"}``.
    """
    lab = fit_ds.labels
    rows = fleet_rows(lab, _prefix(lab, _level_rows(lab, train_levels_mm), max(DURATIONS_S)),
                      heldout_vehicle_classes, heldout_wheel_positions)
    tyre = lab["tyre_id"].to_numpy()[rows]
    tyres = np.unique(tyre)
    if len(tyres) < 4:
        raise ConfigError(f"drives.train_path={str(fit_ds.path)!r} has {len(tyres)} tyres at the training wear "
                          f"levels {list(train_levels_mm)} mm outside the held-out vehicles; the drive estimators "
                          "need at least 4")
    rng = np.random.default_rng(seed)
    val_tyres = rng.choice(tyres, max(2, int(round(val_fraction * len(tyres)))), replace=False)
    val = np.isin(tyre, val_tyres)
    new_depth = float(fit_ds.manifest["tire_parameters"]["l"]) * 1e3
    out = DriveOutputs(net, fit_ds, rows, new_depth)
    truth, drive = lab["tread_depth_mm"].to_numpy()[rows], lab["drive_id"].to_numpy()[rows]
    classes = (lab["vehicle_class"].astype(str).to_numpy()[rows] if "vehicle_class" in lab
               else np.zeros(len(rows), int))
    calib = np.isin(rows, _prefix(lab, rows[val], duration_s))
    fitted = {"fusion": DriveFusion().fit(out.mean[calib], out.std[calib], truth[calib], drive[calib], tyre[calib]),
              "strata": fit_strata_pool(out.mean, out.load, out.embed,
                                        lab["Fx_N"].to_numpy()[rows] / lab["load_N"].to_numpy()[rows],
                                        truth, drive, tyre, classes, val, seed=seed),
              "learned": fit_mean_pool(out.embed, truth, drive, tyre, val, seed=seed)}
    scores = {name: drive_metrics(out.estimate(name, fitted, rows[calib]))["tread_depth_rmse_mm"]
              for name in ESTIMATORS}
    return {**fitted, "estimator": min(CANDIDATES, key=scores.get), "validation": scores,
            "n_fit_tyres": int(len(tyres) - len(val_tyres)), "n_val_tyres": int(len(val_tyres)),
            "new_depth_mm": new_depth, "fit_rows": rows}


def evaluate_drives(ds, net, heldout_levels_mm: dict, train_levels_mm, *, fit_ds=None, duration_s: float = 600,
                    seed: int = 0, val_fraction: float = 0.2, bound_drives: int = 5, heldout_vehicle_classes=(),
                    heldout_wheel_positions=()) -> dict:
    """The ``drives`` section of the report (see module doc) plus the fitted estimators.

    ``fit_ds`` (default: ``ds`` itself) provides the drives at the training levels.
    Returns ``{"report": {...}, "fitted": {...}, "per_drive": frame, "outputs": DriveOutputs}``.
    """
    if not net.gaussian_nll:
        raise ConfigError("drives.model: drive fusion needs a CNN with the Gaussian-NLL head (model=cnn_nll)")
    fit_ds = ds if fit_ds is None else fit_ds
    fitted = fit_drive_estimators(fit_ds, net, train_levels_mm, duration_s=duration_s, seed=seed,
                                  val_fraction=val_fraction, heldout_vehicle_classes=heldout_vehicle_classes,
                                  heldout_wheel_positions=heldout_wheel_positions)
    lab, best = ds.labels, fitted["estimator"]
    drive = lab["drive_id"].to_numpy()
    sets = {name: _prefix(lab, _level_rows(lab, lv), max(DURATIONS_S)) for name, lv in heldout_levels_mm.items()}
    out = DriveOutputs(net, ds, np.sort(np.concatenate(list(sets.values()))), fitted["new_depth_mm"])
    rng = np.random.default_rng(seed)
    report = {"duration_s": duration_s, "estimator": best, "validation_rmse_mm": fitted["validation"],
              "n_fit_tyres": fitted["n_fit_tyres"], "n_val_tyres": fitted["n_val_tyres"],
              "fit_dataset": str(fit_ds.path), "new_depth_mm": fitted["new_depth_mm"],
              "heldout_vehicle_classes": list(heldout_vehicle_classes),
              "heldout_wheel_positions": list(heldout_wheel_positions)}
    frames = []
    for set_name, rows in sets.items():
        by_model = {}
        for d in DURATIONS_S:
            sub = _prefix(lab, rows, d)
            for name in ESTIMATORS:
                frame = out.estimate(name, fitted, sub)
                frame["model"], frame["set"], frame["duration_s"] = name, set_name, d
                frames.append(frame)
                by_model.setdefault(name, {})[str(d)] = drive_metrics(frame)
        key = str(int(duration_s))
        full = _prefix(lab, rows, duration_s)
        chosen = rng.permutation(np.unique(drive[full]))[:bound_drives]
        bound = float(np.median([dataset_drive_bound(ds, full[drive[full] == d]) for d in chosen]))
        head = by_model[best][key]
        report[set_name] = {**head, "by_duration_s": {k: v["tread_depth_rmse_mm"] for k, v in by_model[best].items()},
                            "bound_mm": bound, "efficiency": head["tread_depth_rmse_mm"] / bound,
                            "by_model": {m: v[key]["tread_depth_rmse_mm"] for m, v in by_model.items()},
                            "by_model_duration_s": {m: {k: x["tread_depth_rmse_mm"] for k, x in v.items()}
                                                    for m, v in by_model.items()},
                            "coverage_by_model": {m: v[key]["coverage_90"] for m, v in by_model.items()}}
    report["fusion"] = fitted["fusion"].as_dict()
    report["strata"] = fitted["strata"].as_dict()
    report["learned"] = fitted["learned"].as_dict()
    return {"report": report, "fitted": fitted, "per_drive": pd.concat(frames, ignore_index=True), "outputs": out}


def evaluate_robustness(ds, net, fitted: dict, heldout_levels_mm: dict, duration_s: float) -> dict:
    """Metrics of every estimator on drives of tyres outside the training spread (held-out levels
    only); the top-level fields are those of ``fitted["estimator"]``."""
    lab = ds.labels
    held = sorted({float(x) for v in heldout_levels_mm.values() for x in v})
    rows = _prefix(lab, _level_rows(lab, held), duration_s)
    if len(rows) == 0:
        raise ConfigError(f"drives.robustness_path={str(ds.path)!r} has no drive at the held-out levels {held} mm")
    out = DriveOutputs(net, ds, rows, fitted["new_depth_mm"])
    by_model = {name: drive_metrics(out.estimate(name, fitted, rows)) for name in ESTIMATORS}
    return by_model[fitted["estimator"]] | {
        "estimator": fitted["estimator"], "dataset": str(ds.path),
        "by_model": {m: {k: x for k, x in v.items() if k != "n_drives"} for m, v in by_model.items()}}
