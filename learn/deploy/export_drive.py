"""Export of the drive model: ``drive.onnx`` (+ card) and a sample of held-out drives.

The drive graph is the per-trace CNN followed by the drive estimator that the evaluation chose
on validation tyres (``estimator`` in ``drive/fusion.json``: the strata pooling or the calibrated
fusion, which is also the fallback outside the pooling's envelope;
:class:`learn.models.drive_graph.DriveGraph`): all traces of one drive in, tread depth [mm], its
standard deviation [mm] and ``in_range`` out. Its card states the estimator and its calibration,
the tyre's new depth (the upper end of the physical range the runtime keeps estimates in), the
drive-level held-out metrics and the validity range (the tyres and operating conditions of the
fitting drives).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from ..dataset.reader import open_dataset
from ..experiment.splits import wear_levels_mm
from ..io import atomic_write, read_json
from ..models.artifacts import load_cnn, load_mean_pool, load_strata_pool
from ..models.drive import DriveFusion
from ..models.drive_graph import DriveGraph
from ..targets import INPUT_NAMES, UNITS
from .card import CARD_FORMAT, ONNX_OPSET, angle_grid, drive_training_ranges, file_entry, write_card
from .export import export_drive_onnx

__all__ = ["export_drive"]


def export_drive(drive_dir, out_dir, *, seed: int = 0, n_sample: int = 4, tolerance=None, log=print) -> dict:
    """Write ``drive.onnx``, ``drive.card.json`` and ``heldout_drives_sample.npz`` into ``out_dir``."""
    drive_dir, out_dir = Path(drive_dir), Path(out_dir)
    meta = read_json(drive_dir / "fusion.json")
    fusion = DriveFusion(meta["variance_scale"], meta["tyre_std_mm"], meta["min_std_mm"],
                         meta.get("offset_mm", 0.0), meta.get("slope", 1.0))
    estimator = meta.get("estimator", "fusion")
    loaders = {"fusion": lambda: fusion, "strata": lambda: load_strata_pool(drive_dir / "strata_pool.pt"),
               "learned": lambda: load_mean_pool(drive_dir / "mean_pool.pt")}
    pooling = loaders[estimator]()
    graph = DriveGraph(load_cnn(meta["cnn"]), pooling, fusion).eval()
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
                             "speed_kmh", "slip_ratio", "vehicle_mass_kg", "payload_kg") if c in fit_lab.columns]
    fleet = {c: sorted(fit_lab[c].astype(str).unique()) for c in ("vehicle_class", "wheel_position", "cycle")
             if c in fit_lab.columns}
    card = {"model": "drive", "format": CARD_FORMAT, "kind": "drive",
            "files": {"onnx": file_entry(path, {"max_abs_diff_tread_depth_mm": parity})},
            "inputs": [{"name": n, "shape": ["n_traces", graph.cnn.n_angles] if n == "strain" else ["n_traces"],
                        "unit": UNITS[n]} for n in INPUT_NAMES],
            "angle_grid": angle_grid(graph.cnn.n_angles),
            "outputs": [{"name": "tread_depth_mm", "shape": [1], "unit": "mm",
                         "meaning": "Gaussian mean; the runtime reports it clipped to [0, new_depth_mm]"},
                        {"name": "tread_depth_std_mm", "shape": [1], "unit": "mm",
                         "meaning": "standard deviation incl. the tyre-level error; the runtime's 90 % interval "
                                    "is the shortest one of the Gaussian truncated to [0, new_depth_mm]"},
                        {"name": "in_range", "shape": [1], "unit": "-",
                         "meaning": f"1: {estimator} answered; 0: the drive lay outside its fitted envelope and "
                                    "the fusion answered"}],
            "estimator": estimator, "fallback": "fusion", "new_depth_mm": float(meta["new_depth_mm"]),
            # the drive graph's CNN's per-trace ranges (its card, exported first), checked per trace at predict
            "training_ranges": drive_training_ranges(out_dir / "drive.onnx", {"source": meta}),
            "fusion": fusion.as_dict(), **({estimator: pooling.as_dict()} if estimator != "fusion" else {}),
            "drives_metrics": report.get("drives"),
            "validity_range": {c: [float(fit_lab[c].min()), float(fit_lab[c].max())] for c in tyre_cols},
            "fitted_fleet": fleet,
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
        got = sess.run(None, dict(zip(INPUT_NAMES, x, strict=True)))
        with torch.no_grad():
            ref = [v.numpy() for v in graph(*(torch.from_numpy(v) for v in x))]
        if got[2][0] != ref[2][0]:  # the same estimator must answer
            return float("inf")
        worst = max(worst, float(np.abs(got[0] - ref[0]).max()))
    return worst
