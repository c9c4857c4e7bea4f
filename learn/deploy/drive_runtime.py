"""Running the exported drive model: one tread-depth estimate and 90 % interval per drive.

``drive.onnx`` (:func:`learn.deploy.export.export_drive_onnx`) takes all traces of one drive;
the input file gives each trace its ``drive_id`` (an ``.npz`` array or a CSV / Parquet column).
Torch-free: onnxruntime only.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from .inputs import resample_traces
from .sources import PredictInputError

__all__ = ["DRIVE_COLUMNS", "is_drive_model", "read_drive_ids", "predict_drives"]

#: Columns of the per-drive output, in order.
DRIVE_COLUMNS = ("drive_id", "tread_depth_mm", "tread_depth_lo_mm", "tread_depth_hi_mm", "n_traces",
                 "tread_depth_std_mm")
_Z90 = 1.6448536269514722


def is_drive_model(path) -> bool:
    """True for an ONNX graph with the drive model's outputs (tread depth and its std only)."""
    path = Path(path)
    if path.suffix != ".onnx" or not path.is_file():
        return False
    import onnxruntime as ort

    sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    return tuple(o.name for o in sess.get_outputs()) == ("tread_depth_mm", "tread_depth_std_mm")


def read_drive_ids(path, n_traces: int) -> np.ndarray:
    """The ``drive_id`` of each trace of an input file; PredictInputError when absent or wrong."""
    path = Path(path)
    if path.suffix == ".npz":
        with np.load(path, allow_pickle=False) as z:
            ids = z["drive_id"] if "drive_id" in z.files else None
    else:
        frame = pd.read_csv(path) if path.suffix == ".csv" else pd.read_parquet(path)
        ids = frame["drive_id"].to_numpy() if "drive_id" in frame.columns else None
    if ids is None:
        raise PredictInputError(f"input={str(path)!r}: a drive model needs a 'drive_id' per trace "
                                "(an .npz array or a table column)")
    ids = np.asarray(ids)
    if ids.shape != (n_traces,):
        raise PredictInputError(f"drive_id must have shape ({n_traces},) (one per trace), got {ids.shape}")
    return ids


def predict_drives(path, inputs: dict, drive_ids, min_angles: int = 256) -> pd.DataFrame:
    """One row per drive (:data:`DRIVE_COLUMNS`) from validated inputs and each trace's drive id."""
    import onnxruntime as ort

    sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    k = next(i.shape[1] for i in sess.get_inputs() if i.name == "strain")
    strain = resample_traces(inputs["strain"], int(k), inputs.get("phi_rad"), min_angles).astype(np.float32)
    rows = []
    ids = np.asarray(drive_ids)
    for d in pd.unique(ids):
        sel = ids == d
        m, s = sess.run(None, {"strain": strain[sel],
                               "pressure_kPa": inputs["pressure_kPa"][sel].astype(np.float32),
                               "speed_kmh": inputs["speed_kmh"][sel].astype(np.float32)})
        m, s = float(m[0]), float(s[0])
        rows.append((d, m, m - _Z90 * s, m + _Z90 * s, int(sel.sum()), s))
    return pd.DataFrame(rows, columns=list(DRIVE_COLUMNS))
