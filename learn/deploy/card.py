"""Model cards: the JSON next to every exported model (torch-free; read by the runtime).

A card (``<stem>.card.json``, :func:`card_path`) states the inputs with units and the angle
grid, the known-input ranges and wear levels seen in training (:func:`training_summary`), the
held-out metrics, each exported file's size, SHA-256 and parity against eager PyTorch, the
package version and the MLflow run id.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np

from ..config import ConfigError
from ..experiment.splits import wear_levels_mm
from ..io import package_version, read_json, write_json
from ..targets import INPUT_NAMES, STD_NAMES, TARGETS, UNITS

__all__ = ["CARD_FORMAT", "ONNX_OPSET", "card_path", "angle_grid", "file_entry", "output_names", "cnn_card",
           "feature_card", "write_card", "read_card", "drive_training_ranges", "design_ranges", "training_summary",
           "heldout_scalars"]

CARD_FORMAT = "treadwear-model-card/1"
ONNX_OPSET = 18


def card_path(model_path) -> Path:
    """``dir/cnn.onnx``, ``dir/cnn.pt2``, ``dir/cnn.int8.onnx`` -> ``dir/cnn.card.json``."""
    p = Path(model_path)
    return p.with_name(p.name.split(".")[0] + ".card.json")


def angle_grid(n_angles: int) -> dict:
    """The model's angle grid: phi_k = -pi + 2 pi k / K [rad], k = 0 .. K - 1 (one revolution)."""
    return {"n_angles": int(n_angles), "start_rad": -np.pi, "step_rad": 2 * np.pi / n_angles,
            "formula": "phi_k = -pi + 2*pi*k/n_angles, k = 0..n_angles-1",
            "reference": "phi = 0 at the training traces' reference (sensor.trigger of their dataset: the "
                         "detected contact passage, or the contact centre), sensor enters the footprint at phi < 0"}


def file_entry(path: Path, parity: dict | None = None) -> dict:
    """Name, size [bytes], SHA-256 and (optional) parity of an exported file."""
    data = path.read_bytes()
    entry = {"file": path.name, "size_bytes": len(data),
             "sha256": hashlib.sha256(data).hexdigest()}
    if parity is not None:
        entry["parity_vs_eager"] = parity
    return entry


def output_names(uncertainty: bool) -> tuple[str, ...]:
    """Output names of an exported model, with the standard deviations when it has them."""
    return tuple(TARGETS) + (STD_NAMES if uncertainty else ())


def _common(model_name: str, files: dict, training: dict, heldout_metrics: dict,
            mlflow_run_id: str | None) -> dict:
    return {"model": model_name, "format": CARD_FORMAT,
            "files": {kind: file_entry(Path(p), par) for kind, (p, par) in files.items()},
            "training_ranges": training["ranges"],
            "training_ranges_observed": training.get("ranges_observed"),
            "wear_levels_mm_train": training["wear_levels_mm"],
            "heldout_levels_mm": training.get("heldout_levels_mm"),
            "heldout_metrics": heldout_metrics, "package": "treadwear",
            "package_version": package_version(), "mlflow_run_id": mlflow_run_id}


def cnn_card(*, n_angles: int, uncertainty: bool, files: dict, model_name: str, training: dict,
             heldout_metrics: dict, mlflow_run_id: str | None, source: dict, torch_version: str) -> dict:
    """The model card of an exported CNN.

    Parameters
    ----------
    n_angles : int
        Samples per revolution of the strain input.
    uncertainty : bool
        The model has standard-deviation outputs (Gaussian-NLL head).
    files : dict
        ``{"onnx": (path, parity dict), "pt2": (path, parity dict), ...}``.
    training : dict
        :func:`training_summary` of the training traces.
    """
    outputs = [{"name": n, "shape": ["batch"], "unit": UNITS[n],
                "meaning": "predictive standard deviation" if n in STD_NAMES else "estimate"}
               for n in output_names(uncertainty)]
    meaning = {"strain": "inner-liner circumferential strain, one revolution (not microstrain)",
               "pressure_kPa": "inflation pressure", "speed_kmh": "vehicle speed"}
    inputs = [{"name": n, "shape": ["batch", n_angles] if n == "strain" else ["batch"],
               "dtype": "float32", "unit": UNITS[n], "meaning": meaning[n]} for n in INPUT_NAMES]
    inputs[0]["angle_grid"] = angle_grid(n_angles)
    return {**_common(model_name, files, training, heldout_metrics, mlflow_run_id),
            "inputs": inputs, "outputs": outputs, "uncertainty": bool(uncertainty),
            "scaling": "inside the graph (registered buffers of StrainCNN)",
            "tread_depth_levels_mm_train": training.get("tread_depth_levels_mm"),
            "torch_version": torch_version, "onnx_opset": ONNX_OPSET, "source": source}


