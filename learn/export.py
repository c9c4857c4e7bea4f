"""Export of trained models for deployment: ONNX and ``torch.export`` files, model cards, MLflow.

The CNN (:class:`learn.cnn.StrainCNN`) is exported with its scaling inside the graph: the
inputs are the raw physical quantities

==============  ===========  ======  =============================================
input           shape        unit    meaning
==============  ===========  ======  =============================================
strain          (batch, K)   [-]     liner strain, one revolution on the card's grid
pressure_kPa    (batch,)     kPa     inflation pressure (TPMS)
speed_kmh       (batch,)     km/h    vehicle speed
==============  ===========  ======  =============================================

and the outputs ``tread_depth_mm`` [mm] and ``load_N`` [N], (batch,) each, plus
``tread_depth_std_mm`` / ``load_std_N`` when the net has the Gaussian-NLL head. The batch
dimension is dynamic in both the ONNX file (``torch.onnx.export(..., dynamo=True)``) and the
``.pt2`` file (``torch.export``). Feature models are stored with ``skops`` (never pickle) and,
where ``skl2onnx`` converts them, also as ONNX on the feature matrix.

A model card (``<stem>.card.json``, next to the files) states the inputs, units and angle grid,
the known-input ranges and wear levels seen in training, the held-out metrics, the parity of
each exported file against eager PyTorch, the package version and the MLflow run id.
"""

from __future__ import annotations

import hashlib
import importlib.metadata
import json
import os
from pathlib import Path

import numpy as np
import torch
from torch import nn

from .cnn import TARGETS, StrainCNN

__all__ = ["INPUT_NAMES", "STD_NAMES", "INPUT_UNITS", "PhysicalOutputs", "output_names",
           "export_cnn_onnx", "export_cnn_pt2", "quantize_onnx", "onnx_parity", "pt2_parity",
           "export_feature_model", "cnn_card", "write_card", "card_path", "register_model",
           "package_version", "angle_grid"]

#: Graph input names, in positional order.
INPUT_NAMES = ("strain", "pressure_kPa", "speed_kmh")
#: Units of the inputs and outputs.
INPUT_UNITS = {"strain": "-", "pressure_kPa": "kPa", "speed_kmh": "km/h"}
OUTPUT_UNITS = {"tread_depth_mm": "mm", "load_N": "N", "tread_depth_std_mm": "mm", "load_std_N": "N"}
#: Names of the standard-deviation outputs of a Gaussian-NLL net (same order as TARGETS).
STD_NAMES = ("tread_depth_std_mm", "load_std_N")
ONNX_OPSET = 18


def package_version() -> str:
    try:
        return importlib.metadata.version("treadwear")
    except importlib.metadata.PackageNotFoundError:  # pragma: no cover - not installed
        return "unknown"


def angle_grid(n_angles: int) -> dict:
    """The model's angle grid: phi_k = -pi + 2 pi k / K [rad], k = 0 .. K - 1 (one revolution)."""
    return {"n_angles": int(n_angles), "start_rad": -np.pi, "step_rad": 2 * np.pi / n_angles,
            "formula": "phi_k = -pi + 2*pi*k/n_angles, k = 0..n_angles-1",
            "reference": "phi = 0 at the contact centre, sensor enters the footprint at phi < 0"}


class PhysicalOutputs(nn.Module):
    """Export view of a :class:`StrainCNN`: physical inputs -> a tuple of (batch,) outputs.

    ``(tread_depth_mm, load_N)`` or, for a Gaussian-NLL net, ``(tread_depth_mm, load_N,
    tread_depth_std_mm, load_std_N)``; all scaling is in the net's buffers.
    """

    def __init__(self, net: StrainCNN):
        super().__init__()
        self.net = net

    def forward(self, strain, pressure_kPa, speed_kmh):
        mean, std = self.net.predict_physical(strain, pressure_kPa, speed_kmh)
        outs = [mean[:, i] for i in range(len(TARGETS))]
        if std is not None:
            outs += [std[:, i] for i in range(len(TARGETS))]
        return tuple(outs)


