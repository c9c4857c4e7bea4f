"""Running an exported model: load ``.onnx`` / ``.pt2`` / ``.skops``, predict, flag the range.

>>> inputs = validate_inputs(read_inputs("traces.npz"))      # doctest: +SKIP
>>> model = load_model("runs/latest/export/cnn.onnx")        # doctest: +SKIP
>>> frame = predict_frame(model, inputs)                      # doctest: +SKIP
>>> predict_file(model, "traces.npz", "predictions.csv")      # doctest: +SKIP

An ONNX or skops model loads without torch (onnxruntime, scikit-learn); only a ``.pt2``
program imports torch. The card next to the model (:mod:`learn.deploy.card`) gives the
training ranges that :func:`predict_frame` flags; a model without its card is refused unless
``allow_missing_card`` (then every row's ``out_of_training_range`` says ``unchecked``).
:func:`predict_file` reads, checks and predicts a file in batches, so its memory does not
grow with the number of traces.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from ..io import atomic_write, read_json
from ..targets import INPUT_NAMES, STD_NAMES, TARGETS
from .card import angle_grid, card_path, read_card
from .inputs import (
    DEFAULT_MIN_ANGLES,
    InputChecker,
    OutOfRangeWarning,
    PredictInputError,
    depth_flags,
    range_messages,
    range_stats,
    resample_message,
    resample_traces,
)

__all__ = ["LoadedModel", "load_model", "predict_frame", "predict_file", "MODEL_SUFFIXES", "NO_CARD_FLAG"]

MODEL_SUFFIXES = (".onnx", ".pt2", ".skops")
#: ``out_of_training_range`` of every row predicted by a model without its card.
NO_CARD_FLAG = "unchecked:no_model_card"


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


def load_model(path, allow_missing_card: bool = False) -> LoadedModel:
    """Open ``.onnx`` (onnxruntime), ``.pt2`` (torch.export) or ``.skops`` (feature model).

    The card ``<stem>.card.json`` next to the file gives the training ranges; without it the
    model is refused unless ``allow_missing_card`` (a ``.skops`` model then still needs the
    training run's ``features.json`` for its features).
    """
    path = Path(path)
    if path.suffix not in MODEL_SUFFIXES:
        raise PredictInputError(f"model={str(path)!r}: expected a file ending in "
                                f"{', '.join(MODEL_SUFFIXES)}")
    if not path.is_file():
        raise PredictInputError(f"model={str(path)!r} does not exist")
    card = read_card(path)
    if card is None and not allow_missing_card:
        raise PredictInputError(
            f"model={str(path)!r} has no card {card_path(path).name} next to it (copied without it?); the "
            "card holds the training ranges the inputs are checked against: copy it along, or pass "
            "allow_missing_card=true to predict without range checks")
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
    # a model fitted on a named frame gets one (else scikit-learn warns on every call), an unnamed one an array
    names = getattr(est, "feature_names_in_", None)

    def run(strain, p, v):
        X = np.column_stack([strain_features(strain.astype(float), phi, smooth), p, v])
        X = pd.DataFrame(X, columns=list(names)) if names is not None and len(names) == X.shape[1] else X
        mean, std = predict_with_std(est, X)
        res = {n: mean[:, i] for i, n in enumerate(TARGETS)}
        for i, n in enumerate(STD_NAMES):
            res[n] = std[:, i] if std is not None else np.full(len(X), np.nan)
        return res

    return LoadedModel(path, "skops", k, card, outs, run)


def predict_frame(model: LoadedModel, inputs: dict, min_angles: int = DEFAULT_MIN_ANGLES,
                  warn: bool = True, stats: dict | None = None, first: int = 0) -> pd.DataFrame:
    """Validated inputs -> one row per trace: predictions with units, inputs, range flags.

    ``stats`` collects the range counts over batches (:func:`learn.deploy.inputs.range_stats`);
    ``first`` is the index of the first trace (the ``trace`` column).
    """
    strain = resample_traces(inputs["strain"], model.n_angles, inputs.get("phi_rad"), min_angles)
    flags, stats = range_stats({**inputs, "strain": strain}, model.training_ranges, stats)
    pred = model.predict(strain, inputs["pressure_kPa"], inputs["speed_kmh"])
    flags = depth_flags(pred["tread_depth_mm"], model.training_ranges, flags, stats, pred.get("tread_depth_std_mm"))
    if model.card is None:
        flags = np.full(len(strain), NO_CARD_FLAG, dtype=object)
    if strain is not inputs["strain"]:
        stats["resampled_from"] = inputs["strain"].shape[1]
    if warn:
        for m in _messages(model, inputs, stats):
            warnings.warn(m, OutOfRangeWarning, stacklevel=2)
    frame = pd.DataFrame({"trace": first + np.arange(len(strain))})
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


def _messages(model: LoadedModel, inputs: dict, stats: dict) -> list[str]:
    """The warnings of a prediction: the range messages, and a resampling (:func:`resample_message`)."""
    out = range_messages(stats, model.training_ranges)
    if "resampled_from" in stats:
        out.append(resample_message(stats["resampled_from"], model.n_angles, inputs.get("phi_rad") is not None))
    return out


def predict_file(model: LoadedModel, input_path, output_path, batch_size: int = 1024,
                 min_angles: int = DEFAULT_MIN_ANGLES, on_batch=None) -> dict:
    """Predict every trace of an input file into a CSV, ``batch_size`` traces at a time.

    Two passes over the file: the first checks every trace (:class:`InputChecker`) so that a
    bad value is refused before any prediction, the second resamples, predicts and appends to
    a temporary CSV that replaces ``output_path`` only when complete. Memory does not grow with
    the number of traces. ``on_batch(frame)`` sees each predicted batch.

    Returns ``{"n_traces", "warnings" (range messages), "first_rows" (up to 10 rows)}``.
    """
    from .sources import open_inputs

    source = open_inputs(input_path)
    checker = InputChecker(source.source)
    for _, batch in source.batches(batch_size):
        checker.add(batch)
    n = checker.finish()
    stats, head, columns, inputs = {"n": 0}, None, None, {}
    with atomic_write(output_path) as tmp, open(tmp, "w", newline="") as f:
        for first, batch in source.batches(batch_size):
            inputs = InputChecker(source.source).add(batch)
            frame = predict_frame(model, inputs, min_angles=min_angles, warn=False, stats=stats, first=first)
            columns = list(frame.columns) if columns is None else columns  # the first batch's, for all
            frame = frame.reindex(columns=columns)
            frame.to_csv(f, header=first == 0, index=False, float_format="%.6g")
            head = frame.head(10) if head is None else head
            if on_batch is not None:
                on_batch(frame)
    return {"n_traces": n, "warnings": _messages(model, inputs, stats), "first_rows": head}
