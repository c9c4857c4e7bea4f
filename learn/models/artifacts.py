"""Run directories: the one place that knows where a run keeps its files, and the saved models.

A **training run** directory (:class:`RunDir`)::

    config.yaml            the composed config
    metrics.json           summary: name, family, split, metrics, history (written last)
    predictions.parquet    one row per validation / held-out trace
    report.json, report.md, *.png
    model/cnn.pt           a CNN: {"net_config", "state_dict"} (tensors only; weights_only load)
    model/<name>.skops     a feature model (skops, never pickle) ...
    model/features.json    ... with its feature settings
    checkpoints/best.ckpt  Lightning's best checkpoint of the CNN

A **job** directory (the main job's ``runs/latest``, :class:`JobDir`) holds the combined
``report.json`` / ``report.md`` and ``runs.json``: the run directory and model file of every
model and the dataset. Export and evaluation resolve either kind with :func:`resolve_models`.

torch is imported only by the CNN functions, so a feature model loads without it.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from ..config import ConfigError
from ..io import atomic_write, read_json, skops_io, write_json
from ..targets import TARGETS
from .estimators import predict_with_std
from .features import FEATURE_COLUMNS, feature_frame

__all__ = ["RunDir", "JobDir", "resolve_models", "save_cnn", "load_cnn", "predict_cnn",
           "save_feature_model", "load_feature_model", "predict_features", "load_predictor"]

@dataclass(frozen=True)
class _Layout:
    path: Path

    def __post_init__(self):
        object.__setattr__(self, "path", Path(self.path))


class RunDir(_Layout):
    """The layout of one training run directory (see module doc)."""

    config = property(lambda self: self.path / "config.yaml")
    metrics = property(lambda self: self.path / "metrics.json")
    predictions = property(lambda self: self.path / "predictions.parquet")
    model_dir = property(lambda self: self.path / "model")
    cnn = property(lambda self: self.path / "model" / "cnn.pt")
    features_meta = property(lambda self: self.path / "model" / "features.json")
    checkpoints = property(lambda self: self.path / "checkpoints")

    def skops(self, name: str) -> Path:
        """``model/<name>.skops``."""
        return self.model_dir / f"{name}.skops"

    @property
    def family(self) -> str | None:
        """``cnn``, ``features`` or None (no saved model)."""
        if self.cnn.is_file():
            return "cnn"
        if self.features_meta.is_file():
            return "features"
        return None

    @property
    def is_finished(self) -> bool:
        """True once ``metrics.json`` (written last) exists."""
        return self.metrics.is_file()

    def read_metrics(self) -> dict:
        """Contents of ``metrics.json``; ValueError naming the directory when it is missing."""
        if not self.is_finished:
            raise ConfigError(f"{str(self.path)!r} is not a finished training run (no metrics.json)")
        return read_json(self.metrics)

    def model_name(self) -> str:
        """The model's name (``metrics.json``, else the saved model's)."""
        if self.is_finished:
            return self.read_metrics().get("name") or self._saved_name()
        return self._saved_name()

    def _saved_name(self) -> str:
        if self.family == "features":
            return read_json(self.features_meta)["name"]
        return "cnn"

    def model_file(self) -> Path:
        """The saved model: ``model/cnn.pt`` or ``model/<name>.skops``."""
        family = self.family
        if family is None:
            raise FileNotFoundError(f"{str(self.path)!r} has no model/cnn.pt or model/features.json")
        return self.cnn if family == "cnn" else self.skops(read_json(self.features_meta)["name"])


class JobDir(_Layout):
    """The main job's summary directory (``runs/latest``): combined report and ``runs.json``."""

    runs = property(lambda self: self.path / "runs.json")

    def write_runs(self, evaluate_dir, train_dirs: dict, dataset, drive_dir=None) -> Path:
        """``runs.json``: the evaluation dir, each model's run dir and model file, the dataset,
        and the drive estimators' directory (``drive/fusion.json``, ``drive/strata_pool.pt``,
        ``drive/mean_pool.pt``)."""
        dirs = {n: RunDir(Path(d).resolve()) for n, d in train_dirs.items()}
        return write_json(self.runs, {
            "evaluate_dir": str(Path(evaluate_dir).resolve()),
            "train_dirs": {n: str(r.path) for n, r in dirs.items()},
            "models": {n: str(r.model_file()) for n, r in dirs.items()},
            "dataset": str(dataset),
            "drive_dir": str(Path(drive_dir).resolve()) if drive_dir else None})


def resolve_models(path) -> dict:
    """``{"models": {name: model file}, "train_dirs": {name: run dir}, "dataset": path or None,
    "drive_dir": path or None}`` of a job directory (with ``runs.json``) or of one training run
    directory (no drive estimators)."""
    path = Path(path)
    job = JobDir(path)
    if job.runs.is_file():
        runs = read_json(job.runs)
        return {"models": dict(runs.get("models", {})), "train_dirs": dict(runs.get("train_dirs", {})),
                "dataset": runs.get("dataset"), "drive_dir": runs.get("drive_dir")}
    run = RunDir(path)
    if run.family is None:
        raise FileNotFoundError(
            f"run_dir={str(path)!r} has neither runs.json (the main job's runs/latest) nor model/cnn.pt "
            "or model/features.json (a training run); run `make run` or scripts/train.py first")
    meta = read_json(run.metrics) if run.is_finished else {}
    name = meta.get("name") or run._saved_name()
    return {"models": {name: str(run.model_file())}, "train_dirs": {name: str(path)},
            "dataset": meta.get("dataset"), "drive_dir": None}


# ------------------------------------------------------------------------------- the CNN

