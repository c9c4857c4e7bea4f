"""Tyre-life evaluation: the tracker on tyres never used for fitting, from installation to the limit.

:func:`run_life_evaluation` is the life step of ``scripts/evaluate.py`` (``life.path``):

1. loads the drive estimator that the drive evaluation chose and saved (``drive/fusion.json``,
   ``drive/strata_pool.pt``: fitted on the tyres of ``drives.train_path`` only) and refuses a life
   dataset that shares a tyre with that fitting dataset;
2. estimates every drive of every life (:func:`drive_estimates`: one CNN pass, drives pooled as
   in ``drive.onnx``);
3. fits the tracker's model of the drive estimator's error (:meth:`TrackerConfig.calibrated`:
   each tyre's error line and the drive-to-drive error) on a seeded share
   ``life.calibration_fraction`` of the life tyres, with their true depths, and tracks each of
   the *other* tyres twice (:class:`learn.models.tracker.TyreTracker`): with the installation
   calibration (new at its first drive) and without (a broad prior on the first depth);
4. scores both at 25 / 50 / 75 % of each tyre's life (the odometer at the first limit of
   ``life.tracker.limits_wear_mm``), over the drives within ``life.window`` of that fraction:
   tracked-depth RMSE, coverage of its 90 % interval, and the forecast of the km left to each
   limit (RMS error in km and %, bias, coverage of the 90 % interval), next to the per-drive
   estimator alone and to an oracle forecast that knows the current true wear rate;
5. writes ``drive/tracker.json`` (the evaluated tracker; ``scripts/export.py`` exports it),
   ``life/per_drive.parquet`` and the figures (:mod:`learn.experiment.life_report`).

Only the calibration tyres reach a fit (the tracker's error model); the scored tyres reach none:
tau comes with the drive estimator, the wear-rate model is the configured prior (``life.tracker``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from ..config import ConfigError
from ..dataset.life import odometer_at_wear
from ..io import atomic_write
from ..models.artifacts import load_cnn
from ..models.tracker import Z90, TrackerConfig, TyreTracker, limit_columns
from .drives import DriveOutputs, load_drive_estimators

__all__ = ["FRACTIONS", "TYRE_COLUMNS", "drive_estimates", "load_drive_estimator", "check_disjoint_tyres",
           "life_truth", "score", "installation_summary", "split_tyres", "evaluate_life", "run_life_evaluation"]

#: Fractions of a tyre's life at which the report scores the tracker [-].
FRACTIONS = (0.25, 0.5, 0.75)
#: Per-tyre draws that identify a tyre (its nuisances and gauge), to tell tyres of two datasets apart.
TYRE_COLUMNS = ("k_w_N_m2", "k_v_N_m2", "E_Pa", "k_x_N_m2", "unitire_n", "unitire_lambda", "unitire_skew",
                "zeta", "sensor_offset_ue")


def load_drive_estimator(drive_dir) -> dict:
    """The drive estimators saved by the drive evaluation (:func:`learn.experiment.drives.load_drive_estimators`)
    plus ``name`` (the chosen one), ``net`` (the CNN of ``fusion.json``'s ``cnn``) and ``tyre_std_mm``
    (its tyre-level error tau [mm])."""
    fitted = load_drive_estimators(drive_dir)
    name = fitted["estimator"]
    tau = float(fitted[name].tyre_std_mm if name == "fusion" else fitted[name].as_dict()["tyre_std_mm"])
    return {**fitted, "name": name, "net": load_cnn(fitted["cnn"]), "tyre_std_mm": tau}


def drive_estimates(ds, net, fitted: dict, *, chunk_traces: int = 32768) -> pd.DataFrame:
    """One estimate per drive of a life (or drive) dataset, in drive order: ``tyre_id``,
    ``drive_id``, ``odometer_km``, ``tread_depth_mm``, ``tread_depth_std_mm`` (the drive
    estimator's Gaussian, before the physical range: what the tracker fuses), ``estimator``,
    ``true_tread_depth_mm`` and ``true_wear_rate_mm_per_1000km`` (when labelled).

    The CNN runs over whole drives ``chunk_traces`` traces at a time (memory stays bounded)."""
    lab = ds.labels
    drives = ds.drives()
    frames, batch = [], []

    def flush():
        rows = np.concatenate(batch)
        out = DriveOutputs(net, ds, rows, fitted["new_depth_mm"])
        frames.append(out.estimate(fitted["estimator"], fitted, rows))
        batch.clear()

    size = 0
    for rows in drives.values():
        batch.append(rows)
        size += len(rows)
        if size >= chunk_traces:
            flush()
            size = 0
    if batch:
        flush()
    est = pd.concat(frames, ignore_index=True)
    first = lab.groupby("drive_id", sort=True).first()
    out = pd.DataFrame({"tyre_id": first.loc[est["drive_id"], "tyre_id"].to_numpy(),
                        "drive_id": est["drive_id"].to_numpy(),
                        "odometer_km": first.loc[est["drive_id"], "odometer_km"].to_numpy(float),
                        "tread_depth_mm": est["gaussian_mean_mm"].to_numpy(float),
                        "tread_depth_std_mm": est["tread_depth_std_mm"].to_numpy(float),
                        "estimator": est["estimator"].to_numpy(), "n_traces": est["n_traces"].to_numpy()})
    for col, src in (("true_tread_depth_mm", "tread_depth_mm"), ("true_wear_rate_mm_per_1000km",
                                                                   "wear_rate_mm_per_1000km")):
        if src in first:
            out[col] = first.loc[est["drive_id"], src].to_numpy(float)
    return out


def check_disjoint_tyres(life_labels: pd.DataFrame, fit_labels: pd.DataFrame, life_path, fit_path) -> None:
    """ValueError when a tyre of the life dataset is a tyre of the fitting dataset (same nuisances
    and gauge: e.g. generated with the fitting dataset's seed)."""
    cols = [c for c in TYRE_COLUMNS if c in life_labels and c in fit_labels]
    if not cols:
        raise ConfigError("cannot tell the tyres apart: the datasets share none of " + ", ".join(TYRE_COLUMNS))
    keys = [set(map(tuple, lab.groupby("tyre_id")[cols].first().to_numpy().round(9))) for lab in
            (life_labels, fit_labels)]
    shared = keys[0] & keys[1]
    if shared:
        raise ConfigError(f"life.path={str(life_path)!r} shares {len(shared)} tyre(s) with the fitting dataset "
                         f"{str(fit_path)!r} (same seed?): the tracker must be evaluated on tyres never used for "
                         "fitting; generate the life dataset with another seed")


def life_truth(manifest: dict, limits_wear_mm) -> pd.DataFrame:
    """Per tyre of a life dataset: the true odometer [km] at each wear limit (``limit_<w>``)."""
    tyres = manifest["life"]["tyres"]
    return pd.DataFrame({"tyre_id": [t["tyre_id"] for t in tyres],
                         **{f"limit_{w:g}": [float(odometer_at_wear(t, w)) for t in tyres] for w in limits_wear_mm}}
                        ).set_index("tyre_id")


def score(tracked: pd.DataFrame, est: pd.DataFrame, truth: pd.DataFrame, config: TrackerConfig,
          window: float) -> dict:
    """Metrics at each of :data:`FRACTIONS` (see module doc) of tracked drives (rows as ``est``)."""
    limits = config.limits_wear_mm
    tyre = est["tyre_id"].to_numpy()
    x = est["odometer_km"].to_numpy()
    frac = x / truth[f"limit_{limits[0]:g}"].loc[tyre].to_numpy()
    true_d = est["true_tread_depth_mm"].to_numpy()
    err = tracked["tread_depth_mm"].to_numpy() - true_d
    inside = (tracked["tread_depth_lo_mm"].to_numpy() <= true_d) & (true_d <= tracked["tread_depth_hi_mm"].to_numpy())
    width = (tracked["tread_depth_hi_mm"] - tracked["tread_depth_lo_mm"]).to_numpy()
    raw = est["tread_depth_mm"].to_numpy() - true_d
    raw_in = np.abs(raw) <= Z90 * est["tread_depth_std_mm"].to_numpy()
    rate = est["true_wear_rate_mm_per_1000km"].to_numpy() if "true_wear_rate_mm_per_1000km" in est else None
    out = {}
    for f in FRACTIONS:
        sel = np.abs(frac - f) <= window
        m = {"n_drives": int(sel.sum()), "n_tyres": int(len(np.unique(tyre[sel]))),
             "tread_depth_rmse_mm": _rms(err[sel]), "tread_depth_bias_mm": _mean(err[sel]),
             "coverage_90": _mean(inside[sel]), "interval_width_90_mm": _mean(width[sel]),
             "per_drive_rmse_mm": _rms(raw[sel]), "per_drive_coverage_90": _mean(raw_in[sel])}
        by_limit = {}
        for w in limits:
            at = truth[f"limit_{w:g}"].loc[tyre].to_numpy()
            med, lo, hi = (tracked[c].to_numpy() for c in limit_columns(w))
            left = at - x
            ok = sel & (left > 0)
            rel = (med - at)[ok] / left[ok] * 100
            entry = {"forecast_error_km": _rms((med - at)[ok]), "forecast_error_pct": _rms(rel),
                     "forecast_bias_pct": _mean(rel), "forecast_coverage_90": _mean(((lo <= at) & (at <= hi))[ok]),
                     "km_left_mean": _mean(left[ok]), "oracle_forecast_error_pct": None}
            if rate is not None:  # the current true rate extrapolated from the true depth
                oracle = (true_d[ok] - (config.new_depth_mm - w)) / rate[ok] * 1000
                entry["oracle_forecast_error_pct"] = _rms((oracle - left[ok]) / left[ok] * 100)
            by_limit[f"{w:g}"] = entry
        m.update({k: v for k, v in by_limit[f"{limits[0]:g}"].items() if k != "km_left_mean"})
        m["by_limit"] = by_limit
        out[f"{f:g}"] = m
    return out


def installation_summary(tracked: pd.DataFrame, est: pd.DataFrame, counts=(1, 2, 4, 8, 16, 32)) -> dict:
    """How the installation drives pin the offset: after n drives, the median over tyres of the
    offset's posterior standard deviation [mm] and of the odometer [km]."""
    k = est.groupby("tyre_id").cumcount().to_numpy() + 1
    out = {}
    for n in counts:
        sel = k == n
        if sel.any():
            out[str(n)] = {"offset_std_mm": float(np.median(tracked["offset_std_mm"].to_numpy()[sel])),
                           "odometer_km": float(np.median(est["odometer_km"].to_numpy()[sel]))}
    return out


def split_tyres(tyres, fraction: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """(calibration, evaluation) tyres: a seeded share ``fraction`` (at least 3, leaving at least 1)."""
    tyres = np.unique(np.asarray(tyres))
    n = min(max(3, int(round(fraction * len(tyres)))), len(tyres) - 1)
    if n < 3:
        raise ConfigError(f"a life evaluation needs at least 4 tyres (3 calibrate the tracker), got {len(tyres)}")
    calib = np.sort(np.random.default_rng(seed).choice(tyres, n, replace=False))
    return calib, np.setdiff1d(tyres, calib)


def evaluate_life(est: pd.DataFrame, truth: pd.DataFrame, config: TrackerConfig, window: float = 0.05,
                  calibration_fraction: float = 0.5, seed: int = 0) -> dict:
    """Calibrate the tracker's error model on a seeded share of the tyres (their true depths),
    track the others with and without the installation calibration; return the report's ``life``
    section (without the dataset fields), the tracked frames (``tracked``, ``uninstalled``, rows
    of the evaluated drives ``est``) and the calibrated ``config``."""
    calib, evaluated = split_tyres(est["tyre_id"], calibration_fraction, seed)
    cal = est[est["tyre_id"].isin(calib)]
    config = config.calibrated(cal, cal["true_tread_depth_mm"].to_numpy())
    est = est[est["tyre_id"].isin(evaluated)].reset_index(drop=True)
    tracker = TyreTracker(config)
    tracked, _ = tracker.track(est, installation=True)
    free, _ = tracker.track(est, installation=False)
    life_km = truth.iloc[:, 0].loc[evaluated]
    section = {"n_tyres": int(len(evaluated)), "n_drives": int(len(est)), "window": window,
               "limits_wear_mm": list(config.limits_wear_mm), "new_depth_mm": config.new_depth_mm,
               "tyre_std_mm": config.tyre_std_mm,
               "by_life_fraction": score(tracked, est, truth, config, window),
               "without_installation": score(free, est, truth, config, window),
               "installation": installation_summary(tracked, est),
               "calibration": {"n_tyres": int(len(calib)), "n_drives": int(len(cal)), "tyres": calib.tolist(),
                               **{k: getattr(config, k) for k in ("offset_mean_mm", "offset_std_mm", "slope_mean",
                                                                  "slope_std", "offset_slope_corr", "drive_std_mm")}},
               "life_km": {"min": float(life_km.min()), "median": float(life_km.median()), "max": float(life_km.max())}}
    return {"section": section, "tracked": tracked, "uninstalled": free, "est": est, "config": config}


def run_life_evaluation(lcfg, drive_dir, out_dir, fit_path, seed: int = 0) -> dict:
    """The life step of ``scripts/evaluate.py`` (see module doc); returns the report's ``life`` section.

    ``lcfg`` is the ``life`` config section (``path``, ``window``, ``calibration_fraction``,
    ``n_plot_tyres``, ``tracker``);
    ``drive_dir`` holds the drive estimator (``fusion.json``, ``mean_pool.pt``), ``fit_path`` its
    fitting dataset."""
    from ..dataset.reader import open_dataset
    from .life_report import life_figures

    ds = open_dataset(lcfg.path)
    if ds.layout != "life":
        raise ConfigError(f"life.path={lcfg.path!r} has layout {ds.layout!r}; make a life dataset with "
                         "scripts/generate.py --config-name generate_life")
    fit = open_dataset(fit_path)
    check_disjoint_tyres(ds.labels, fit.labels, lcfg.path, fit_path)
    new_depth = float(fit.manifest["tire_parameters"]["l"]) * 1e3
    if abs(new_depth - float(ds.manifest["life"]["new_tread_depth_mm"])) > 1e-9:
        life_new = ds.manifest["life"]["new_tread_depth_mm"]
        raise ConfigError(f"life.path={lcfg.path!r}: its tyre's new depth {life_new:g} mm "
                         f"is not the drive model's ({new_depth:g} mm)")
    drive = load_drive_estimator(drive_dir)
    fallback = None if drive["name"] == "fusion" else float(drive["fusion"].tyre_std_mm)  # drives out of range
    config = TrackerConfig(new_depth_mm=new_depth, tyre_std_mm=drive["tyre_std_mm"], fallback_tyre_std_mm=fallback,
                           **_tracker_keys(lcfg.tracker))
    est = drive_estimates(ds, drive["net"], drive)
    truth = life_truth(ds.manifest, config.limits_wear_mm)
    res = evaluate_life(est, truth, config, float(lcfg.window), float(lcfg.calibration_fraction), seed)
    config, est = res["config"], res["est"]
    TyreTracker(config).save(Path(drive_dir) / "tracker.json", source={
        "life_dataset": str(Path(lcfg.path).resolve()), "drive_estimator": drive["name"],
        "drive_dir": str(Path(drive_dir).resolve()),
        "scored_tyres": [int(t) for t in np.unique(est["tyre_id"])]}, life_metrics={
        k: {f: {m: v[m] for m in ("tread_depth_rmse_mm", "coverage_90", "forecast_error_pct")} for f, v in
            res["section"][k].items()} for k in ("by_life_fraction", "without_installation")})
    out = Path(out_dir) / "life"
    frame = pd.concat([est.add_prefix("estimate_"), res["tracked"].add_prefix("tracked_"),
                       res["uninstalled"].add_prefix("uninstalled_")], axis=1)
    out.mkdir(parents=True, exist_ok=True)
    with atomic_write(out / "per_drive.parquet") as tmp:
        frame.to_parquet(tmp, index=False)
    figures = life_figures(est, res["tracked"], res["uninstalled"], truth, config, Path(out_dir),
                           n_tyres=int(lcfg.n_plot_tyres))
    return {**res["section"], "dataset": str(Path(lcfg.path).resolve()), "estimator": drive["name"],
            "fit_dataset": str(Path(fit_path).resolve()), "tracker": config.as_dict(),
            "figures": [p.name for p in figures]}


def _tracker_keys(section) -> dict:
    from ..config import to_container

    plain = to_container(section) if not isinstance(section, dict) else dict(section)
    return {k: tuple(v) if isinstance(v, list) else v for k, v in plain.items()}


def _rms(v) -> float | None:
    v = np.asarray(v, float)
    return float(np.sqrt(np.mean(v**2))) if v.size else None


def _mean(v) -> float | None:
    v = np.asarray(v, float)
    return float(np.mean(v)) if v.size else None
