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
           "package_version", "angle_grid", "resolve_run", "training_summary", "export_run"]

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
    phi = torch.linspace(-torch.pi, torch.pi, k + 1)[:-1]
    strain = 5e-3 * torch.exp(-(phi / 0.2) ** 2) + 1e-5 * torch.randn(batch, k, generator=g)  # a contact-like trace
    # side features: spectrum, then pressure [kPa], speed [km/h], log spectral norm
    return (strain.float(), torch.full((batch,), float(net.side_mean[-3])),
            torch.full((batch,), float(net.side_mean[-2])))


def _dynamic_shapes():
    batch = torch.export.Dim("batch")
    return {"strain": {0: batch}, "pressure_kPa": {0: batch}, "speed_kmh": {0: batch}}


def _tmp(path: Path) -> Path:
    return path.with_name(f".{path.name}.tmp")


def export_cnn_onnx(net: StrainCNN, path, opset: int = ONNX_OPSET) -> Path:
    """Write the net as a single-file ONNX model (dynamic batch, scaling in the graph)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    import logging

    logging.getLogger("onnx_ir").setLevel(logging.WARNING)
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
    import logging

    from onnxruntime.quantization import QuantType, quantize_dynamic

    dst = Path(dst)
    tmp = dst.with_name(f".{dst.stem}.tmp.onnx")
    root = logging.getLogger()
    level = root.level
    root.setLevel(logging.ERROR)  # the quantiser logs per-tensor chatter on the root logger
    try:
        quantize_dynamic(str(src), str(tmp), weight_type=QuantType.QInt8,
                         op_types_to_quantize=["MatMul", "Gemm"])
    finally:
        root.setLevel(level)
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
    for name, r in ref.items():  # names carry their units: max_abs_diff_load_N [N]
        out[f"max_abs_diff_{name}"] = float(np.max(np.abs(np.asarray(got[name], np.float64) - r)))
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


# --------------------------------------------------------------------------- run-dir export

def resolve_run(run_dir) -> dict:
    """Models of a run directory: ``{"models": {name: model path}, "train_dirs": {name: dir},
    "dataset": path or None}``.

    ``run_dir`` is either the main job's ``runs/latest`` (with ``runs.json`` from
    ``scripts/evaluate.py latest_dir=...``) or one training run (``model/cnn.pt`` or
    ``model/<name>.skops`` + ``model/features.json``, and ``metrics.json``).
    """
    d = Path(run_dir)
    if (d / "runs.json").is_file():
        runs = json.loads((d / "runs.json").read_text())
        return {"models": dict(runs.get("models", {})), "train_dirs": dict(runs.get("train_dirs", {})),
                "dataset": runs.get("dataset")}
    meta = json.loads((d / "metrics.json").read_text()) if (d / "metrics.json").is_file() else {}
    if (d / "model" / "cnn.pt").is_file():
        name = meta.get("name", "cnn")
        return {"models": {name: str(d / "model" / "cnn.pt")}, "train_dirs": {name: str(d)},
                "dataset": meta.get("dataset")}
    if (d / "model" / "features.json").is_file():
        fmeta = json.loads((d / "model" / "features.json").read_text())
        name = fmeta["name"]
        return {"models": {name: str(d / "model" / f"{name}.skops")}, "train_dirs": {name: str(d)},
                "dataset": meta.get("dataset")}
    raise FileNotFoundError(
        f"run_dir={str(d)!r} has neither runs.json (the main job's runs/latest) nor model/cnn.pt "
        "or model/features.json (a training run); run `make run` or scripts/train.py first")


def training_summary(labels, train_levels_mm, heldout_levels_mm, strain_peaks) -> dict:
    """Ranges of the known inputs and targets over the training traces (card ``training``).

    ``strain_peaks`` are per-trace max |strain| [-] of (a sample of) the training traces; their
    range is widened by 10 % of its span on each side (a sample understates the extremes).
    """
    from .splits import wear_levels_mm

    levels = wear_levels_mm(labels["wear_mm"].to_numpy())
    train = labels[np.isin(levels, np.round(np.asarray(train_levels_mm, float), 3))]
    if len(train) == 0:
        raise ValueError("no dataset trace carries a training wear level; wrong dataset?")
    ranges = {}
    for col in ("pressure_kPa", "speed_kmh", "load_N", "slip_ratio", "tread_depth_mm", "wear_mm"):
        if col in train:
            ranges[col] = [float(train[col].min()), float(train[col].max())]
    lo, hi = float(np.min(strain_peaks)), float(np.max(strain_peaks))
    pad = 0.1 * (hi - lo)
    ranges["strain_peak_abs"] = [max(lo - pad, 0.0), hi + pad]
    depth = sorted({round(float(x), 3) for x in train["tread_depth_mm"]}) if "tread_depth_mm" in train else None
    return {"ranges": ranges, "wear_levels_mm": [float(x) for x in train_levels_mm],
            "tread_depth_levels_mm": depth,
            "heldout_levels_mm": {k: [float(x) for x in v] for k, v in heldout_levels_mm.items()},
            "n_train_traces": int(len(train))}


def _heldout_scalars(metrics: dict) -> dict:
    keep = {}
    for set_name, m in metrics.items():
        keep[set_name] = {k: v for k, v in m.items() if isinstance(v, (int, float))}
    return keep


def export_run(run_dir, out_dir, *, cnn_name=None, registry=None, n_parity: int = 256,
               n_sample: int = 8, quantize: bool = True, seed: int = 0, tolerance=None,
               log=print) -> dict:
    """Export the run's CNN (ONNX, .pt2, optional int8 ONNX) and feature models into ``out_dir``.

    Writes ``cnn.onnx``, ``cnn.pt2``, ``cnn.card.json`` (and ``cnn.int8.onnx``), a
    ``heldout_sample.npz`` of ``n_sample`` held-out traces (input of ``scripts/predict.py``,
    with the truth as extra arrays), ``<name>.skops`` / ``<name>.card.json`` per feature model,
    and registers the ONNX file in MLflow when ``registry`` (``{"name", "tracking_uri"}``) is
    given. Parity is measured on ``n_parity`` held-out traces; with ``tolerance``
    (``{"tread_depth_mm": .., "load_N": ..}``) a larger ONNX or .pt2 difference raises
    RuntimeError before the card is written or anything is registered (the int8 file is only
    reported). Returns a summary dict.
    """
    from .data import open_dataset
    from .evaluation import load_cnn, load_feature_model
    from .splits import wear_levels_mm

    for key, v in (("n_parity", n_parity), ("n_sample", n_sample)):
        if int(v) != v or v < 1:
            raise ValueError(f"{key} must be an integer >= 1, got {v!r}")
    run = resolve_run(run_dir)
    out_dir = Path(out_dir)
    cnns = {n: p for n, p in run["models"].items() if str(p).endswith(".pt")}
    feats = {n: p for n, p in run["models"].items() if str(p).endswith(".skops")}
    if cnn_name is not None and cnn_name not in cnns:
        raise ValueError(f"cnn_name={cnn_name!r} is not a CNN of {run_dir}; CNNs: {sorted(cnns)}")
    if cnn_name is None and cnns:
        cnn_name = "cnn" if "cnn" in cnns else sorted(cnns)[0]
    if not run.get("dataset"):
        raise ValueError(f"{run_dir}: the run does not name its dataset; cannot find held-out traces")
    ds = open_dataset(run["dataset"])
    labels = ds.labels
    rng = np.random.default_rng(seed)
    summary = {"out_dir": str(out_dir), "models": {}}
    out_dir.mkdir(parents=True, exist_ok=True)

    def split_of(name):
        meta = json.loads((Path(run["train_dirs"][name]) / "metrics.json").read_text())
        levels = wear_levels_mm(labels["wear_mm"].to_numpy())
        held = sorted({float(x) for v in meta["heldout"].values() for x in v})
        train_rows = np.nonzero(np.isin(levels, np.round(meta["train_levels_mm"], 3)))[0]
        held_rows = np.nonzero(np.isin(levels, np.round(held, 3)))[0]
        if len(held_rows) == 0:
            raise ValueError(f"{run['dataset']} has no trace of the held-out levels {held} mm")
        sub = np.sort(rng.choice(train_rows, min(2048, len(train_rows)), replace=False))
        peaks = np.abs(np.asarray(ds.strain[sub], np.float64)).max(axis=1)
        training = training_summary(labels, meta["train_levels_mm"], meta["heldout"], peaks)
        rows = np.sort(rng.choice(held_rows, min(n_parity, len(held_rows)), replace=False))
        return meta, training, rows

    def arrays(rows):
        lab = labels.iloc[rows]
        return (np.asarray(ds.strain[rows], np.float32), lab["pressure_kPa"].to_numpy(np.float32),
                lab["speed_kmh"].to_numpy(np.float32))

    if cnn_name is not None:
        meta, training, rows = split_of(cnn_name)
        net = load_cnn(cnns[cnn_name])
        x = arrays(rows)
        files = {"onnx": out_dir / "cnn.onnx", "pt2": out_dir / "cnn.pt2"}
        export_cnn_onnx(net, files["onnx"])
        export_cnn_pt2(net, files["pt2"])
        if quantize:
            files["onnx_int8"] = quantize_onnx(files["onnx"], out_dir / "cnn.int8.onnx")
        parity = {kind: (onnx_parity if kind != "pt2" else pt2_parity)(net, p, *x)
                  for kind, p in files.items()}
        for kind, par in parity.items():
            log(f"parity {files[kind].name} vs eager on {par['n_traces']} held-out traces: "
                + ", ".join(f"{k[len('max_abs_diff_'):]} {v:.3g}" for k, v in par.items()
                            if k.startswith("max_abs")))
        if tolerance:
            for kind in ("onnx", "pt2"):
                for target in TARGETS:
                    d = parity[kind][f"max_abs_diff_{target}"]
                    if d > float(tolerance[target]):
                        raise RuntimeError(f"{files[kind].name} differs from eager PyTorch by {d:g} "
                                           f"in {target} > tolerance.{target}={tolerance[target]}")
        card = cnn_card(net, {k: (p, parity[k]) for k, p in files.items()}, model_name=cnn_name,
                        training=training, heldout_metrics=_heldout_scalars(meta.get("metrics", {})),
                        mlflow_run_id=meta.get("mlflow_run_id"),
                        source={"checkpoint": str(Path(cnns[cnn_name]).resolve()),
                                "train_dir": str(Path(run["train_dirs"][cnn_name]).resolve()),
                                "dataset": str(Path(run["dataset"]).resolve())})
        write_card(card_path(files["onnx"]), card)
        srows = rows[:n_sample]
        lab = labels.iloc[srows]
        sample = out_dir / "heldout_sample.npz"
        with open(_tmp(sample), "wb") as fh:
            np.savez(fh, strain=np.asarray(ds.strain[srows], np.float32),
                     pressure_kPa=lab["pressure_kPa"].to_numpy(np.float32),
                     speed_kmh=lab["speed_kmh"].to_numpy(np.float32),
                     tread_depth_mm=lab["tread_depth_mm"].to_numpy(np.float32),
                     load_N=lab["load_N"].to_numpy(np.float32),
                     wear_mm=lab["wear_mm"].to_numpy(np.float32), trace_index=srows)
        os.replace(_tmp(sample), sample)
        if registry:
            reg = register_model(files["onnx"], card, name=registry["name"],
                                 tracking_uri=registry["tracking_uri"],
                                 example={"strain": x[0][:2], "pressure_kPa": x[1][:2],
                                          "speed_kmh": x[2][:2]})
            card["registry"] = reg
            write_card(card_path(files["onnx"]), card)
            log(f"registered {reg['model_uri']} in {reg['tracking_uri']}")
        summary["models"]["cnn"] = {"files": {k: str(p) for k, p in files.items()},
                                    "parity": parity, "card": str(card_path(files["onnx"])),
                                    "sample": str(sample), "registry": card.get("registry")}
    for name, path in sorted(feats.items()):
        meta, training, rows = split_of(name)
        fmeta = json.loads((Path(path).parent / "features.json").read_text())
        est = load_feature_model(path)
        res = export_feature_model(est, out_dir, name, len(fmeta["columns"]))
        fcard = {"model": name, "format": "treadwear-model-card/1", "family": "features",
                 "files": {"skops": _file_entry(res["skops"])},
                 "n_angles": int(ds.strain.shape[1]), "angle_grid": angle_grid(ds.strain.shape[1]),
                 "smooth_samples": int(fmeta["smooth_samples"]), "columns": fmeta["columns"],
                 "features": "learn.features.strain_features(strain, phi, smooth_samples) + "
                             "pressure_kPa, speed_kmh",
                 "inputs": [{"name": n, "unit": INPUT_UNITS[n]} for n in INPUT_NAMES],
                 "outputs": [{"name": n, "unit": OUTPUT_UNITS[n]} for n in TARGETS],
                 "training_ranges": training["ranges"],
                 "wear_levels_mm_train": training["wear_levels_mm"],
                 "heldout_levels_mm": training["heldout_levels_mm"],
                 "heldout_metrics": _heldout_scalars(meta.get("metrics", {})),
                 "package_version": package_version(), "mlflow_run_id": meta.get("mlflow_run_id"),
                 "onnx_error": res["onnx_error"]}
        if res["onnx"] is not None:
            fcard["files"]["onnx_features"] = _file_entry(res["onnx"])
        write_card(out_dir / f"{name}.card.json", fcard)
        log(f"feature model {name}: {res['skops'].name}"
            + (f", {res['onnx'].name}" if res["onnx"] else f" (no ONNX: {res['onnx_error'][:80]})"))
        summary["models"][name] = {"files": {k: str(v) for k, v in res.items()
                                             if k != "onnx_error" and v is not None}}
    if not summary["models"]:
        raise ValueError(f"{run_dir}: no CNN (.pt) or feature model (.skops) to export")
    return summary
