"""Tracking tyres with the exported drive model and tracker: one row per drive, resumable.

``scripts/predict.py model=drive.onnx tracker=tracker.json input=X output=Y.csv`` reads, per
trace, the drive inputs (``strain``, ``pressure_kPa``, ``speed_kmh``, ``drive_id``) plus
``tyre_id`` and ``odometer_km`` [km] (optional ``installed_depth_mm``: the depth at the tyre's
first drive when it is not new), estimates each drive with ``drive.onnx``
(:func:`learn.deploy.drive_runtime.predict_drives`) and tracks each tyre with the tracker
(:class:`learn.models.tracker.TyreTracker`). ``state_in`` resumes tyres from a saved state,
``state_out`` saves the state after the last drive of every tyre: the drives of a later file
then give the same rows as one pass over both. Tyres are keyed by their id's text (an integral number
as the integer's: :func:`learn.deploy.drive_runtime.id_text`); a resumed tyre's last drive fed again is
refused, and an input tyre not in ``state_in`` is tracked as new with a warning. Torch-free: onnxruntime
and numpy only.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from ..models.tracker import TyreTracker, limit_columns
from .drive_runtime import ID_DTYPES, _stderr, check_ids, id_text, predict_drives
from .sources import PredictInputError, read_columns

__all__ = ["LIFE_COLUMNS", "read_life_columns", "per_drive_inputs", "predict_life"]

#: The first columns of the output, in order (then the forecast odometer per limit, the drive estimate).
LIFE_COLUMNS = ("tyre_id", "drive_id", "odometer_km", "tread_depth_mm", "tread_depth_lo_mm", "tread_depth_hi_mm",
                "wear_rate_mm_per_1000km")


def read_life_columns(path, n_traces: int) -> dict:
    """``tyre_id``, ``odometer_km`` (required) and ``installed_depth_mm`` (optional, NaN = new) per trace."""
    path = Path(path)
    cols = read_columns(path, {"tyre_id": ID_DTYPES, "odometer_km": "numbers [km] (numpy dtype int or float)",
                               "installed_depth_mm": "numbers [mm] (numpy dtype float, NaN for a new tyre)"})
    for k in ("tyre_id", "odometer_km"):
        if k not in cols:
            raise PredictInputError(f"input={str(path)!r}: tracking needs a {k!r} per trace (an .npz array or a "
                                    "table column) besides drive_id")
    out = {"tyre_id": check_ids("tyre_id", cols.pop("tyre_id"), n_traces)}
    for k, v in cols.items():
        v = np.asarray(v)
        if v.shape != (n_traces,):
            raise PredictInputError(f"{k} must have shape ({n_traces},) (one per trace), got {v.shape}")
        out[k] = v
    for k in ("odometer_km", "installed_depth_mm"):
        if k in out:
            if out[k].dtype.kind not in "fiu":
                raise PredictInputError(f"{k} must be numeric, got dtype {out[k].dtype}")
            out[k] = out[k].astype(float)
    odo = out["odometer_km"]
    if not np.all(np.isfinite(odo)) or odo.min() < 0:
        raise PredictInputError(f"odometer_km must be finite and >= 0 km, got values in [{np.nanmin(odo):g}, "
                                f"{np.nanmax(odo):g}]")
    return out  # installed_depth_mm is checked against the tracker's new depth (predict_life)


def per_drive_inputs(drive_ids, columns: dict) -> pd.DataFrame:
    """Per drive (first appearance order): ``drive_id``, ``tyre_id``, ``odometer_km`` (the smallest
    of its traces) and ``installed_depth_mm`` (first finite, else NaN); a drive with two tyres is refused."""
    frame = pd.DataFrame({"drive_id": np.asarray(drive_ids), "tyre_id": columns["tyre_id"],
                          "odometer_km": columns["odometer_km"],
                          "installed_depth_mm": columns.get("installed_depth_mm", np.full(len(drive_ids), np.nan))})
    g = frame.groupby("drive_id", sort=False)
    tyres = g["tyre_id"].nunique()
    if (tyres > 1).any():
        raise PredictInputError(f"drive {tyres.index[tyres > 1][0]!r} has traces of {int(tyres.max())} tyres; "
                                "a drive belongs to one tyre")
    return pd.DataFrame({"drive_id": g["drive_id"].first().to_numpy(), "tyre_id": g["tyre_id"].first().to_numpy(),
                         "odometer_km": g["odometer_km"].min().to_numpy(),
                         "installed_depth_mm": g["installed_depth_mm"].first().to_numpy()})


def _check_resumed(drives: pd.DataFrame, states: dict, state_in, warn) -> None:
    """Refuse a resumed tyre's last drive fed again (it would be fused twice); warn of tyres new to ``state_in``."""
    for d, t, x in zip(id_text(drives["drive_id"].to_numpy()), drives["tyre_id"], drives["odometer_km"]):
        st = states.get(t)
        if st is not None and st.last_drive_id == d:
            raise PredictInputError(f"drive {d} of tyre {t} (at {x:g} km) is already tracked in "
                                    f"state_in={str(state_in)!r} (its last drive, at {st.odometer_km:g} km); "
                                    "give only the drives after it")
    new = [t for t in pd.unique(drives["tyre_id"]) if t not in states]
    if new:
        warn(f"warning: {len(new)} tyre(s) of the input are not in state_in={str(state_in)!r} and are tracked as "
             f"new: {', '.join(new[:5])}{' ...' if len(new) > 5 else ''} (its tyres: "
             f"{', '.join(list(states)[:5]) or 'none'}{' ...' if len(states) > 5 else ''})")


