"""Running the exported drive model: one tread-depth estimate and 90 % interval per drive.

``drive.onnx`` (:func:`learn.deploy.export.export_drive_onnx`) takes all traces of one drive;
the input file gives each trace its ``drive_id`` (an ``.npz`` array or a CSV / Parquet column).
The graph returns a Gaussian (mean, standard deviation) and ``in_range``; the runtime puts it on
the tyre's physical range (:func:`learn.models.drive.physical_interval`, the new depth from the
model's card: the mean clipped to the range and the shortest 90 % interval within it), so the
reported depth and both interval ends always lie within 0 .. new depth.
``estimator`` names who answered: the card's estimator, or ``fusion`` where the drive lay outside
its fitted envelope (``in_range`` false); ``gaussian_mean_mm`` and ``tread_depth_std_mm`` are the
graph's own Gaussian (what a tracker fuses: :mod:`learn.deploy.life_runtime`).
``out_of_training_range`` names the inputs of any trace of the drive outside the per-trace training
ranges (:func:`learn.deploy.card.drive_training_ranges`), as the per-trace output does, and one
``warning:`` line per run sums up the flagged drives (:func:`range_warning`). Torch-free:
onnxruntime only.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pandas as pd

from ..models.drive import physical_interval
from .card import card_path, drive_training_ranges, read_card
from .inputs import range_messages, range_stats, resample_message, resample_traces
from .runtime import NO_CARD_FLAG
from .sources import PredictInputError, read_columns

__all__ = ["DRIVE_COLUMNS", "ID_DTYPES", "NO_RANGES_FLAG", "is_drive_model", "check_ids", "read_drive_ids",
           "predict_drives", "range_warning", "id_text"]

#: Columns of the per-drive output, in order.
DRIVE_COLUMNS = ("drive_id", "tread_depth_mm", "tread_depth_lo_mm", "tread_depth_hi_mm", "n_traces",
                 "tread_depth_std_mm", "estimator", "in_range", "gaussian_mean_mm", "out_of_training_range")
#: ``out_of_training_range`` of every drive of a model whose card gives no per-trace training ranges.
NO_RANGES_FLAG = "unchecked:no_training_ranges"
_ORDER = ("pressure_kPa", "speed_kmh", "strain_peak_abs")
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
    """Refuse an id array of another shape or dtype, or with a missing (NaN, inf, empty) id: its traces
    would match no drive (NaN != NaN) and be dropped silently."""
    ids = np.asarray(ids)
    if ids.shape != (n_traces,):
        raise PredictInputError(f"{key} must have shape ({n_traces},) (one per trace), got {ids.shape}")
    if ids.dtype.kind not in "iufUSO":
        raise PredictInputError(f"{key} must hold {ID_DTYPES}, got dtype {ids.dtype}")
    if ids.dtype.kind == "f":
        bad = ~np.isfinite(ids)
    else:  # a table's ids are read as the text written: '' (or blanks) is a missing id
        bad = np.array([v is None or v != v or (isinstance(v, (str, bytes)) and not v.strip())
                        for v in ids.tolist()], dtype=bool) if ids.dtype.kind in "OUS" else np.zeros(len(ids), bool)
    if bad.any():
        rows = np.flatnonzero(bad)
        raise PredictInputError(f"{key} has {len(rows)} missing or non-finite value(s) (NaN, inf, empty) in trace(s) "
                                f"{rows[:10].tolist()}{' ...' if len(rows) > 10 else ''}; every trace needs its {key}")
    return ids


def id_text(ids) -> np.ndarray:
    """Ids as text, an integral number as the integer's (2, 2.0 and np.int64(2) are all tyre "2"): what
    states are keyed by, so that a resumed run finds its tyres whatever dtype the file's ids have."""
    ids = np.asarray(ids)
    if ids.dtype.kind in "iu":
        return ids.astype(str)
    if ids.dtype.kind == "f":
        return np.array([str(int(v)) if float(v).is_integer() else repr(float(v)) for v in ids], dtype=object)
    return np.array([str(v) for v in ids], dtype=object)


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


