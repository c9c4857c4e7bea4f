"""Stream evaluation: the front end against the truth, and drive estimates from streams against ideal traces.

:func:`evaluate_streams` takes a drive dataset made with ``stream=true`` (``drives.stream_path``),
the per-trace CNN and the fitted drive estimators (:func:`learn.experiment.drives.fit_drive_estimators`):

1. segments every drive's stream (:func:`learn.signal.segment`, the front end as a user runs it:
   speed from the passages, no speed channel) and matches the passages with the true ones
   (:func:`learn.signal.match_passages`): precision, recall, timing error [deg] against the stream's
   reference (``reference_time_s``: where the dataset's recorded revolutions have phi = 0) and against
   the contact centre;
2. on the drives of tyres at the held-out levels, estimates each drive's tread depth from its
   segmented revolutions in the first ``duration_s`` and, with the same CNN and estimator, from
   the dataset's own recorded revolutions of the same drives over the same time (the ideal
   traces: the per-trace sensor model, referenced by its ``sensor.trigger``), and compares: RMSE and
   90 % coverage of both against the truth, and the RMSE between the two estimates; diagnostics
   (``by_estimator``): the segmented revolutions moved onto the true reference, those nearest the
   ideal traces' times (the same operating points), and those with the ideal traces' true speed;
3. reports the front end's throughput over all streams (seconds of signal per second of
   processing, one process; a figure of the run, not a benchmark).

The returned dict is the report's ``drives.streams``.
"""

from __future__ import annotations

import time
from types import SimpleNamespace

import numpy as np
import pandas as pd

from ..dataset.reader import open_streams
from ..signal import FrontEndSettings, match_passages, open_recordings, segment
from .drives import ESTIMATORS, DriveOutputs, load_drive_estimators
from .metrics import drive_metrics
from .report import STREAM_KEYS
from .splits import wear_levels_mm

__all__ = ["evaluate_streams", "load_fitted", "shift_traces", "STREAM_KEYS"]



def load_fitted(drive_dir) -> dict:
    """The drive estimators a finished evaluation saved (:func:`learn.experiment.drives.load_drive_estimators`)."""
    return load_drive_estimators(drive_dir)


def _estimate(net, fitted: dict, strain, pressure, speed, drive, truth: pd.Series) -> dict:
    """Per-drive physical estimates of every estimator from traces (arrays), with the truth."""
    drive = np.asarray(drive)
    arrays = SimpleNamespace(strain=np.asarray(strain, np.float32), labels=pd.DataFrame({
        "pressure_kPa": pressure, "speed_kmh": speed, "drive_id": drive,
        "tread_depth_mm": truth.loc[drive].to_numpy()}))
    rows = np.arange(len(drive))
    out = DriveOutputs(net, arrays, rows, fitted["new_depth_mm"])
    return {name: out.estimate(name, fitted, rows) for name in ESTIMATORS}


def shift_traces(traces: np.ndarray, deg) -> np.ndarray:
    """Traces delayed by ``deg`` [deg] each (exact Fourier shift of the periodic revolution)."""
    X = np.fft.rfft(np.asarray(traces, np.float64), axis=1)
    X *= np.exp(-1j * np.outer(np.radians(np.asarray(deg, float)), np.arange(X.shape[1])))
    return np.fft.irfft(X, n=traces.shape[1], axis=1)


def _nearest(drive, t, ideal_drive, ideal_t, within_s: float = 0.5):
    """For each ideal trace (drive, time [s]) the segmented revolution of its drive nearest in time, if within
    ``within_s``: (indices into the segmented arrays, indices of those ideal traces)."""
    near, which = [], []
    for d in np.unique(ideal_drive):
        mine = np.flatnonzero(drive == d)
        if mine.size == 0:
            continue
        mine = mine[np.argsort(t[mine])]
        j = np.flatnonzero(ideal_drive == d)
        k = np.clip(np.searchsorted(t[mine], ideal_t[j]), 1, max(mine.size - 1, 1))
        k = np.where(np.abs(t[mine][k - 1] - ideal_t[j]) <= np.abs(t[mine][np.minimum(k, mine.size - 1)] - ideal_t[j]),
                     k - 1, np.minimum(k, mine.size - 1))
        ok = np.abs(t[mine][k] - ideal_t[j]) <= within_s
        near.append(mine[k[ok]])
        which.append(j[ok])
    return (np.concatenate(near), np.concatenate(which)) if near else (np.empty(0, int), np.empty(0, int))


def _compare(a: pd.DataFrame, b: pd.DataFrame) -> float:
    both = a.merge(b, on="drive_id", suffixes=("", "_b"))
    return float(np.sqrt(np.mean((both["tread_depth_mm"] - both["tread_depth_mm_b"]) ** 2)))


