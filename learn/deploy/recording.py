"""Predictions on gauge recordings: segment each signal (:mod:`learn.signal`), then run the model.

``scripts/predict.py model=... input=REC`` with REC a ``.npz`` recording (``signal``,
``sample_rate_Hz``, ``pressure_kPa``, optional ``speed_kmh`` channel and ``drive_id``) or a drive
dataset made with ``stream`` (one recording per drive):

- the drive model (``drive.onnx``): one row per recording with the columns of
  :func:`learn.deploy.drive_runtime.predict_drives` plus ``n_revolutions_found`` and
  ``n_revolutions_used`` (and ``true_tread_depth_mm`` for a stream dataset);
- a per-trace model (``cnn.onnx``, ``.pt2``, ``.skops``): one row per revolution found, its
  passage time, speed, whether it was used and why not, and the predictions of the used ones.

A bad ``.npz`` recording is refused (:class:`learn.signal.RecordingError`, one line). In a stream
dataset a drive without a usable revolution (e.g. standing still throughout) gets a row without
an estimate and a warning; only a dataset without any usable drive is refused.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from ..signal import FrontEndSettings, RecordingError, open_recordings, segment
from .inputs import validate_inputs

__all__ = ["predict_recordings", "FOUND_COLUMNS"]

#: Columns added to the drive model's per-drive output.
FOUND_COLUMNS = ("n_revolutions_found", "n_revolutions_used")
#: A speed channel reading more than this factor above or below its passages' speed is warned about: a
#: rolling radius off by 25 % is another tyre size (``rolling_radius_m``), a unit slip is 1.6-3.6x or 0.
SPEED_CHANNEL_TOLERANCE = 1.25


def _model_angles(path) -> int:
    import onnxruntime as ort

    sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    return int(next(i.shape[1] for i in sess.get_inputs() if i.name == "strain"))


def predict_recordings(model_path, input_path, settings: FrontEndSettings | None = None, min_angles: int = 256,
                       allow_missing_card: bool = False, warn=print) -> pd.DataFrame:
    """Segment every recording of ``input_path`` and predict (module doc); ``warn`` gets warning lines."""
    from .drive_runtime import is_drive_model, predict_drives, range_warning

    drive = is_drive_model(model_path)
    if drive:
        k, model = _model_angles(model_path), None
    else:
        from .runtime import load_model

        model = load_model(model_path, allow_missing_card=allow_missing_card)
        k = model.n_angles
    recordings = open_recordings(input_path)
    frames, failures, stats = [], [], []
    for rec in recordings:
        try:
            seg = segment(rec, k, settings)
        except RecordingError as err:
            if len(recordings) == 1 or not Path(input_path).is_dir():
                raise
            failures.append(str(err))
            warn(f"warning: {err}; no estimate for drive {rec.drive_id}")
            frames.append(pd.DataFrame({"drive_id": [rec.drive_id], "n_revolutions_found": [0],
                                        "n_revolutions_used": [0]}))
            continue
        used = seg.revolutions[seg.revolutions["used"]]
        ratio = seg.report["speed_channel_ratio"]
        if ratio is not None and not 1 / SPEED_CHANNEL_TOLERANCE <= ratio <= SPEED_CHANNEL_TOLERANCE:
            warn(f"warning: {rec.source}: its speed_kmh channel reads {ratio:.3g} x the speed of its contact passages "
                 f"(2 pi x rolling_radius_m = {(settings or FrontEndSettings()).rolling_radius_m:g} m per period; "
                 "m/s would read 0.278 x, mph 0.621 x): check its unit, or leave the channel out; the estimates "
                 "use the channel's speed")
        inputs = validate_inputs({"strain": seg.traces.astype(np.float64),
                                  "pressure_kPa": np.full(len(used), rec.pressure_kPa),
                                  "speed_kmh": used["speed_kmh"].to_numpy()}, source=rec.source)
        if drive:
            frame = predict_drives(model_path, inputs, np.full(len(used), rec.drive_id), min_angles, warn=None)
            stats.append(frame.attrs["range_stats"])
            frame["n_revolutions_found"] = seg.report["n_revolutions_found"]
            frame["n_revolutions_used"] = seg.report["n_revolutions_used"]
        else:
            frame = _per_revolution(model, rec, seg, inputs, min_angles)
        if rec.truth is not None and len(rec.truth):
            frame["true_tread_depth_mm"] = float(rec.truth["tread_depth_mm"].iloc[0])
        frames.append(frame)
    if len(failures) == len(recordings):
        raise RecordingError(f"input={str(input_path)!r}: no recording has a usable revolution ({failures[0]})")
    out = pd.concat(frames, ignore_index=True)
    if drive and stats:  # one warning line for all drives outside the training ranges
        message = range_warning(out.dropna(subset=["out_of_training_range"]).reset_index(drop=True), _sum(stats))
        if message:
            warn(message)
    return out


def _sum(stats: list) -> dict:
    """The range counts of several :func:`learn.deploy.inputs.range_stats` (one per recording) as one."""
    total = {"n": sum(s["n"] for s in stats), "ranges": stats[0]["ranges"]}
    for s in stats:
        for key, v in s.items():
            if isinstance(v, dict) and "n_out" in v:
                t = total.setdefault(key, {"n_out": 0, "min": np.inf, "max": -np.inf})
                t["n_out"] += v["n_out"]
                t["min"], t["max"] = min(t["min"], v["min"]), max(t["max"], v["max"])
    return total


def _per_revolution(model, rec, seg, inputs, min_angles) -> pd.DataFrame:
    from .runtime import predict_frame

    pred = predict_frame(model, inputs, min_angles, warn=False)
    table = seg.revolutions.reset_index(drop=True)
    out = pd.DataFrame({"drive_id": rec.drive_id, "revolution": table["revolution"],
                        "passage_time_s": table["passage_time_s"], "speed_kmh": table["speed_kmh"],
                        "pressure_kPa": rec.pressure_kPa, "used": table["used"], "reason": table["reason"]})
    rows = np.flatnonzero(table["used"].to_numpy())
    for name in pred.columns:
        if name in ("trace", "pressure_kPa", "speed_kmh"):
            continue
        column = pd.Series([np.nan] * len(out), dtype=pred[name].dtype if pred[name].dtype.kind in "fc" else object)
        column.iloc[rows] = pred[name].to_numpy()
        out[name] = column
    return out
