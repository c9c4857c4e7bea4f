"""Running an exported model: load ``.onnx`` / ``.pt2`` / ``.skops``, predict, flag the range.

>>> inputs = validate_inputs(read_inputs("traces.npz"))      # doctest: +SKIP
>>> model = load_model("runs/latest/export/cnn.onnx")        # doctest: +SKIP
>>> frame = predict_frame(model, inputs)                      # doctest: +SKIP

An ONNX or skops model loads without torch (onnxruntime, scikit-learn); only a ``.pt2``
program imports torch. The card next to the model (:mod:`learn.deploy.card`) gives the
training ranges that :func:`predict_frame` flags.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from ..io import read_json
from ..targets import INPUT_NAMES, STD_NAMES, TARGETS
from .card import angle_grid, read_card
from .inputs import DEFAULT_MIN_ANGLES, OutOfRangeWarning, PredictInputError, range_flags, resample_traces

__all__ = ["LoadedModel", "load_model", "predict_frame", "MODEL_SUFFIXES"]

MODEL_SUFFIXES = (".onnx", ".pt2", ".skops")


@dataclass
class LoadedModel:
    """An exported model ready to predict; ``predict`` returns ``{output name: (N,) array}``."""

    path: Path
    kind: str
    n_angles: int
    card: dict | None
    output_names: tuple[str, ...]
    _predict: object = field(repr=False)

    def predict(self, strain, pressure_kPa, speed_kmh) -> dict:
        """Strain [-] (N, n_angles), pressure [kPa] (N,), speed [km/h] (N,) -> outputs."""
        return self._predict(np.asarray(strain, np.float32), np.asarray(pressure_kPa, np.float32),
                             np.asarray(speed_kmh, np.float32))

    @property
    def training_ranges(self) -> dict:
        return (self.card or {}).get("training_ranges") or {}


def load_model(path) -> LoadedModel:
    """Open ``.onnx`` (onnxruntime), ``.pt2`` (torch.export) or ``.skops`` (feature model).

    The card ``<stem>.card.json`` next to the file, when present, gives the training ranges;
    a ``.skops`` model needs it (or the training run's ``features.json``) for its features.
    """
    path = Path(path)
    if path.suffix not in MODEL_SUFFIXES:
        raise PredictInputError(f"model={str(path)!r}: expected a file ending in "
                                f"{', '.join(MODEL_SUFFIXES)}")
    if not path.is_file():
        raise PredictInputError(f"model={str(path)!r} does not exist")
    card = read_card(path)
    loader = {".onnx": _load_onnx, ".pt2": _load_pt2, ".skops": _load_skops}[path.suffix]
    try:
        return loader(path, card)
    except PredictInputError:
        raise
    except Exception as exc:
        raise PredictInputError(f"model={str(path)!r} could not be loaded as {path.suffix}: "
                                f"{type(exc).__name__}: {exc}") from exc


def _load_onnx(path: Path, card):
    import onnxruntime as ort

    sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    names = [i.name for i in sess.get_inputs()]
    if sorted(names) != sorted(INPUT_NAMES):
        raise PredictInputError(f"model={str(path)!r} has inputs {names}; expected strain, "
                                "pressure_kPa, speed_kmh (a CNN exported by scripts/export.py)")
    k = next(i.shape[1] for i in sess.get_inputs() if i.name == "strain")
    outs = tuple(o.name for o in sess.get_outputs())

    def run(strain, p, v):
        return dict(zip(outs, sess.run(None, {"strain": strain, "pressure_kPa": p,
                                              "speed_kmh": v})))

    return LoadedModel(path, "onnx", int(k), card, outs, run)


def _load_pt2(path: Path, card):
    import torch

    program = torch.export.load(str(path))
    module = program.module()
    k = int(program.example_inputs[0][0].shape[1])
    n_out = len(program.graph_signature.user_outputs)
    outs = tuple(TARGETS) + (tuple(STD_NAMES) if n_out > len(TARGETS) else ())

    def run(strain, p, v):
        with torch.no_grad():
            res = module(torch.from_numpy(strain), torch.from_numpy(p), torch.from_numpy(v))
        return {n: r.numpy() for n, r in zip(outs, res)}

    return LoadedModel(path, "pt2", k, card, outs, run)


def _load_skops(path: Path, card):
    from ..models.artifacts import load_feature_model
    from ..models.estimators import predict_with_std
    from ..models.features import strain_features

    meta = card
    if meta is None and (path.parent / "features.json").is_file():
        meta = read_json(path.parent / "features.json")
    if meta is None or "n_angles" not in meta:
        raise PredictInputError(f"model={str(path)!r}: a feature model needs its card "
                                f"{path.name.split('.')[0]}.card.json (written by scripts/export.py)")
    est = load_feature_model(path)
    k = int(meta["n_angles"])
    g = angle_grid(k)
    phi = g["start_rad"] + g["step_rad"] * np.arange(k)
    smooth = int(meta["smooth_samples"])
    outs = tuple(TARGETS) + tuple(STD_NAMES)

    def run(strain, p, v):
        X = np.column_stack([strain_features(strain.astype(float), phi, smooth), p, v])
        mean, std = predict_with_std(est, X)
        res = {n: mean[:, i] for i, n in enumerate(TARGETS)}
        for i, n in enumerate(STD_NAMES):
            res[n] = std[:, i] if std is not None else np.full(len(X), np.nan)
        return res

    return LoadedModel(path, "skops", k, card, outs, run)


def predict_frame(model: LoadedModel, inputs: dict, min_angles: int = DEFAULT_MIN_ANGLES,
                  warn: bool = True) -> pd.DataFrame:
    """Validated inputs -> one row per trace: predictions with units, inputs, range flags."""
    strain = resample_traces(inputs["strain"], model.n_angles, inputs.get("phi_rad"), min_angles)
    flags, messages = range_flags({**inputs, "strain": strain}, model.training_ranges)
    if warn:
        for m in messages:
            warnings.warn(m, OutOfRangeWarning, stacklevel=2)
    pred = model.predict(strain, inputs["pressure_kPa"], inputs["speed_kmh"])
    frame = pd.DataFrame({"trace": np.arange(len(strain))})
    for name in model.output_names:
        values = np.asarray(pred[name], np.float64)
        if name in TARGETS or not np.all(np.isnan(values)):  # no std column without a std
            frame[name] = values
    frame["pressure_kPa"] = inputs["pressure_kPa"]
    frame["speed_kmh"] = inputs["speed_kmh"]
    frame["n_angles_in"] = inputs["strain"].shape[1]
    for key in TARGETS:
        if f"true_{key}" in inputs:
            frame[f"true_{key}"] = inputs[f"true_{key}"]
    frame["out_of_training_range"] = flags
    return frame