def output_names(net: StrainCNN) -> tuple[str, ...]:
    return tuple(TARGETS) + (STD_NAMES if net.gaussian_nll else ())


def _example(net: StrainCNN, batch: int = 3):
    g = torch.Generator().manual_seed(0)
    k = net.n_angles
    strain = (net.strain_mean_ue + net.strain_std_ue * torch.randn(batch, k, generator=g)) * 1e-6
    return (strain.float(), torch.full((batch,), float(net.scalar_mean[0])),
            torch.full((batch,), float(net.scalar_mean[1])))


def _dynamic_shapes():
    batch = torch.export.Dim("batch")
    return {"strain": {0: batch}, "pressure_kPa": {0: batch}, "speed_kmh": {0: batch}}


def _tmp(path: Path) -> Path:
    return path.with_name(f".{path.name}.tmp")


def export_cnn_onnx(net: StrainCNN, path, opset: int = ONNX_OPSET) -> Path:
    """Write the net as a single-file ONNX model (dynamic batch, scaling in the graph)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    model = PhysicalOutputs(net.cpu().eval()).eval()
    program = torch.onnx.export(model, _example(net), dynamo=True, input_names=list(INPUT_NAMES),
                                output_names=list(output_names(net)),
                                dynamic_shapes=_dynamic_shapes(), opset_version=opset,
                                verbose=False)
    program.save(str(_tmp(path)), external_data=False)
    os.replace(_tmp(path), path)
    return path


def export_cnn_pt2(net: StrainCNN, path) -> Path:
    """Write the net as a ``torch.export`` program (``.pt2``, dynamic batch)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    model = PhysicalOutputs(net.cpu().eval()).eval()
    program = torch.export.export(model, _example(net), dynamic_shapes=_dynamic_shapes())
    tmp = path.with_name(f".{path.stem}.tmp.pt2")
    torch.export.save(program, str(tmp))
    os.replace(tmp, path)
    return path


def quantize_onnx(src, dst) -> Path:
    """Dynamic int8 quantisation of the weights of the MatMul / Gemm layers (onnxruntime)."""
    from onnxruntime.quantization import QuantType, quantize_dynamic

    dst = Path(dst)
    tmp = dst.with_name(f".{dst.stem}.tmp.onnx")
    quantize_dynamic(str(src), str(tmp), weight_type=QuantType.QInt8,
                     op_types_to_quantize=["MatMul", "Gemm"])
    os.replace(tmp, dst)
    return dst


@torch.no_grad()
def _eager(net: StrainCNN, strain, pressure_kPa, speed_kmh) -> dict:
    model = PhysicalOutputs(net.cpu().eval()).eval()
    outs = model(torch.as_tensor(strain, dtype=torch.float32),
                 torch.as_tensor(pressure_kPa, dtype=torch.float32),
                 torch.as_tensor(speed_kmh, dtype=torch.float32))
    return {n: o.numpy() for n, o in zip(output_names(net), outs)}


def _max_diffs(ref: dict, got: dict, n: int) -> dict:
    out = {"n_traces": int(n)}
    for name, r in ref.items():
        unit = OUTPUT_UNITS[name].replace("-", "")
        key = f"max_abs_diff_{name.rsplit('_', 1)[0]}_{unit}"
        out[key] = float(np.max(np.abs(np.asarray(got[name], np.float64) - r)))
    return out


def onnx_parity(net: StrainCNN, path, strain, pressure_kPa, speed_kmh) -> dict:
    """Max |ONNX Runtime - eager PyTorch| per output, e.g. ``max_abs_diff_tread_depth_mm``."""
    import onnxruntime as ort

    sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    feeds = {"strain": np.asarray(strain, np.float32),
             "pressure_kPa": np.asarray(pressure_kPa, np.float32),
             "speed_kmh": np.asarray(speed_kmh, np.float32)}
    got = dict(zip([o.name for o in sess.get_outputs()], sess.run(None, feeds)))
    return _max_diffs(_eager(net, strain, pressure_kPa, speed_kmh), got, len(feeds["strain"]))