def feature_card(*, n_angles: int, smooth_samples: int, columns: list, files: dict, model_name: str,
                 training: dict, heldout_metrics: dict, mlflow_run_id: str | None,
                 onnx_error: str | None) -> dict:
    """The model card of an exported feature model (``.skops``, optional ONNX on the features)."""
    return {**_common(model_name, files, training, heldout_metrics, mlflow_run_id),
            "family": "features", "n_angles": int(n_angles), "angle_grid": angle_grid(n_angles),
            "smooth_samples": int(smooth_samples), "columns": list(columns),
            "features": "learn.models.features.strain_features(strain, phi, smooth_samples) + "
                        "pressure_kPa, speed_kmh",
            "inputs": [{"name": n, "unit": UNITS[n]} for n in INPUT_NAMES],
            "outputs": [{"name": n, "unit": UNITS[n]} for n in TARGETS],
            "onnx_error": onnx_error}


def write_card(path, card: dict) -> Path:
    """Write a card as JSON, atomically."""
    return write_json(path, card)


def read_card(model_path) -> dict | None:
    """The card next to ``model_path``, or None when there is none.

    A card that is not a JSON object raises :class:`learn.deploy.inputs.PredictInputError`
    naming the file.
    """
    from .inputs import PredictInputError

    p = card_path(model_path)
    if not p.is_file():
        return None
    try:
        card = read_json(p)
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise PredictInputError(f"model card {str(p)!r} is not valid JSON ({err}); restore it from the "
                                "export (scripts/export.py writes it next to the model)") from None
    if not isinstance(card, dict):
        raise PredictInputError(f"model card {str(p)!r} is not a JSON object; restore it from the export")
    return card


def drive_training_ranges(model_path, card: dict) -> dict | None:
    """The per-trace training ranges of a drive model (those of the CNN inside its graph): its card's
    ``training_ranges``, else those of the CNN card next to it whose ``source.checkpoint`` is the drive
    card's ``source.cnn`` (an export before drive cards held them); None when neither has them."""
    if card.get("training_ranges"):
        return card["training_ranges"]
    cnn = (card.get("source") or {}).get("cnn")
    for p in sorted(Path(model_path).parent.glob("*.card.json")) if cnn else ():
        try:
            other = read_json(p)
        except (OSError, ValueError):  # another model's broken card is not this model's problem
            continue
        if isinstance(other, dict) and (other.get("source") or {}).get("checkpoint") == cnn \
                and other.get("training_ranges"):
            return other["training_ranges"]
    return None


def design_ranges(manifest: dict) -> dict:
    """``{column: [min, max]}`` of the dataset's sampling config for ranges drawn from ``{min, max}``."""
    sampling = (manifest.get("config") or {}).get("sampling") or {}
    return {k: [float(v["min"]), float(v["max"])] for k, v in sampling.items()
            if isinstance(v, dict) and set(v) == {"min", "max"}}


def training_summary(labels, train_levels_mm, heldout_levels_mm, strain_peaks, design: dict | None = None) -> dict:
    """Ranges of the known inputs and targets over the training traces (card ``training``).

    ``strain_peaks`` are per-trace max |strain| [-] of (a sample of) the training traces; their
    range is widened by 10 % of its span on each side (a sample understates the extremes).
    ``design`` (:func:`design_ranges`) gives the configured sampling range of a column: it is
    the column's range when it holds every training value (20 to 120 km/h, not the 20.0047 to
    119.98 km/h the draws happened to reach); the observed one is kept in ``ranges_observed``.
    """
    levels = wear_levels_mm(labels["wear_mm"].to_numpy())
    train = labels[np.isin(levels, np.round(np.asarray(train_levels_mm, float), 3))]
    if len(train) == 0:
        raise ConfigError("no dataset trace carries a training wear level; wrong dataset?")
    ranges, observed = {}, {}
    for col in ("pressure_kPa", "speed_kmh", "load_N", "slip_ratio", "tread_depth_mm", "wear_mm"):
        if col in train:
            observed[col] = ranges[col] = [float(train[col].min()), float(train[col].max())]
            lo, hi = (design or {}).get(col, (np.inf, -np.inf))
            if lo <= ranges[col][0] and ranges[col][1] <= hi:
                ranges[col] = [lo, hi]
    lo, hi = float(np.min(strain_peaks)), float(np.max(strain_peaks))
    pad = 0.1 * (hi - lo)
    ranges["strain_peak_abs"] = [max(lo - pad, 0.0), hi + pad]
    depth = sorted({round(float(x), 3) for x in train["tread_depth_mm"]}) if "tread_depth_mm" in train else None
    return {"ranges": ranges, "ranges_observed": observed, "wear_levels_mm": [float(x) for x in train_levels_mm],
            "tread_depth_levels_mm": depth,
            "heldout_levels_mm": {k: [float(x) for x in v] for k, v in heldout_levels_mm.items()},
            "n_train_traces": int(len(train))}


def heldout_scalars(metrics: dict) -> dict:
    """The scalar metrics of each set (the breakdown lists left out), for the card."""
    keep = {}
    for set_name, m in metrics.items():
        keep[set_name] = {k: v for k, v in m.items() if isinstance(v, (int, float))}
    return keep