def evaluate_streams(path, net, fitted: dict, heldout_levels_mm: dict, *, duration_s: float = 600.0,
                     settings: FrontEndSettings | None = None) -> dict:
    """The report's ``drives.streams`` (module doc)."""
    streams = open_streams(path)
    ds, held = streams.dataset, sorted({float(x) for v in heldout_levels_mm.values() for x in v})
    events = dict(tuple(streams.events.groupby("drive_id")))
    totals = {k: 0 for k in ("n_visible", "n_recalled", "n_detected", "n_matched", "lost_to_dropouts")}
    errors, centre, dropped, parts = [], [], {}, []
    wall = signal_s = 0.0
    for rec in open_recordings(path):
        t0 = time.perf_counter()
        seg = segment(rec, net.n_angles, settings)
        wall += time.perf_counter() - t0
        signal_s += rec.n_samples / rec.sample_rate_Hz
        r = seg.revolutions
        m = match_passages(r["passage_time_s"], rec.truth, events.get(rec.drive_id), rec.sample_rate_Hz,
                           r["timed"], (settings or FrontEndSettings()).max_period_s)
        for k in totals:
            totals[k] += m[k]
        errors.append(m["errors_deg"])
        centre.append(match_passages(r["passage_time_s"], rec.truth, events.get(rec.drive_id), rec.sample_rate_Hz,
                                     r["timed"], (settings or FrontEndSettings()).max_period_s,
                                     reference="passage_time_s")["errors_deg"])
        for k, v in seg.report["dropped"].items():
            dropped[k] = dropped.get(k, 0) + v
        if np.isin(wear_levels_mm(rec.truth["wear_mm"].to_numpy()[:1]), np.round(held, 3)).all():
            used = r["used"].to_numpy()
            keep = r.loc[used, "passage_time_s"].to_numpy() < duration_s
            err = m["detection_error_deg"][used][keep]
            parts.append((seg.traces[keep], r.loc[used, "speed_kmh"].to_numpy()[keep],
                          np.full(keep.sum(), rec.pressure_kPa), np.full(keep.sum(), rec.drive_id),
                          np.nan_to_num(err), r.loc[used, "passage_time_s"].to_numpy()[keep]))
    err = np.concatenate(errors) if errors else np.empty(0)
    off = np.concatenate(centre) if centre else np.empty(0)
    out = {"detection_precision": totals["n_matched"] / max(totals["n_detected"], 1),
           "detection_recall": totals["n_recalled"] / max(totals["n_visible"], 1),
           "timing_error_deg_rms": float(np.sqrt(np.mean(err**2))) if err.size else float("nan"),
           "timing_bias_deg": float(err.mean()) if err.size else float("nan"),
           "timing_error_vs_contact_centre_deg_rms": float(np.sqrt(np.mean(off**2))) if off.size else float("nan"),
           "timing_bias_vs_contact_centre_deg": float(off.mean()) if off.size else float("nan"),
           "trigger": streams.dataset.manifest["config"]["sensor"].get("trigger", "contact"),
           "realtime_factor": signal_s / wall if wall else float("nan"),
           "n_streams": int(len(errors)), "signal_s": signal_s, **totals, "dropped": dropped,
           "dataset": str(ds.path), "duration_s": duration_s}
    if not parts:
        raise ValueError(f"{ds.path} has no stream of a tyre at the held-out levels {held} mm")
    strain, speed, pressure, drive, err, at = (np.concatenate(x) for x in zip(*parts, strict=True))
    truth = streams.revolutions.groupby("drive_id")["tread_depth_mm"].first()
    lab = ds.labels
    rows = np.flatnonzero(lab["drive_id"].isin(np.unique(drive)).to_numpy() & (lab["time_s"].to_numpy() < duration_s))
    near, ideal_row = _nearest(drive, at, lab["drive_id"].to_numpy()[rows], lab["time_s"].to_numpy()[rows])
    variants = {
        "streams": _estimate(net, fitted, strain, pressure, speed, drive, truth),
        # the same cut revolutions moved onto the true reference (reference_time_s: the dataset's phi = 0):
        # what the cut costs besides the reference
        "streams_true_reference": _estimate(net, fitted, shift_traces(strain, err), pressure, speed, drive, truth),
        # the segmented revolutions nearest the ideal traces' times (the same operating points, one per
        # recorded revolution): what the revolution set costs; then with the ideal traces' true speed as the
        # CNN's input (the streams' comes from the passages): what the speed source costs
        "streams_at_ideal_times": _estimate(net, fitted, strain[near], pressure[near], speed[near], drive[near],
                                            truth),
        "streams_at_ideal_times_true_speed": _estimate(net, fitted, strain[near], pressure[near],
                                                       lab["speed_kmh"].to_numpy()[rows][ideal_row], drive[near],
                                                       truth),
        "ideal": _estimate(net, fitted, ds.strain[rows], lab["pressure_kPa"].to_numpy()[rows],
                           lab["speed_kmh"].to_numpy()[rows], lab["drive_id"].to_numpy()[rows], truth)}
    best = fitted["estimator"]
    by = {name: {v: {**{k: drive_metrics(f[name])[k] for k in ("tread_depth_rmse_mm", "coverage_90")},
                     **({"rmse_vs_ideal_mm": _compare(f[name], variants["ideal"][name])} if v != "ideal" else {})}
                 for v, f in variants.items()} for name in ESTIMATORS}
    head = by[best]["streams"]
    out.update({"tread_depth_rmse_mm": head["tread_depth_rmse_mm"], "coverage_90": head["coverage_90"],
                "rmse_vs_ideal_mm": head["rmse_vs_ideal_mm"], "estimator": best, "by_estimator": by,
                "n_drives": int(len(np.unique(drive))),
                "revolutions_per_drive": float(len(drive) / len(np.unique(drive))),
                "ideal_revolutions_per_drive": float(len(rows) / len(np.unique(drive)))})
    return out