@torch.no_grad()
def pt2_parity(net: StrainCNN, path, strain, pressure_kPa, speed_kmh) -> dict:
    """Max |torch.export program - eager PyTorch| per output."""
    module = torch.export.load(str(path)).module()
    outs = module(torch.as_tensor(strain, dtype=torch.float32),
                  torch.as_tensor(pressure_kPa, dtype=torch.float32),
                  torch.as_tensor(speed_kmh, dtype=torch.float32))
    got = {n: o.numpy() for n, o in zip(output_names(net), outs)}
    return _max_diffs(_eager(net, strain, pressure_kPa, speed_kmh), got, len(strain))


def export_feature_model(estimator, out_dir, name: str, n_features: int) -> dict:
    """Store a feature model as ``<name>.skops`` and, if skl2onnx converts it, ``<name>.onnx``.

    Returns ``{"skops": path, "onnx": path or None, "onnx_error": message or None}``. The ONNX
    graph (input ``features`` (batch, n_features) float32) takes the feature matrix of
    :func:`learn.features.strain_features` plus the known inputs, not the trace.
    """
    import skops.io as sio

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    skops_path = out_dir / f"{name}.skops"
    sio.dump(estimator, _tmp(skops_path))
    os.replace(_tmp(skops_path), skops_path)
    result = {"skops": skops_path, "onnx": None, "onnx_error": None}
    try:
        from skl2onnx import to_onnx
        from skl2onnx.common.data_types import FloatTensorType

        onx = to_onnx(estimator, initial_types=[("features", FloatTensorType([None, n_features]))],
                      target_opset={"": ONNX_OPSET, "ai.onnx.ml": 3})
    except Exception as exc:  # skl2onnx lacks converters for some estimators
        result["onnx_error"] = f"{type(exc).__name__}: {exc}"[:500]
        return result
    onnx_path = out_dir / f"{name}.onnx"
    _tmp(onnx_path).write_bytes(onx.SerializeToString())
    os.replace(_tmp(onnx_path), onnx_path)
    result["onnx"] = onnx_path
    return result


def card_path(model_path) -> Path:
    """``dir/cnn.onnx``, ``dir/cnn.pt2``, ``dir/cnn.int8.onnx`` -> ``dir/cnn.card.json``."""
    p = Path(model_path)
    return p.with_name(p.name.split(".")[0] + ".card.json")


def _file_entry(path: Path, parity: dict | None = None) -> dict:
    data = path.read_bytes()
    entry = {"file": path.name, "size_bytes": len(data),
             "sha256": hashlib.sha256(data).hexdigest()}
    if parity is not None:
        entry["parity_vs_eager"] = parity
    return entry


def cnn_card(net: StrainCNN, files: dict, *, model_name: str, training: dict,
             heldout_metrics: dict, mlflow_run_id: str | None, source: dict) -> dict:
    """The model card of an exported CNN.

    Parameters
    ----------
    files : dict
        ``{"onnx": (path, parity dict), "pt2": (path, parity dict), ...}``.
    training : dict
        ``{"ranges": {"pressure_kPa": [lo, hi], ...}, "wear_levels_mm": [...],
        "tread_depth_levels_mm": [...], "heldout_levels_mm": {...}}``.
    """
    k = net.n_angles
    outputs = [{"name": n, "shape": ["batch"], "unit": OUTPUT_UNITS[n],
                "meaning": "predictive standard deviation" if n in STD_NAMES else "estimate"}
               for n in output_names(net)]
    return {
        "model": model_name,
        "format": "treadwear-model-card/1",
        "files": {kind: _file_entry(Path(p), par) for kind, (p, par) in files.items()},
        "inputs": [
            {"name": "strain", "shape": ["batch", k], "dtype": "float32", "unit": "-",
             "meaning": "inner-liner circumferential strain, one revolution (not microstrain)",
             "angle_grid": angle_grid(k)},
            {"name": "pressure_kPa", "shape": ["batch"], "dtype": "float32", "unit": "kPa",
             "meaning": "inflation pressure"},
            {"name": "speed_kmh", "shape": ["batch"], "dtype": "float32", "unit": "km/h",
             "meaning": "vehicle speed"},
        ],
        "outputs": outputs,
        "uncertainty": bool(net.gaussian_nll),
        "scaling": "inside the graph (registered buffers of StrainCNN)",
        "training_ranges": training["ranges"],
        "wear_levels_mm_train": training["wear_levels_mm"],
        "tread_depth_levels_mm_train": training.get("tread_depth_levels_mm"),
        "heldout_levels_mm": training.get("heldout_levels_mm"),
        "heldout_metrics": heldout_metrics,
        "package": "treadwear",
        "package_version": package_version(),
        "torch_version": torch.__version__,
        "onnx_opset": ONNX_OPSET,
        "mlflow_run_id": mlflow_run_id,
        "source": source,
    }


