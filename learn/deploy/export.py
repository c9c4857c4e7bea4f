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

from pathlib import Path

import numpy as np
import torch
from torch import nn

from ..io import atomic_write
from ..models.cnn import StrainCNN
from ..models.drive_graph import DRIVE_OUTPUTS
from ..targets import INPUT_NAMES, TARGETS
from .card import ONNX_OPSET
from .card import output_names as card_output_names

__all__ = ["PhysicalOutputs", "output_names", "export_cnn_onnx", "export_drive_onnx", "DRIVE_OUTPUTS",
           "export_cnn_pt2", "quantize_onnx",
           "onnx_parity", "pt2_parity", "export_feature_model"]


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
    """Graph output names of ``net`` (:func:`learn.deploy.card.output_names`)."""
    return card_output_names(bool(net.gaussian_nll))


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
    with atomic_write(path) as tmp:
        program.save(str(tmp), external_data=False)
    return path


def export_drive_onnx(graph, path, opset: int = ONNX_OPSET) -> Path:
    """Write a :class:`learn.models.drive_graph.DriveGraph` as ONNX: all traces of one drive (dynamic
    count N) with pressure [kPa] and speed [km/h] in, :data:`DRIVE_OUTPUTS` out (tread depth [mm],
    its std [mm], in_range)."""
    import logging

    logging.getLogger("onnx_ir").setLevel(logging.WARNING)
    graph = graph.cpu().eval()
    example = _example(graph.cnn, batch=5)
    n = torch.export.Dim("n_traces", min=1)
    program = torch.onnx.export(graph, example, dynamo=True, input_names=list(INPUT_NAMES),
                                output_names=list(DRIVE_OUTPUTS),
                                dynamic_shapes={k: {0: n} for k in INPUT_NAMES},
                                opset_version=opset, verbose=False)
    with atomic_write(path) as tmp:
        program.save(str(tmp), external_data=False)
    return Path(path)


def export_cnn_pt2(net: StrainCNN, path) -> Path:
    """Write the net as a ``torch.export`` program (``.pt2``, dynamic batch)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    model = PhysicalOutputs(net.cpu().eval()).eval()
    program = torch.export.export(model, _example(net), dynamic_shapes=_dynamic_shapes())
    with atomic_write(path) as tmp:
        torch.export.save(program, str(tmp))
    return path


def quantize_onnx(src, dst) -> Path:
    """Dynamic int8 quantisation of the weights of the MatMul / Gemm layers (onnxruntime)."""
    import logging

    from onnxruntime.quantization import QuantType, quantize_dynamic

    dst = Path(dst)
    root = logging.getLogger()
    level = root.level
    root.setLevel(logging.ERROR)  # the quantiser logs per-tensor chatter on the root logger
    try:
        with atomic_write(dst) as tmp:
            quantize_dynamic(str(src), str(tmp), weight_type=QuantType.QInt8,
                             op_types_to_quantize=["MatMul", "Gemm"])
    finally:
        root.setLevel(level)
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
    :func:`learn.models.features.strain_features` plus the known inputs, not the trace.
    """
    from ..io import skops_io

    sio = skops_io()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    skops_path = out_dir / f"{name}.skops"
    with atomic_write(skops_path) as tmp:
        sio.dump(estimator, tmp)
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
    with atomic_write(onnx_path) as tmp:
        tmp.write_bytes(onx.SerializeToString())
    result["onnx"] = onnx_path
    return result
