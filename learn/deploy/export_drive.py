"""Export of the drive model: ``drive.onnx`` (+ card) and a sample of held-out drives.

The drive graph is the per-trace CNN followed by the drive estimator that the evaluation chose
on validation tyres (``estimator`` in ``drive/fusion.json``: the learned mean pooling or the
calibrated fusion; :class:`learn.models.drive.DriveGraph`): all traces of one drive in, tread
depth [mm] and its standard deviation [mm] out. Its card states the estimator and its
calibration, the drive-level held-out metrics and the validity range (the spread of the tyres
the estimator was fitted on).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from ..dataset.reader import open_dataset
from ..experiment.splits import wear_levels_mm
from ..io import atomic_write, read_json
from ..models.artifacts import load_cnn, load_mean_pool
from ..models.drive import DriveFusion, DriveGraph
from ..targets import INPUT_NAMES, UNITS
from .card import CARD_FORMAT, ONNX_OPSET, angle_grid, file_entry, write_card
from .export import export_drive_onnx

__all__ = ["export_drive"]


def export_drive(drive_dir, out_dir, *, seed: int = 0, n_sample: int = 4, tolerance=None, log=print) -> dict:
    """Write ``drive.onnx``, ``drive.card.json`` and ``heldout_drives_sample.npz`` into ``out_dir``."""
    drive_dir, out_dir = Path(drive_dir), Path(out_dir)
    meta = read_json(drive_dir / "fusion.json")
    fusion = DriveFusion(meta["variance_scale"], meta["tyre_std_mm"], meta["min_std_mm"],
                         meta.get("offset_mm", 0.0), meta.get("slope", 1.0))
    estimator = meta.get("estimator", "fusion")
    pooling = fusion if estimator == "fusion" else load_mean_pool(drive_dir / "mean_pool.pt")
    graph = DriveGraph(load_cnn(meta["cnn"]), pooling).eval()
    path = export_drive_onnx(graph, out_dir / "drive.onnx")
    ds = open_dataset(meta["dataset"])
    report = read_json(drive_dir.parent / "report.json")
    held = sorted({float(x) for v in report["heldout"].values() for x in v})
    lab = ds.labels
    rows = np.flatnonzero(np.isin(wear_levels_mm(lab["wear_mm"].to_numpy()), np.round(held, 3)))
    drives = np.random.default_rng(seed).choice(np.unique(lab["drive_id"].to_numpy()[rows]), n_sample,
                                                replace=False)
    pick = rows[np.isin(lab["drive_id"].to_numpy()[rows], drives)]
    parity = _parity(graph, path, ds, pick)
    log(f"parity drive.onnx vs eager on {len(drives)} held-out drives: tread depth {parity:.3g} mm")
    if tolerance and parity > float(tolerance["tread_depth_mm"]):
        raise RuntimeError(f"drive.onnx differs from eager PyTorch by {parity:g} mm > "
                           f"tolerance.tread_depth_mm={tolerance['tread_depth_mm']}")
    sample = out_dir / "heldout_drives_sample.npz"
    with atomic_write(sample) as tmp:
        np.savez(tmp, strain=np.asarray(ds.strain[pick], np.float32),
                 pressure_kPa=lab["pressure_kPa"].to_numpy(np.float32)[pick],
                 speed_kmh=lab["speed_kmh"].to_numpy(np.float32)[pick],
                 drive_id=lab["drive_id"].to_numpy()[pick], time_s=lab["time_s"].to_numpy(np.float32)[pick],
                 tread_depth_mm=lab["tread_depth_mm"].to_numpy(np.float32)[pick])
    fit_lab = open_dataset(meta.get("fit_dataset", meta["dataset"])).labels
    tyre_cols = [c for c in ("k_w_N_m2", "k_v_N_m2", "E_Pa", "k_x_N_m2", "unitire_n", "unitire_lambda",
                             "unitire_skew", "sensor_gain", "sensor_offset_ue", "load_N", "pressure_kPa",
                             "speed_kmh", "slip_ratio") if c in fit_lab.columns]
    card = {"model": "drive", "format": CARD_FORMAT, "kind": "drive",
            "files": {"onnx": file_entry(path, {"max_abs_diff_tread_depth_mm": parity})},
            "inputs": [{"name": n, "shape": ["n_traces", graph.cnn.n_angles] if n == "strain" else ["n_traces"],
                        "unit": UNITS[n]} for n in INPUT_NAMES],
            "angle_grid": angle_grid(graph.cnn.n_angles),
            "outputs": [{"name": "tread_depth_mm", "shape": [1], "unit": "mm"},
                        {"name": "tread_depth_std_mm", "shape": [1], "unit": "mm",
                         "meaning": "standard deviation incl. the tyre-level error; 90 % interval = +-1.645 std"}],
            "estimator": estimator, "fusion": fusion.as_dict(),
            **({"learned": pooling.as_dict()} if estimator != "fusion" else {}),
            "drives_metrics": report.get("drives"),
            "validity_range": {c: [float(fit_lab[c].min()), float(fit_lab[c].max())] for c in tyre_cols},
            "torch_version": torch.__version__, "onnx_opset": ONNX_OPSET, "source": meta}
    write_card(out_dir / "drive.card.json", card)
    return {"file": str(path), "card": str(out_dir / "drive.card.json"), "sample": str(sample), "parity_mm": parity}


def _parity(graph, path, ds, rows) -> float:
    import onnxruntime as ort

    sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    lab = ds.labels
    worst = 0.0
    ids = lab["drive_id"].to_numpy()[rows]
    for d in np.unique(ids):
        r = rows[ids == d]
        x = (np.asarray(ds.strain[r], np.float32), lab["pressure_kPa"].to_numpy(np.float32)[r],
             lab["speed_kmh"].to_numpy(np.float32)[r])
        got = sess.run(None, dict(zip(INPUT_NAMES, x, strict=True)))[0]
        with torch.no_grad():
            ref = graph(*(torch.from_numpy(v) for v in x))[0].numpy()
        worst = max(worst, float(np.abs(got - ref).max()))
    return worst