def write_card(path, card: dict) -> Path:
    """Write a card as JSON (temp name, then rename)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    _tmp(path).write_text(json.dumps(card, indent=2, default=_json_default) + "\n")
    os.replace(_tmp(path), path)
    return path


def _json_default(o):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"cannot serialise {type(o).__name__} in a model card")


def register_model(onnx_path, card: dict, *, name: str, tracking_uri: str,
                   experiment: str = "treadwear-export", example: dict | None = None) -> dict:
    """Log the ONNX file as an MLflow model (``mlflow.onnx``) and register it under ``name``.

    The signature is inferred from ``example`` (``{input name: array}``, a few traces) and the
    ONNX Runtime outputs on it; the card is logged next to the model. The run is the training
    run ``card["mlflow_run_id"]`` when it exists in this tracking store (the model version then
    links to its training metrics), else a new run in ``experiment`` tagged with it.

    Returns ``{"name", "version", "model_uri", "run_id", "tracking_uri"}``; load it back with
    ``mlflow.pyfunc.load_model(f"models:/{name}/{version}")``.
    """
    import mlflow
    import mlflow.onnx
    import onnx
    import onnxruntime as ort
    from mlflow.models import infer_signature

    from .tracking import resolve_uri

    if not name or not str(name).strip():
        raise ValueError("registry.name must be a non-empty model name")
    if example is None:
        raise ValueError("register_model needs an input example {input name: array}")
    uri = resolve_uri(tracking_uri)
    mlflow.set_tracking_uri(uri)
    mlflow.set_registry_uri(uri)
    sess = ort.InferenceSession(str(onnx_path), providers=["CPUExecutionProvider"])
    feeds = {k: np.asarray(v, np.float32) for k, v in example.items()}
    outs = dict(zip([o.name for o in sess.get_outputs()], sess.run(None, feeds)))
    signature = infer_signature(feeds, outs)
    run_id = card.get("mlflow_run_id")
    client = mlflow.MlflowClient(tracking_uri=uri, registry_uri=uri)
    resume = None
    if run_id:
        try:
            resume = client.get_run(run_id).info.run_id
        except Exception:  # the training run lives in another store
            resume = None
    if resume is None:
        mlflow.set_experiment(experiment)
    with mlflow.start_run(run_id=resume, run_name=None if resume else f"export-{name}",
                          tags=None if resume else {"task": "export",
                                                    "training_run_id": str(run_id)}) as run:
        info = mlflow.onnx.log_model(onnx.load(str(onnx_path)), name="onnx_model",
                                     signature=signature, input_example=feeds,
                                     registered_model_name=name,
                                     onnx_execution_providers=["CPUExecutionProvider"])
        mlflow.log_dict(card, "onnx_model_card/card.json")
        version = info.registered_model_version
    return {"name": name, "version": int(version), "model_uri": f"models:/{name}/{version}",
            "run_id": run.info.run_id, "tracking_uri": uri}