def _stderr(message: str) -> None:
    print(message, file=sys.stderr)


def range_warning(frame: pd.DataFrame, stats: dict) -> str | None:
    """One ``warning:`` line for the drives of ``frame`` with traces outside the training ranges (None: none)."""
    flags = frame["out_of_training_range"].astype(str)
    bad = flags[(flags != "") & ~flags.str.startswith("unchecked")]
    if bad.empty:
        return None
    shown = ", ".join(str(d) for d in frame.loc[bad.index[:5], "drive_id"]) + (" ..." if len(bad) > 5 else "")
    return (f"warning: {len(bad)} of {len(frame)} drive(s) ({shown}) have traces outside the training ranges, their "
            f"estimates extrapolate: {'; '.join(range_messages(stats, stats['ranges']))}")


def predict_drives(path, inputs: dict, drive_ids, min_angles: int = 256, warn=_stderr) -> pd.DataFrame:
    """One row per drive (:data:`DRIVE_COLUMNS`) from validated inputs and each trace's drive id.

    ``warn`` gets the ``warning:`` lines (resampling, drives outside the training ranges); None: the
    caller sums them up over several calls (the range counts are in ``frame.attrs["range_stats"]``).
    """
    import onnxruntime as ort

    sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    card = _card(path)
    ranges = drive_training_ranges(path, card) if card else None
    if card and ranges is None and warn is not None:
        warn(f"warning: {path}: its card gives no per-trace training ranges (nor does a CNN card next to it): the "
             f"inputs are NOT range-checked (out_of_training_range = {NO_RANGES_FLAG})")
    k = int(next(i.shape[1] for i in sess.get_inputs() if i.name == "strain"))
    strain = resample_traces(inputs["strain"], k, inputs.get("phi_rad"), min_angles)
    if strain is not inputs["strain"] and warn is not None:
        warn(f"warning: {resample_message(inputs['strain'].shape[1], k, inputs.get('phi_rad') is not None)}")
    trace_flags, stats = range_stats({**inputs, "strain": strain}, ranges or {})
    stats["ranges"] = ranges or {}
    strain = strain.astype(np.float32)
    ids = np.asarray(drive_ids)
    rows, flags = [], []
    for d in pd.unique(ids):
        sel = ids == d
        names = {n for f in trace_flags[sel] if f for n in f.split(";")}
        flags.append(";".join(n for n in _ORDER if n in names) if ranges else
                     NO_RANGES_FLAG if card else NO_CARD_FLAG)
        out = sess.run(None, {"strain": strain[sel], "pressure_kPa": inputs["pressure_kPa"][sel].astype(np.float32),
                              "speed_kmh": inputs["speed_kmh"][sel].astype(np.float32)})
        inside = bool(out[2][0] > 0.5) if len(out) > 2 else True
        rows.append((d, float(out[0][0]), float(out[1][0]), int(sel.sum()),
                     card.get("estimator", "drive") if inside else card.get("fallback", "fusion"), inside))
    frame = pd.DataFrame(rows, columns=["drive_id", "mean", "tread_depth_std_mm", "n_traces", "estimator", "in_range"])
    new_depth = card.get("new_depth_mm", np.inf)
    est, lo, hi = physical_interval(frame["mean"], frame["tread_depth_std_mm"], new_depth)
    frame = frame.assign(tread_depth_mm=est, tread_depth_lo_mm=lo, tread_depth_hi_mm=hi, gaussian_mean_mm=frame["mean"],
                         out_of_training_range=np.array(flags, dtype=object))[list(DRIVE_COLUMNS)]
    frame.attrs["range_stats"] = stats
    message = range_warning(frame, stats) if warn is not None else None
    if message:
        warn(message)
    return frame