def predict_life(model_path, tracker_path, inputs: dict, drive_ids, columns: dict, min_angles: int = 256,
                 state_in=None, warn=_stderr) -> tuple[pd.DataFrame, dict]:
    """One row per drive (:data:`LIFE_COLUMNS`, the forecast odometer at each limit with its 90 %
    interval, the drive estimate, ``out_of_training_range``) and the tyres' states after their last drive.
    ``warn`` gets the ``warning:`` lines."""
    tracker = TyreTracker.load(tracker_path)
    new_depth = tracker.config.new_depth_mm
    inst = columns.get("installed_depth_mm")
    if inst is not None and np.any(np.isfinite(inst) & ((inst <= 0) | (inst > new_depth))):
        raise PredictInputError(f"installed_depth_mm must be a depth in (0, {new_depth:g}] mm (the tracker's new tread "
                                f"depth), or NaN for a new tyre; got {np.nanmin(inst):g} .. {np.nanmax(inst):g} mm")
    states = TyreTracker.load_states(state_in) if state_in else {}
    columns = {**columns, "tyre_id": id_text(columns["tyre_id"])}  # the states' keys
    drives = per_drive_inputs(drive_ids, columns)
    if state_in:
        _check_resumed(drives, states, state_in, warn)
    est = predict_drives(model_path, inputs, drive_ids, min_angles, warn=warn).set_index("drive_id")
    drives["tread_depth_mm"] = est.loc[drives["drive_id"], "gaussian_mean_mm"].to_numpy()  # before the range
    drives["tread_depth_std_mm"] = est.loc[drives["drive_id"], "tread_depth_std_mm"].to_numpy()
    drives["estimator"] = est.loc[drives["drive_id"], "estimator"].to_numpy()  # who answered: its tau
    try:
        tracked, states = tracker.track(drives, states)
    except ValueError as err:  # a drive before a resumed tyre's last one
        raise PredictInputError(str(err)) from None
    out = tracked[[*LIFE_COLUMNS, "tread_depth_std_mm", "wear_rate_std_mm_per_1000km",
                   *[c for w in tracker.config.limits_wear_mm for c in limit_columns(w)]]].copy()
    out["drive_tread_depth_mm"] = drives["tread_depth_mm"].to_numpy()
    out["drive_tread_depth_std_mm"] = drives["tread_depth_std_mm"].to_numpy()
    out["n_traces"] = est.loc[drives["drive_id"], "n_traces"].to_numpy()
    out["out_of_training_range"] = est.loc[drives["drive_id"], "out_of_training_range"].to_numpy()
    order = np.lexsort((out["odometer_km"].to_numpy(), out["tyre_id"].astype(str).to_numpy()))
    out = out.iloc[order].reset_index(drop=True)
    for t, d in out.groupby("tyre_id", sort=False)["drive_id"].last().items():  # refused if fed again
        states[t].last_drive_id = str(id_text([d])[0])
    return out, states
