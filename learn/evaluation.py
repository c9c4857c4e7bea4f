"""Predictions of trained models on dataset traces, and loading models saved in a run directory.

A training run directory holds its model under a predictable name:

- ``model/cnn.pt``: ``{"net_config": ..., "state_dict": ...}`` of :class:`learn.cnn.StrainCNN`
  (tensors only; loaded with ``torch.load(weights_only=True)``), buffers included, so the file
  is everything the later ONNX / torch.export step needs;
- ``model/<name>.skops``: a feature model (scikit-learn estimator, skops format, not pickle)
  plus ``model/features.json`` with the feature settings.

``checkpoints/best.ckpt`` is Lightning's best checkpoint of the same CNN.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import torch
from tqdm.auto import tqdm

from .cnn import TARGETS, StrainCNN
from .features import FEATURE_NAMES, KNOWN_INPUTS, feature_frame
from .models import predict_with_std

__all__ = ["predict_cnn", "predict_features", "prediction_frame", "save_cnn", "load_cnn",
           "save_feature_model", "load_feature_model", "load_predictor", "CONTEXT_COLUMNS"]

#: Label columns copied into every prediction frame (for the breakdowns).
CONTEXT_COLUMNS = ("wear_mm", "tread_depth_mm", "load_N", "pressure_kPa", "speed_kmh", "slip_ratio")


@torch.no_grad()
def predict_cnn(net: StrainCNN, dataset, indices, batch_size: int = 1024, progress: bool = True):
    """(mean (n, 2), std (n, 2) or None) in target units for traces ``indices`` (sorted)."""
    net.eval()
    idx = np.asarray(indices, dtype=np.int64)
    lab = dataset.labels
    p = lab["pressure_kPa"].to_numpy(np.float32)
    v = lab["speed_kmh"].to_numpy(np.float32)
    device = next(net.parameters()).device
    means, stds = [], []
    for start in tqdm(range(0, len(idx), batch_size), desc="predict cnn", disable=not progress,
                      leave=False):
        b = idx[start:start + batch_size]
        x = torch.from_numpy(np.asarray(dataset.strain[b], dtype=np.float32)).to(device)
        mean, std = net.predict_physical(x, torch.from_numpy(p[b]).to(device),
                                         torch.from_numpy(v[b]).to(device))
        means.append(mean.cpu().numpy())
        if std is not None:
            stds.append(std.cpu().numpy())
    mean = np.concatenate(means) if means else np.empty((0, len(TARGETS)))
    return mean, (np.concatenate(stds) if stds else None)


def predict_features(estimator, features: pd.DataFrame):
    """(mean (n, 2), std (n, 2) or None) of a feature model on a feature frame."""
    return predict_with_std(estimator, features[list(FEATURE_NAMES) + list(KNOWN_INPUTS)])


def prediction_frame(labels: pd.DataFrame, indices, mean, std, set_name: str) -> pd.DataFrame:
    """One row per trace: truth, prediction, std (NaN without one), context columns."""
    idx = np.asarray(indices, dtype=np.int64)
    frame = labels.iloc[idx][list(CONTEXT_COLUMNS)].reset_index(drop=True)
    frame.insert(0, "trace_index", idx)
    frame.insert(0, "set", set_name)
    frame["tread_depth_pred_mm"] = mean[:, 0]
    frame["load_pred_N"] = mean[:, 1]
    frame["tread_depth_std_mm"] = std[:, 0] if std is not None else np.nan
    frame["load_std_N"] = std[:, 1] if std is not None else np.nan
    return frame


def _atomic_torch_save(obj, path: Path):
    tmp = path.with_name(f".{path.name}.tmp")
    torch.save(obj, tmp)
    tmp.replace(path)


def save_cnn(net: StrainCNN, net_config: dict, run_dir) -> Path:
    """Write ``model/cnn.pt`` (config + state dict incl. normalisation buffers)."""
    path = Path(run_dir) / "model" / "cnn.pt"
    path.parent.mkdir(parents=True, exist_ok=True)
    state = {k: v.detach().cpu() for k, v in net.state_dict().items()}
    _atomic_torch_save({"net_config": dict(net_config), "state_dict": state}, path)
    return path


def load_cnn(path) -> StrainCNN:
    """Rebuild a :class:`StrainCNN` from ``model/cnn.pt``."""
    blob = torch.load(path, map_location="cpu", weights_only=True)
    net = StrainCNN(**blob["net_config"])
    net.load_state_dict(blob["state_dict"])
    return net.eval()


def save_feature_model(estimator, name: str, smooth_samples: int, run_dir) -> Path:
    """Write ``model/<name>.skops`` and ``model/features.json``."""
    import skops.io as sio

    d = Path(run_dir) / "model"
    d.mkdir(parents=True, exist_ok=True)
    path = d / f"{name}.skops"
    tmp = d / f".{name}.skops.tmp"
    sio.dump(estimator, tmp)
    tmp.replace(path)
    meta = {"name": name, "smooth_samples": int(smooth_samples),
            "columns": list(FEATURE_NAMES) + list(KNOWN_INPUTS)}
    (d / "features.json.tmp").write_text(json.dumps(meta, indent=2))
    (d / "features.json.tmp").replace(d / "features.json")
    return path


def load_feature_model(path):
    """Load a skops file, trusting only the scikit-learn / numpy types skops reports."""
    import skops.io as sio

    untrusted = sio.get_untrusted_types(file=path)
    bad = [t for t in untrusted if t.split(".")[0] not in ("sklearn", "numpy", "scipy", "builtins")]
    if bad:
        raise ValueError(f"{path} contains non-scikit-learn types {bad}; refusing to load")
    return sio.load(path, trusted=untrusted)


def load_predictor(run_dir):
    """(name, family, predict(dataset, indices, features=None) -> (mean, std)) of a run dir."""
    d = Path(run_dir) / "model"
    if (d / "cnn.pt").exists():
        net = load_cnn(d / "cnn.pt")
        return "cnn", "cnn", lambda ds, idx, features=None: predict_cnn(net, ds, idx)
    meta_path = d / "features.json"
    if not meta_path.exists():
        raise ValueError(f"{run_dir} has no model/cnn.pt or model/features.json")
    meta = json.loads(meta_path.read_text())
    est = load_feature_model(d / f"{meta['name']}.skops")

    def predict(ds, idx, features=None):
        if features is None:
            features = feature_frame(ds, idx, smooth_samples=meta["smooth_samples"])
        return predict_features(est, features)

    return meta["name"], "features", predict