def save_cnn(net, net_config: dict, run_dir) -> Path:
    """Write ``model/cnn.pt`` (config + state dict incl. normalisation buffers)."""
    import torch

    path = RunDir(run_dir).cnn
    state = {k: v.detach().cpu() for k, v in net.state_dict().items()}
    with atomic_write(path) as tmp:
        torch.save({"net_config": dict(net_config), "state_dict": state}, tmp)
    return path


def load_cnn(path):
    """Rebuild a :class:`learn.models.cnn.StrainCNN` from ``model/cnn.pt``."""
    import torch

    from .cnn import StrainCNN

    blob = torch.load(path, map_location="cpu", weights_only=True)
    net = StrainCNN(**blob["net_config"])
    net.load_state_dict(blob["state_dict"])
    return net.eval()


def load_mean_pool(path):
    """Rebuild a :class:`learn.models.drive_pool.DriveMeanPool` from ``drive/mean_pool.pt``."""
    import torch

    from .drive_pool import DriveMeanPool

    blob = torch.load(path, map_location="cpu", weights_only=True)
    pool = DriveMeanPool(int(blob["n_embed"]))
    pool.load_state_dict(blob["state_dict"])
    pool.ridge_alpha = float(blob.get("ridge_alpha", float("nan")))
    return pool.eval()


def load_strata_pool(path):
    """Rebuild a :class:`learn.models.drive_strata.StrataPool` from ``drive/strata_pool.pt``."""
    import torch

    from .drive_strata import StrataPool

    blob = torch.load(path, map_location="cpu", weights_only=True)
    pool = StrataPool(int(blob["n_embed"]), tuple(blob["traction_edges"]))
    pool.load_state_dict(blob["state_dict"])
    pool.ridge_alpha = float(blob.get("ridge_alpha", float("nan")))
    return pool.eval()


def predict_cnn(net, dataset, indices, batch_size: int = 1024, progress: bool = True,
                with_embedding: bool = False):
    """(mean (n, 2), std (n, 2) or None) in target units for traces ``indices`` of a dataset;
    with ``with_embedding`` also the trunk's per-trace embedding (n, hidden), from the same pass."""
    import torch
    from tqdm.auto import tqdm

    net.eval()
    idx = np.asarray(indices, dtype=np.int64)
    lab = dataset.labels
    p = lab["pressure_kPa"].to_numpy(np.float32)
    v = lab["speed_kmh"].to_numpy(np.float32)
    device = next(net.parameters()).device
    means, stds, embeds = [], [], []
    with torch.no_grad():
        for start in tqdm(range(0, len(idx), batch_size), desc="predict cnn", disable=not progress,
                          leave=False):
            b = idx[start:start + batch_size]
            x = torch.from_numpy(np.array(dataset.strain[b], dtype=np.float32)).to(device)
            h, mean, std = net.embed_and_predict(x, torch.from_numpy(p[b]).to(device),
                                                 torch.from_numpy(v[b]).to(device))
            means.append(mean.cpu().numpy())
            if std is not None:
                stds.append(std.cpu().numpy())
            if with_embedding:
                embeds.append(h.cpu().numpy())
    mean = np.concatenate(means) if means else np.empty((0, len(TARGETS)))
    std = np.concatenate(stds) if stds else None
    if not with_embedding:
        return mean, std
    return mean, std, (np.concatenate(embeds) if embeds else np.empty((0, net.fuse2.out_features), np.float32))


# ------------------------------------------------------------------------ feature models

def save_feature_model(estimator, name: str, smooth_samples: int, run_dir) -> Path:
    """Write ``model/<name>.skops`` and ``model/features.json``."""
    sio = skops_io()

    run = RunDir(run_dir)
    with atomic_write(run.skops(name)) as tmp:
        sio.dump(estimator, tmp)
    write_json(run.features_meta, {"name": name, "smooth_samples": int(smooth_samples),
                                   "columns": list(FEATURE_COLUMNS)})
    return run.skops(name)


def load_feature_model(path):
    """Load a skops file, trusting only the scikit-learn / numpy types skops reports."""
    sio = skops_io()

    untrusted = sio.get_untrusted_types(file=path)
    # Types of the scientific stack only: a builtins.* or other function (eval, exec) is refused.
    bad = [t for t in untrusted if t.split(".")[0] not in ("sklearn", "numpy", "scipy")
           or not _is_type(t)]
    if bad:
        raise ValueError(f"{path} contains non-scikit-learn types {bad}; refusing to load")
    return sio.load(path, trusted=untrusted)


def _is_type(dotted: str) -> bool:
    """True when ``dotted`` (``module.Name``) names a class, not a function."""
    import importlib

    module, _, name = dotted.rpartition(".")
    try:
        return isinstance(getattr(importlib.import_module(module), name), type)
    except (ImportError, AttributeError, ValueError):
        return False


def predict_features(estimator, features: pd.DataFrame):
    """(mean (n, 2), std (n, 2) or None) of a feature model on a feature frame."""
    return predict_with_std(estimator, features[list(FEATURE_COLUMNS)])


def load_predictor(run_dir):
    """(name, family, predict(dataset, indices) -> (mean, std)) of a training run directory."""
    run = RunDir(run_dir)
    family = run.family
    if family is None:
        raise ConfigError(f"{run_dir} has no model/cnn.pt or model/features.json")
    if family == "cnn":
        net = load_cnn(run.cnn)
        return "cnn", "cnn", lambda ds, idx: predict_cnn(net, ds, idx)
    meta = read_json(run.features_meta)
    est = load_feature_model(run.skops(meta["name"]))

    def predict(ds, idx):
        return predict_features(est, feature_frame(ds, idx, smooth_samples=meta["smooth_samples"]))

    return meta["name"], "features", predict
