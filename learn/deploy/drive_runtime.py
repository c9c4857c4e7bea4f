"""Running the exported drive model: one tread-depth estimate and 90 % interval per drive.

``drive.onnx`` (:func:`learn.deploy.export.export_drive_onnx`) takes all traces of one drive;
the input file gives each trace its ``drive_id`` (an ``.npz`` array or a CSV / Parquet column).
The graph returns a Gaussian (mean, standard deviation) and ``in_range``; the runtime puts it on
the tyre's physical range (:func:`learn.models.drive.physical_interval`, the new depth from the
model's card: the mean clipped to the range and the shortest 90 % interval within it), so the
reported depth and both interval ends always lie within 0 .. new depth.
``estimator`` names who answered: the card's estimator, or ``fusion`` where the drive lay outside
its fitted envelope (``in_range`` false); ``gaussian_mean_mm`` and ``tread_depth_std_mm`` are the
graph's own Gaussian (what a tracker fuses: :mod:`learn.deploy.life_runtime`). Torch-free:
onnxruntime only.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pandas as pd

from ..models.drive import physical_interval
from .card import card_path, read_card
from .inputs import resample_traces
from .sources import PredictInputError, read_columns

__all__ = ["DRIVE_COLUMNS", "ID_DTYPES", "is_drive_model", "check_ids", "read_drive_ids", "predict_drives"]

#: Columns of the per-drive output, in order.
DRIVE_COLUMNS = ("drive_id", "tread_depth_mm", "tread_depth_lo_mm", "tread_depth_hi_mm", "n_traces",
                 "tread_depth_std_mm", "estimator", "in_range", "gaussian_mean_mm")
#: What an id array (``drive_id``, ``tyre_id``) must hold.
ID_DTYPES = "integers, floats or strings (numpy dtype int, float or str)"


def is_drive_model(path) -> bool:
    """True for an ONNX graph with the drive model's outputs (tread depth and its std first)."""
    path = Path(path)
    if path.suffix != ".onnx" or not path.is_file():
        return False
    import onnxruntime as ort

    try:  # the first reader of the model: a broken file is the user's, named like load_model does
        sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    except Exception as exc:  # onnxruntime raises its own types (InvalidProtobuf, Fail, ...)
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
        raise PredictInputError(f"model={str(path)!r} could not be loaded as .onnx: {type(exc).__name__}: "
                                f"{first}") from None
    return tuple(o.name for o in sess.get_outputs())[:2] == ("tread_depth_mm", "tread_depth_std_mm")


def check_ids(key: str, ids, n_traces: int) -> np.ndarray:
    """Refuse an id array of another shape or dtype, or with a missing (NaN, inf) id: its traces would
    match no drive (NaN != NaN) and be dropped silently."""
    ids = np.asarray(ids)
    if ids.shape != (n_traces,):
        raise PredictInputError(f"{key} must have shape ({n_traces},) (one per trace), got {ids.shape}")
    if ids.dtype.kind not in "iufUSO":
        raise PredictInputError(f"{key} must hold {ID_DTYPES}, got dtype {ids.dtype}")
    bad = ~np.isfinite(ids) if ids.dtype.kind == "f" else pd.isna(ids) if ids.dtype.kind == "O" else None
    if bad is not None and bad.any():
        rows = np.flatnonzero(bad)
        raise PredictInputError(f"{key} has {len(rows)} missing or non-finite value(s) (NaN, inf) in trace(s) "
                                f"{rows[:10].tolist()}{' ...' if len(rows) > 10 else ''}; every trace needs its {key}")
    return ids


def read_drive_ids(path, n_traces: int) -> np.ndarray:
    """The ``drive_id`` of each trace of an input file; PredictInputError when absent or wrong."""
    ids = read_columns(path, {"drive_id": ID_DTYPES}).get("drive_id")
    if ids is None:
        raise PredictInputError(f"input={str(path)!r}: a drive model needs a 'drive_id' per trace "
                                "(an .npz array or a table column)")
    return check_ids("drive_id", ids, n_traces)


def _card(path) -> dict:
    card = read_card(path)
    if card is None:
        print(f"warning: {path} has no card ({card_path(path).name}): the estimates are kept >= 0 but not "
              "below the new depth, and the estimator is not named", file=sys.stderr)
    return card or {}


def predict_drives(path, inputs: dict, drive_ids, min_angles: int = 256) -> pd.DataFrame:
    """One row per drive (:data:`DRIVE_COLUMNS`) from validated inputs and each trace's drive id."""
    import onnxruntime as ort

    sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    card = _card(path)
    k = next(i.shape[1] for i in sess.get_inputs() if i.name == "strain")
    strain = resample_traces(inputs["strain"], int(k), inputs.get("phi_rad"), min_angles).astype(np.float32)
    ids = np.asarray(drive_ids)
    rows = []
    for d in pd.unique(ids):
        sel = ids == d
        out = sess.run(None, {"strain": strain[sel], "pressure_kPa": inputs["pressure_kPa"][sel].astype(np.float32),
                              "speed_kmh": inputs["speed_kmh"][sel].astype(np.float32)})
        inside = bool(out[2][0] > 0.5) if len(out) > 2 else True
        rows.append((d, float(out[0][0]), float(out[1][0]), int(sel.sum()),
                     card.get("estimator", "drive") if inside else card.get("fallback", "fusion"), inside))
    frame = pd.DataFrame(rows, columns=["drive_id", "mean", "tread_depth_std_mm", "n_traces", "estimator", "in_range"])
    new_depth = card.get("new_depth_mm", np.inf)
    est, lo, hi = physical_interval(frame["mean"], frame["tread_depth_std_mm"], new_depth)
    frame = frame.assign(tread_depth_mm=est, tread_depth_lo_mm=lo, tread_depth_hi_mm=hi, gaussian_mean_mm=frame["mean"])
    return frame[list(DRIVE_COLUMNS)]
